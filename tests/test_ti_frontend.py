"""The cheaper front end (app/taichi_tuning/frontend.py) generates the same code: Taichi's vector helpers built directly
give the same bits as Taichi's own inlined versions, and the closed forms."""
import sys

import numpy as np
import taichi as ti

from clothlab.app.taichi_tuning import frontend as ti_frontend


def _kernel(out, a, m):
    @ti.kernel
    def k():
        for i in range(a.shape[0]):
            v, w = a[i], a[(i + 1) % a.shape[0]]
            c = v.cross(w)
            p = m[None] @ ti.Vector([v[0], v[1], v[2], 1.0])
            out[i, 0] = v.norm()
            out[i, 1] = v.dot(w)
            out[i, 2] = v.normalized()[1]
            out[i, 3] = c[2]
            out[i, 4] = p[3]
            out[i, 5] = ti.math.clamp(v[0], -0.25, 0.25)
            out[i, 6] = v.norm_sqr()
            out[i, 7] = v.sum()
    return k


def _swap(table):
    """Put `table` (name -> function) into taichi's matrix_ops / ti.math; returns what was there."""
    from taichi.lang import matrix_ops as M

    mi = sys.modules["taichi.math.mathimpl"]
    before = {n: (mi.clamp if n == "clamp" else getattr(M, n)) for n in table}
    for n, f in table.items():
        if n == "clamp":
            ti.math.clamp = mi.clamp = f
        else:
            setattr(M, n, f)
    return before


def test_direct_vector_helpers_match_taichi_and_the_closed_forms():
    assert ti_frontend.install()                  # installed by init_taichi (conftest); a no-op here
    assert set(ti_frontend.ORIGINALS) >= {"norm", "dot", "normalized", "matmul", "cross", "clamp"}
    from taichi.lang import matrix_ops as M

    assert M.norm is not ti_frontend.ORIGINALS["norm"] and ti.math.clamp is not ti_frontend.ORIGINALS["clamp"]
    rng = np.random.default_rng(5)
    av = rng.normal(size=(16, 3)).astype(np.float32)
    mv = rng.normal(size=(4, 4)).astype(np.float32)
    a = ti.Vector.field(3, ti.f32, shape=16)
    m = ti.Matrix.field(4, 4, ti.f32, shape=())
    outs = [ti.field(ti.f32, shape=(16, 8)) for _ in range(2)]
    a.from_numpy(av)
    m.from_numpy(mv)
    _kernel(outs[0], a, m)()                      # the direct helpers
    direct = _swap(ti_frontend.ORIGINALS)         # Taichi's own pyfuncs for the second kernel
    try:
        _kernel(outs[1], a, m)()
    finally:
        _swap(direct)
    got, ref = outs[0].to_numpy(), outs[1].to_numpy()
    np.testing.assert_array_equal(got, ref)       # the same bits
    w = np.roll(av, -1, axis=0)
    p = np.concatenate([av, np.ones((16, 1), np.float32)], 1) @ mv.T
    closed = np.stack([np.linalg.norm(av, axis=1), (av * w).sum(1), av[:, 1] / np.linalg.norm(av, axis=1),
                       np.cross(av, w)[:, 2], p[:, 3], np.clip(av[:, 0], -0.25, 0.25), (av * av).sum(1),
                       av.sum(1)], 1)
    np.testing.assert_allclose(got, closed, rtol=2e-5, atol=2e-5)
