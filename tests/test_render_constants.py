"""The frame's shading constants travel in one f32 array (render.frame_constants.pack_constants): every name at its
offset, integers exact, a wrong size refused."""
import numpy as np
import pytest

from clothlab.render.frame_constants import CONSTANTS, N_CONSTANTS, pack_constants


def _values():
    vals, k = [], 0
    for _, size in CONSTANTS:
        v = [float(k + i) for i in range(size)]
        vals.append(v[0] if size == 1 else v)
        k += size
    return vals


def test_every_constant_lands_at_its_offset_in_order():
    a = pack_constants(_values())
    assert a.dtype == np.float32 and a.shape == (N_CONSTANTS,)
    assert np.array_equal(a, np.arange(N_CONSTANTS, dtype=np.float32))
    assert N_CONSTANTS == sum(size for _, size in CONSTANTS)


def test_integers_up_to_2_pow_24_are_exact():
    vals = _values()
    names = [n for n, _ in CONSTANTS]
    vals[names.index("W")] = 16383
    vals[names.index("td")] = [4096, 4096, 1, 7, 8191, 3, 2, 16384]
    a = pack_constants(vals)
    off = sum(size for n, size in CONSTANTS[:names.index("W")])
    assert int(a[off]) == 16383
    assert [int(x) for x in a[:8]] == [4096, 4096, 1, 7, 8191, 3, 2, 16384]


def test_a_constant_of_the_wrong_size_is_refused():
    vals = _values()
    vals[1] = [0.0, 1.0]                  # eye needs 3
    with pytest.raises(ValueError, match="eye"):
        pack_constants(vals)
    with pytest.raises(ValueError):
        pack_constants(vals[:-1])         # one missing
