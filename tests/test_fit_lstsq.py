"""Least squares of the thesis (eq. 4.21-4.27): closed forms, structure, numpy reference, guards, error measure."""
import numpy as np
import pytest

from clothlab.fit.loader import load_stack
from clothlab.fit.lstsq import BTFFit
from clothlab.fit.numpy_ref import fit_probe_numpy
from clothlab.fit.pipeline import FitParams, fit_stack
from clothlab.fit.probe import angular_error_deg, ring_summary, total_deviation_pct
from clothlab.fit.specular import SpecularSweep
from clothlab.fit.stack import Stack, light_dir
from clothlab.fit.synth import bonn_angles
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
    tot = f.ring_sums()                            # closed-form path: device-side totals (what the bench reads back)
    f.fit_thesis(stack.frontal_index(), exact=True)
    er = f.err_ring.to_numpy().sum(axis=(0, 1))    # exact path: per texel
    np.testing.assert_allclose(f.mse.to_numpy(), mse, atol=1e-6)
    for k, lab in enumerate(f.ring_labels):
        assert er[k] == pytest.approx(sse[lab], rel=1e-4)
        assert tot[k] == pytest.approx(sse[lab], rel=1e-4)


def test_black_texels_are_counted_and_outputs_stay_finite(lambert):
    stack, _, _ = lambert
    imgs = stack.images.copy()
    imgs[:, 5:7, 9:11] = 0.0
    st = Stack(imgs, stack.lights, stack.theta, stack.phi, stack.rings, stack.names, "black", "btf")
    res = fit_stack(st, FitParams(compare=False, kmax=64))
    # black in every image: background (no data, counted apart), not a singular object texel
    assert res.report["background_texels"] == 4 and res.report["singular_texels"] == 0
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


# ---------------------------------------------------------------- closed-form ring errors (fit.lstsq_rings)
def _ring_stack(rng, H=4, W=21, clip=True):
    """Bonn-like rings with noisy, partly shadowed samples; clip=True adds grazing lights and bright texels, so some
    reconstructions clip at 0 and at 1. W = 21: the last block of eight texels is partly padding."""
    theta, phi, rings = [], [], []
    for th, n in ((0, 1), (15, 6), (30, 12), (45, 18), (60, 20), (75 if clip else 50, 24)):
        theta += [th] * n
        phi += list(np.linspace(0, 360, n, endpoint=False) + rng.uniform(0, 10))
        rings += [th] * n
    theta, phi, rings = map(np.array, (theta, phi, rings))
    L = light_dir(theta, phi)
    nrm = rng.normal(0, 0.35 if clip else 0.1, (H, W, 3))
    nrm[..., 2] = 1.0
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    alb = rng.uniform(0.2, 1.6 if clip else 0.6, (H, W, 3))
    img = alb[None] * (0.1 + np.einsum("hwc,sc->shw", nrm, L))[..., None]
    img += rng.normal(0, 0.03, img.shape)
    # inside (0, 1): no sample is clipped at the input (those never enter the fit: test_fit_clipped.py), while
    # reconstructions of the bright texels still clip, which is what the closed form must catch
    return Stack(np.clip(img, 0.01, 0.99).astype(np.float32), L, theta, phi, rings, [""] * len(L))


def _maps(f):
    return {k: getattr(f, k).to_numpy() for k in ("T", "n", "amb", "spec", "mse", "singular")}


@pytest.mark.parametrize("clip", [True, False])
def test_closed_form_ring_errors_equal_the_exact_reconstruction(clip):
    rng = np.random.default_rng(7 if clip else 8)
    st = _ring_stack(rng, clip=clip)
    f = BTFFit(*st.size, st.samples)
    f.load(st)
    assert f.ring_table is not None                    # ring-aligned: the closed-form path is taken
    f.cf_tau = 0.0                                     # no digits guard: closed form wherever nothing clips
    f.fit_thesis(0, exact=True)
    ex, ex_sums = _maps(f), f.ring_sums().copy()
    f.fit_thesis(0)
    cf, cf_sums = _maps(f), f.ring_sums()
    for k in ex:
        np.testing.assert_allclose(cf[k], ex[k], rtol=1e-4, atol=2e-5, err_msg=k)
    np.testing.assert_allclose(cf_sums[:f.n_rings], ex_sums[:f.n_rings], rtol=1e-4)
    # and what was computed is an error: clipped reconstructions differ from unclipped ones on this data
    q = f.amb.to_numpy()[None] + np.einsum("hwc,sc->shw", f.n.to_numpy(), st.lights)
    rec = f.T.to_numpy()[None] * q[..., None]
    clipped = ((rec < 0) | (rec > 1)).any(axis=-1)
    assert clipped.any() == clip


