"""fit.loop_steer's idioms change how the block kernels' loops compile, not what they compute: each fit with the
idioms (the default) against the same kernels with plain loops, on a stack with clipped samples (so the refit of
fit.lstsq_clipped runs too)."""
import numpy as np
import pytest

from clothlab.fit import loop_steer
from clothlab.fit.lstsq import BTFFit
from clothlab.fit.loader import load_stack

from fit_data import bonn


def _maps(fit):
    return {"n": fit.n.to_numpy(), "a": fit.amb.to_numpy(), "T": fit.T.to_numpy(),
            "singular": fit.singular.to_numpy(), "rings": fit.ring_sums()}


FITS = {"thesis": lambda fit, fr: fit.fit_thesis(fr),
        "exact": lambda fit, fr: fit.fit_thesis(fr, exact=True),
        "trimmed": lambda fit, fr: fit.fit_trimmed(fr, irls_iters=0)}


@pytest.mark.parametrize("name", list(FITS))
def test_plain_loops_give_the_same_maps(tmp_path, name):
    z, _, _ = bonn(tmp_path, "wool", N=24)
    stack, _ = load_stack(z)
    fit = BTFFit(*stack.size, stack.samples)
    fit.load(stack)
    fr = stack.frontal_index()
    assert fit.steer == loop_steer.STEER                       # the default has both idioms
    FITS[name](fit, fr)
    steered = _maps(fit)
    assert int(fit.nclip.to_numpy().sum()) > 0                 # the refit of clipped texels ran as well
    for steer in (loop_steer.PLAIN, loop_steer.INDEX, loop_steer.ONCE):
        fit.steer = steer
        FITS[name](fit, fr)
        plain = _maps(fit)
        assert np.array_equal(plain["singular"], steered["singular"])
        for k in ("n", "a", "T"):                               # sums in another order: float32 rounding only
            np.testing.assert_allclose(plain[k], steered[k], rtol=0, atol=1e-4, err_msg=f"{name} {k} steer={steer}")
        np.testing.assert_allclose(plain["rings"], steered["rings"], rtol=1e-4)


def test_next_index_and_the_one_trip_loop_count_as_plain_ones():
    """The helpers' arithmetic: k + 1 either way below the mask, and the one-trip loop runs once either way."""
    import taichi as ti

    out = ti.ndarray(ti.i32, shape=4)

    @ti.kernel
    def probe(o: ti.types.ndarray(dtype=ti.i32, ndim=1), one: ti.i32, opaque: ti.i32):
        for s in ti.static(range(2)):
            steer = ti.static((loop_steer.STEER, loop_steer.PLAIN)[s])
            k, n = 0, 0
            while k < 1000:
                k = loop_steer.next_index(k, opaque, steer)
                n += 1
            trips = 0
            it = 0
            while it < loop_steer.once_bound(one, steer):
                trips += 1
                it = loop_steer.once_next(it, opaque, steer)
            o[2 * s] = n
            o[2 * s + 1] = trips

    probe(out, 1, loop_steer.OPAQUE)
    assert out.to_numpy().tolist() == [1000, 1, 1000, 1]
