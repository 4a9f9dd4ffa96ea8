"""Specular map and exponent sweep (eq. 4.29-4.31, table 4.1)."""
import numpy as np
import pytest

from clothlab.fit.loader import load_stack
from clothlab.fit.lstsq import BTFFit
from clothlab.fit.pipeline import FitParams, fit_stack
from clothlab.fit.specular import SpecularSweep
from fit_data import bonn


@pytest.fixture(scope="module")
def wool(tmp_path_factory):
    z, ngt, _ = bonn(tmp_path_factory.mktemp("wool"), "wool", N=24)
    return load_stack(z)[0]


def _model_terms(f, stack):
    """numpy copies of the fitted model: base reconstruction b (S, H, W, 3), g for both variants, L."""
    T, n, a, L = f.T.to_numpy(), f.n.to_numpy(), f.amb.to_numpy(), f.spec.to_numpy()
    b = T[None] * (a[None] + np.einsum("hwd,sd->shw", n, stack.lights))[..., None]
    h = stack.lights + [0, 0, 1.0]
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    nu = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    g_thesis = np.maximum(np.einsum("hwd,sd->shw", nu, h), 0.0)
    g_improved = np.broadcast_to(h[:, 2][:, None, None], g_thesis.shape)
    return b.astype(np.float64), g_thesis.astype(np.float64), np.array(g_improved, np.float64), L.astype(np.float64)


def test_improved_variant_reproduces_the_frontal_ring_exactly(wool):
    rep = fit_stack(wool, FitParams(compare=False)).report
    assert rep["per_ring_pct"]["improved"]["0"] < 1e-9            # eq. 4.31: (n_s . h_1)^n = 1
    assert rep["per_ring_pct"]["thesis"]["0"] > 1e-4               # the fitted normal does not give n . h_1 = 1
    assert rep["per_ring_pct"]["none"]["0"] > rep["per_ring_pct"]["thesis"]["0"]
    assert rep["total_deviation_pct"]["improved"] <= rep["total_deviation_pct"]["none"]
    sw = rep["exponent_sweep"]
    assert sw["n"] == list(range(1, 1025))
    assert min(sw["improved"]) == pytest.approx(rep["total_deviation_pct"]["improved"], rel=1e-5)
    assert min(sw["thesis"]) == pytest.approx(rep["total_deviation_pct"]["thesis"], rel=1e-5)


def test_sweep_equals_brute_force_for_every_exponent(wool):
    f = BTFFit(*wool.size, wool.samples)
    f.load(wool)
    f.fit_thesis(wool.frontal_index())
    f.specular_map()
    ns, sse_t, sse_i = SpecularSweep(f).sweep()
    b, gt, gi, L = _model_terms(f, wool)
    o = wool.images.astype(np.float64)
    for sse, g in ((sse_t, gt), (sse_i, gi)):
        brute = np.empty(1024)
        gk = np.ones_like(g)
        for k in range(1, 1025):                 # 1024 probes: what the sweep avoids
            gk = gk * g
            d = o - np.clip(b + gk[..., None] * L, 0.0, 1.0)
            brute[k - 1] = (d * d).sum()
        np.testing.assert_allclose(sse, brute, rtol=2e-5)
        assert int(np.argmin(sse)) == int(np.argmin(brute))


@pytest.mark.parametrize("variant,exponent", [("thesis", 37), ("improved", 200)])
def test_known_exponent_recovered_on_data_rendered_with_it(wool, variant, exponent):
    f = BTFFit(*wool.size, wool.samples)
    f.load(wool)
    f.fit_thesis(wool.frontal_index())
    f.specular_map()
    b, gt, gi, L = _model_terms(f, wool)
    g = gt if variant == "thesis" else gi
    rendered = np.clip(b + (g ** exponent)[..., None] * L, 0.0, 1.0)      # eq. 4.29 / 4.30 with the known n
    f.set_samples(rendered.astype(np.float32))
    ns, sse_t, sse_i = SpecularSweep(f).sweep()
    sse = sse_t if variant == "thesis" else sse_i
    assert int(ns[np.argmin(sse)]) == exponent
    assert sse.min() < 1e-6 * sse.max()
