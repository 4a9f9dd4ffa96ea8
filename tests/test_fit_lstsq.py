"""Least squares of the thesis (eq. 4.21-4.27): closed forms, structure, numpy reference, guards, error measure."""
import numpy as np
import pytest

from fit.loader import load_stack
from fit.lstsq import BTFFit
from fit.numpy_ref import fit_probe_numpy
from fit.pipeline import FitParams, fit_stack
from fit.probe import angular_error_deg, ring_summary, total_deviation_pct
from fit.stack import Stack, light_dir
from fit.synth import bonn_angles
from fit_data import AMBIENT, bonn, lambert_params


@pytest.fixture(scope="module")
def lambert(tmp_path_factory):
    z, ngt, agt = bonn(tmp_path_factory.mktemp("lambert"), "polyacryl", N=32, params=lambert_params())
    stack, _ = load_stack(z)
    return stack, ngt, agt


def test_lambert_normals_within_half_degree_and_ambient_recovered(lambert):
    stack, ngt, agt = lambert
    tilt = np.degrees(np.arccos(ngt[..., 2]))
    assert tilt.max() < 14.0 and tilt.max() > 3.0      # relief is real, yet n.l > 0 for every light (no max())
    res = fit_stack(stack, FitParams(compare=False), gt=ngt)
    ae = angular_error_deg(res.normal, ngt)
    assert ae["mean"] < 0.2 and ae["p95"] < 0.5, ae
    nlen = np.linalg.norm(res.n_raw, axis=-1)
    # P = alpha (A + n.l) = T (a + n'.l) with n' = n / (A + n.lbar): a / |n'| = A, |n'| T = alpha
    assert np.abs(res.ambient / nlen - AMBIENT).max() < 0.01
    alb_err = np.abs(nlen[..., None] * res.diffuse - agt)
    assert alb_err.mean() < 0.5 / 255.0 and alb_err.max() < 4.0 / 255.0
    assert res.report["singular_texels"] == 0


def _dense_lstsq(P, L):
    """eq. 4.23 literally: A (3S x 6), b (3S), x = argmin |Ax - b| (numpy), T = mean of the samples."""
    T = P.mean(axis=0)
    rows, b = [], []
    for i in range(len(L)):
        for c in range(3):
            r = np.zeros(6)
            r[:3] = L[i] * T[c]
            r[3 + c] = T[c]
            rows.append(r)
            b.append(P[i, c])
    return np.linalg.lstsq(np.array(rows), np.array(b), rcond=None)[0]


def test_structured_solution_equals_dense_243x6_least_squares():
    rng = np.random.default_rng(3)
    S, H, W = 20, 3, 4
    lights = light_dir(rng.uniform(0, 70, S), rng.uniform(0, 360, S))
    rings = np.zeros(S, int)
    images = rng.uniform(0.05, 0.95, (S, H, W, 3)).astype(np.float32)
    f = BTFFit(H, W, S)
    f.load(Stack(images, lights, np.zeros(S), np.zeros(S), rings, [""] * S))
    f.fit_thesis(0)
    n, a = f.n.to_numpy(), f.amb.to_numpy()
    for y in range(H):
        for x in range(W):
            sol = _dense_lstsq(images[:, y, x].astype(np.float64), lights)
            np.testing.assert_allclose(n[y, x], sol[:3], atol=2e-4)
            np.testing.assert_allclose(sol[3:], [a[y, x]] * 3, atol=2e-4)   # ambient grey by construction


def test_numpy_reference_agrees_with_taichi(tmp_path):
    z, _, _ = bonn(tmp_path, "wool", N=24)
    stack, _ = load_stack(z)
    f = BTFFit(*stack.size, stack.samples)
    f.load(stack)
    f.fit_thesis(stack.frontal_index())
    ref, sse, mse = fit_probe_numpy(stack.images, stack.lights, stack.rings)
    np.testing.assert_allclose(f.n.to_numpy(), ref["n"], atol=1e-4)
    np.testing.assert_allclose(f.amb.to_numpy(), ref["a"], atol=1e-4)
    np.testing.assert_allclose(f.T.to_numpy(), ref["T"], atol=1e-5)
    np.testing.assert_allclose(f.mse.to_numpy(), mse, atol=1e-6)
    er = f.err_ring.to_numpy().sum(axis=(0, 1))
    tot = f.ring_tot.to_numpy()                    # the device-side totals (what the bench reads back)
    for k, lab in enumerate(f.ring_labels):
        assert er[k] == pytest.approx(sse[lab], rel=1e-4)
        assert tot[k] == pytest.approx(sse[lab], rel=1e-4)


def test_black_texels_are_counted_and_outputs_stay_finite(lambert):
    stack, _, _ = lambert
    imgs = stack.images.copy()
    imgs[:, 5:7, 9:11] = 0.0
    st = Stack(imgs, stack.lights, stack.theta, stack.phi, stack.rings, stack.names, "black", "btf")
    res = fit_stack(st, FitParams(compare=False, kmax=64))
    assert res.report["singular_texels"] == 4
    for arr in (res.normal, res.ambient, res.specular, res.diffuse, res.mse["improved"]):
        assert np.isfinite(arr).all()
    np.testing.assert_array_equal(res.normal[5:7, 9:11], np.broadcast_to([0, 0, 1], (2, 2, 3)))


def test_total_deviation_on_hand_computed_2x2():
    orig = np.array([[[0.5, 0.2, 0.0], [1.0, 1.0, 1.0]], [[0.0, 0.3, 0.1], [0.25, 0.25, 0.25]]])
    recon = np.array([[[0.4, 0.2, 0.0], [1.3, 1.0, 1.0]], [[-0.2, 0.3, 0.1], [0.25, 0.45, 0.25]]])
    # differences after clip(recon, 0, 1): 0.1 (one value) and 0.2 (one value); 12 values in all
    assert total_deviation_pct(orig, recon) == pytest.approx(100 * (0.1 ** 2 + 0.2 ** 2) / 12)
    # the per-ring bookkeeping: two rings of 1 and 3 samples on a 2x2 image
    err = np.zeros((2, 2, 8))
    err[..., 0] = 0.03            # sum over 1 sample x 3 channels per texel
    err[..., 1] = 0.09            # sum over 3 samples x 3 channels per texel
    tot, per, mse = ring_summary(err, [0, 15], [1, 3], [0, 15], 2, 2)
    assert per == {"0": pytest.approx(1.0), "15": pytest.approx(1.0)}
    assert tot == pytest.approx(1.0) and mse == pytest.approx(0.01)


def test_exclude_rings_fits_only_the_remaining_samples(lambert):
    stack, ngt, _ = lambert
    res = fit_stack(stack, FitParams(exclude_rings=(60, 75), compare=False, kmax=64), gt=ngt)
    use = ~np.isin(stack.rings, [60, 75])
    ref, sse, _ = fit_probe_numpy(stack.images, stack.lights, stack.rings, use)
    np.testing.assert_allclose(res.n_raw, ref["n"], atol=1e-4)
    assert res.report["samples_fitted"] == 37 == len(bonn_angles()) - 44
    used = sum(sse[r] for r in (0, 15, 30, 45))
    assert res.report["total_deviation_pct"]["none"] == pytest.approx(100 * used / (3 * 32 * 32 * 37), rel=1e-4)
    assert set(res.report["per_ring_pct"]["none"]) == {"0", "15", "30", "45", "60", "75"}   # still probed