def test_without_the_bound_the_closed_form_misses_the_clipping():
    """The closed form is the unclipped error: a ring table whose ellipsoid is shrunk to its centre lets it run where
    lights clip, and the ring totals then differ from the exact reconstruction (so the bound is what protects them,
    and the closed-form branch is really taken)."""
    rng = np.random.default_rng(7)
    st = _ring_stack(rng, clip=True)
    f = BTFFit(*st.size, st.samples)
    f.load(st)
    f.cf_tau = 0.0
    f.fit_thesis(0, exact=True)
    ex = f.ring_sums()[:f.n_rings].copy()
    table = f.ring_table.to_numpy()
    table[:, 13:19] = 0.0                               # B = 0: n . l taken as n . c for every light of a ring
    f.ring_table.from_numpy(table)
    f.fit_thesis(0)
    cf = f.ring_sums()[:f.n_rings]
    assert np.abs(cf[-1] - ex[-1]) > 1e-3 * ex[-1]      # the grazing ring clips, and nothing caught it


def test_specular_map_and_sweep_need_a_fit_first():
    st = _ring_stack(np.random.default_rng(1), clip=False)
    f = BTFFit(*st.size, st.samples)
    f.load(st)
    with pytest.raises(RuntimeError, match="fit_thesis"):
        f.specular_map()
    f.fit_thesis(0)
    with pytest.raises(RuntimeError, match="specular_map"):
        SpecularSweep(f)


def test_ring_bound_holds_every_light_and_is_tight_on_a_circle():
    from clothlab.fit.lstsq_rings import ring_stats

    rng = np.random.default_rng(2)
    st = _ring_stack(rng)
    R = ring_stats(st.lights, st.rings, np.ones(st.samples, bool)).astype(np.float64)
    n = rng.normal(size=(500, 3))
    for r, lab in enumerate(np.unique(st.rings)):
        Lr = st.lights[st.rings == lab]
        c = R[r, 10:13]
        xx, yy, zz, xy, xz, yz = R[r, 13:19]
        B = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        rad = np.sqrt(np.einsum("ni,ij,nj->n", n, B, n))
        dots = (Lr - c) @ n.T                           # n . (l_k - c) for every light and direction
        assert (np.abs(dots) <= rad + 1e-6).all()
        # lights on a circle about z: the bound is the largest |n . (l - c)| itself, up to the azimuth sampling
        if len(Lr) > 1:
            ratio = np.abs(dots).max(axis=0) / rad
            assert ratio.min() > np.cos(np.pi / len(Lr)) - 1e-6


def test_a_mask_that_splits_a_ring_takes_the_exact_path_and_matches_numpy():
    rng = np.random.default_rng(4)
    st = _ring_stack(rng, clip=False)
    use = np.ones(st.samples, bool)
    use[[3, 40, 41, 60]] = False                        # parts of rings 15, 45 and 60
    f = BTFFit(*st.size, st.samples)
    f.load(st, use)
    assert f.ring_table is None
    f.fit_thesis(0)
    ref, sse, mse = fit_probe_numpy(st.images, st.lights, st.rings, use)
    np.testing.assert_allclose(f.n.to_numpy(), ref["n"], atol=1e-4)
    np.testing.assert_allclose(f.mse.to_numpy(), mse, atol=1e-6)
    sums = f.ring_sums()
    for k, lab in enumerate(f.ring_labels):
        assert sums[k] == pytest.approx(sse[lab], rel=1e-4)


@pytest.mark.parametrize("robust", [False, True])
def test_specular_map_is_the_frontal_residual_of_the_last_fit(lambert, robust):
    stack, _, _ = lambert
    f = BTFFit(*stack.size, stack.samples)
    f.load(stack)
    fr = stack.frontal_index()
    f.fit_robust(fr, iters=2) if robust else f.fit_thesis(fr)
    f.specular_map()
    T, n, a = f.T.to_numpy(), f.n.to_numpy(), f.amb.to_numpy()
    nl = n @ stack.lights[fr]
    if robust:
        nl = np.maximum(nl, 0.0)                        # the robust fit restores max() (eq. 4.29 with it)
    want = stack.images[fr] - T * (a + nl)[..., None]
    np.testing.assert_allclose(f.spec.to_numpy(), want, atol=2e-6)
