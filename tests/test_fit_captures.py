"""Captures made elsewhere: backgrounds and masks, the DiLiGenT layout (per-light RGB intensities, mask.png,
Normal_gt.mat), texels whose usable lights cannot determine the normal, and a Bonn view that lacks lights."""
import json
import shutil
import struct
import zlib

import numpy as np
import pytest

from clothlab.fit.errors import FitError
from clothlab.fit.loader import load_stack
from clothlab.fit.matfile import read_mat_arrays, write_mat
from clothlab.fit.pipeline import FitParams, fit_stack
from clothlab.fit.probe import angle_map_deg
from clothlab.fit.stack import Stack
from clothlab.fit.synth_diligent import sphere_normals, write_diligent
from fit_data import bonn, lambert_params


@pytest.fixture(scope="module")
def diligent(tmp_path_factory):
    """A DiLiGenT-layout folder: 16-bit RGB sphere on black, 96 lights, RGB intensities, mask, Normal_gt.mat."""
    return write_diligent(tmp_path_factory.mktemp("dil") / "sphere", H=40, W=48, count=96, max_theta=60.0)


def _gt(H, W):
    return sphere_normals(H, W)


def test_diligent_folder_is_read_as_it_is(diligent):
    stack, _ = load_stack(diligent)
    n, mask = _gt(40, 48)
    assert stack.kind == "diligent" and stack.samples == 96 and stack.size == (40, 48)
    assert stack.intensity.shape == (96, 3) and np.all(stack.intensity >= 0.6)
    np.testing.assert_array_equal(stack.mask, mask)                      # mask.png, used without asking
    np.testing.assert_allclose(stack.gt[mask], n[mask], atol=1e-6)        # Normal_gt.mat, parsed here
    inten = np.loadtxt(diligent / "light_intensities.txt")
    names = (diligent / "filenames.txt").read_text().split()
    # images sorted by ring: each stack image is its file, and its intensity the file's line
    k = stack.names.index(str(diligent / names[5]))
    np.testing.assert_allclose(stack.intensity[k], inten[5])
    L = np.loadtxt(diligent / "light_directions.txt")
    np.testing.assert_allclose(stack.lights[k], L[5] / np.linalg.norm(L[5]), atol=1e-7)


@pytest.mark.parametrize("method", ["thesis", "robust"])
def test_diligent_folder_fits_out_of_the_box(diligent, tmp_path, run_cli, method):
    """Lambert with attached shadows at exactly 0, divided by the RGB intensities: both methods are exact up to
    16-bit quantisation; the background is no data, counted apart."""
    out = tmp_path / "out"
    r = run_cli("fit", diligent, "--out", out, "--method", method, "--no-figures")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    _, mask = _gt(40, 48)
    ae = rep["angular_error_deg"]
    assert ae["gt"].endswith("Normal_gt.mat") and ae["texels"] == mask.sum()
    assert ae["mean"] < 0.05 and ae["p99"] < 0.2 and ae["max"] < 1.0, ae
    assert rep["background_texels"] == (~mask).sum() and rep["object_texels"] == mask.sum()
    assert rep["unusable_texels"] == 0 and rep["undetermined_texels"] == 0
    import cv2

    png = cv2.imread(str(out / "normal.png"), cv2.IMREAD_UNCHANGED)
    assert png.shape == (40, 48, 4)
    np.testing.assert_array_equal(png[..., 3] == 255, mask)               # alpha 0 = no data
    nrm = np.load(out / "normal.npy")
    assert np.isfinite(nrm).all() and np.all(nrm[~mask] == [0, 0, 1])        # no data: flagged, not NaN
    np.testing.assert_array_equal(cv2.imread(str(out / "background.png"), cv2.IMREAD_UNCHANGED) == 255, ~mask)
    assert not cv2.imread(str(out / "unusable.png"), cv2.IMREAD_UNCHANGED).any()
    conf = np.load(out / "confidence.npy")
    assert conf.shape == (40, 48, 3) and np.all(conf[~mask, 0] == 0.0) and np.all(conf[mask, 1] > 1e-3)


def test_without_intensities_the_fit_would_be_off(diligent, tmp_path):
    """The RGB intensities matter: ignoring them (each channel scaled by 0.6-1.0 per light) moves the normals."""
    stack, _ = load_stack(diligent)
    right = fit_stack(stack, FitParams(compare=False, kmax=8)).report["angular_error_deg"]["mean"]
    stack.intensity = None
    wrong = fit_stack(stack, FitParams(compare=False, kmax=8)).report["angular_error_deg"]["mean"]
    assert wrong > 10 * right + 0.5, (right, wrong)


def _sphere_stack(N=48, ambient=0.1, count=50, max_theta=75.0):
    """Sphere on a black background (no mask), Lambert + ambient: shadows are not black on the object."""
    from clothlab.fit.synth_diligent import render_sphere
    from clothlab.fit.synth_objects import hemisphere

    L = hemisphere(count, max_theta)
    imgs, n, mask = render_sphere(N, N, L, np.ones((count, 3)), ambient=ambient)
    imgs = (np.rint(imgs * 65535) / 65535).astype(np.float32)
    th = np.degrees(np.arccos(L[:, 2]))
    ph = np.degrees(np.arctan2(L[:, 1], L[:, 0])) % 360
    o = np.lexsort((ph, th))
    st = Stack(imgs[o], L[o], th[o], ph[o], (np.round(th[o] / 15) * 15).astype(int), source="sphere", kind="stack")
    return st, n, mask


def test_background_dark_in_every_image_is_not_counted_and_not_refused():
    """The object covers ~55 % of the image; without the background rule the black texels would be 'unusable' and,
    counted in the black-sample check, would hold the ambient at 0 and bias the robust fit."""
    st, n, mask = _sphere_stack(N=48)
    for method in ("thesis", "robust"):
        rep = fit_stack(st, FitParams(method=method, compare=False, kmax=8), gt=n).report
        assert rep["background_texels"] == (~mask).sum() and rep["unusable_texels"] == 0
        assert rep["background"]["source"] == "dark in every image"
        if method == "robust":             # (the thesis LS has no max(): attached shadows at the ambient pull it off)
            assert rep["ambient"]["held_at_zero"] is False      # the ambient check counts object texels only
            assert rep["angular_error_deg"]["mean"] < 0.05, rep["angular_error_deg"]


def test_refusal_counts_object_texels_only():
    """Most of the image is background; half of the object saturated in every sample but 3 -> refused, naming the
    object texels; a quarter -> fitted."""
    st, n, mask = _sphere_stack(N=48)
    ys, xs = np.nonzero(mask)
    for frac, refused in ((0.6, True), (0.25, False)):
        imgs = st.images.copy()
        sel = ys < np.percentile(ys, 100 * frac)
        imgs[3:, ys[sel], xs[sel]] = 1.0
        s2 = Stack(imgs, st.lights, st.theta, st.phi, st.rings, source="half-saturated", kind="stack")
        if refused:
            with pytest.raises(FitError, match=r"of the \d+ object texels of 48x48 cannot be fitted.*background"):
                fit_stack(s2, FitParams(compare=False, kmax=8))
        else:
            rep = fit_stack(s2, FitParams(compare=False, kmax=8)).report
            assert rep["unusable_texels"] == sel.sum()


def test_mask_flag_and_bad_mask(tmp_path, run_cli, diligent):
    import cv2

    d = tmp_path / "d"
    shutil.copytree(diligent, d)
    (d / "mask.png").unlink()
    m = np.zeros((40, 48), np.uint8)
    m[10:30, 14:34] = 255                               # a square inside the sphere
    cv2.imwrite(str(tmp_path / "m.png"), m)
    out = tmp_path / "o"
    r = run_cli("fit", d, "--out", out, "--mask", tmp_path / "m.png", "--no-figures")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["object_texels"] == 400 and "m.png" in rep["background"]["source"]
    cv2.imwrite(str(tmp_path / "small.png"), m[:20])
    r = run_cli("fit", d, "--out", tmp_path / "o2", "--mask", tmp_path / "small.png", "--no-figures")
    err = r.stderr.strip()
    assert r.returncode == 2 and len(err.splitlines()) == 1 and "small.png" in err and "48x20" in err, err
    assert not (tmp_path / "o2").exists()


def test_diligent_bad_lines_are_named(tmp_path, diligent):
    d = tmp_path / "d"
    shutil.copytree(diligent, d)
    lines = (d / "light_intensities.txt").read_text().splitlines()
    lines[6] = "0.5 -1 0.5"
    (d / "light_intensities.txt").write_text("\n".join(lines))
    with pytest.raises(FitError, match=r"light_intensities.txt: line 7: intensities must be positive"):
        load_stack(d)
    shutil.copy(diligent / "light_intensities.txt", d / "light_intensities.txt")
    lines = (d / "light_directions.txt").read_text().splitlines()
    (d / "light_directions.txt").write_text("\n".join(lines[:-1]))
    with pytest.raises(FitError, match=r"light_directions.txt: 95 light directions for the 96 images"):
        load_stack(d)


def test_mat_v5_plain_and_compressed_elements(tmp_path):
    """Level-5 .mat: the writer's plain element, and a zlib-compressed one (miCOMPRESSED, as MATLAB's -v7 save
    writes), both column-major; a v7.3 (HDF5) file is refused with a line."""
    a = np.arange(24, dtype=np.float64).reshape(2, 3, 4) * 0.5
    write_mat(tmp_path / "p.mat", "Normal_gt", a)
    np.testing.assert_array_equal(read_mat_arrays(tmp_path / "p.mat")["Normal_gt"], a)
    raw = (tmp_path / "p.mat").read_bytes()
    matrix = raw[128:]                                  # the miMATRIX element, tag included
    comp = zlib.compress(matrix)
    (tmp_path / "c.mat").write_bytes(raw[:128] + struct.pack("<II", 15, len(comp)) + comp)
    np.testing.assert_array_equal(read_mat_arrays(tmp_path / "c.mat")["Normal_gt"], a)
    (tmp_path / "h.mat").write_bytes(b"MATLAB 7.3".ljust(512, b" ") + b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    with pytest.raises(FitError, match="v7.3"):
        read_mat_arrays(tmp_path / "h.mat")


def test_texels_whose_lights_lie_on_one_cone_are_undetermined():
    """With the ambient fitted, a texel whose only usable lights are one ring (one elevation) cannot tell a tilt of
    n from a change of a: flagged, counted, normal (0, 0, 1), not fitted; the rest of the stack is fitted."""
    z_params = lambert_params()
    import tempfile

    with tempfile.TemporaryDirectory() as td:
        z, ngt, _ = bonn(td, "polyacryl", N=24, params=z_params)
        stack, _ = load_stack(z)
    imgs = stack.images.copy()
    ring45 = stack.rings == 45
    region = (slice(4, 10), slice(6, 12))
    for k in np.flatnonzero(~ring45):
        imgs[k][region] = 1.0                              # saturated: only the 18 lights at 45 degrees are usable
    s2 = Stack(imgs, stack.lights, stack.theta, stack.phi, stack.rings, source="cone", kind="btf")
    res = fit_stack(s2, FitParams(method="thesis", compare=False, kmax=8), gt=ngt)
    flagged = np.zeros(stack.size, bool)
    flagged[region] = True
    np.testing.assert_array_equal(res.unusable, flagged)
    assert res.report["undetermined_texels"] == 36 and res.report["conditioning"]["min_kappa"] > 0
    np.testing.assert_array_equal(res.normal[flagged], np.broadcast_to([0, 0, 1], (36, 3)))
    assert res.kappa[flagged].max() < 1e-4 < res.kappa[~flagged].min()
    assert angle_map_deg(res.normal, ngt)[~flagged].max() < 0.5


def test_a_bonn_view_that_lacks_lights_is_refused_unless_allowed(tmp_path, run_cli):
    import zipfile

    z, _, _ = bonn(tmp_path, "polyacryl", N=16, params=lambert_params())
    keep = ("tl000 pl000", "tl015 pl060", "tl030 pl090", "tl045 pl200", "tl060 pl270")
    part = tmp_path / "part.zip"
    with zipfile.ZipFile(z) as zi, zipfile.ZipFile(part, "w") as zo:
        for n in zi.namelist():
            if "tv000 pv000" in n and any(k in n for k in keep):
                zo.writestr(n, zi.read(n))
    out = tmp_path / "o"
    r = run_cli("fit", part, "--out", out, "--no-figures")
    err = r.stderr.strip()
    assert r.returncode == 2 and len(err.splitlines()) == 1, err
    assert "5 of 81 light directions of view tv000 pv000" in err and "--allow-partial" in err, err
    assert not out.exists()
    r = run_cli("fit", part, "--out", out, "--no-figures", "--allow-partial", "--method", "robust")
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("ambient", [True, False])
def test_kappa_is_the_eigenvalue_ratio_of_the_usable_lights(ambient):
    """fit.confidence's closed-form 3x3 eigenvalues against numpy, texel by texel, over each texel's own usable
    lights (random subsets clipped), for the centred (ambient fitted) and the plain moment matrix."""
    from clothlab.fit.confidence import texel_kappa
    from clothlab.fit.lstsq import BTFFit
    from clothlab.fit.synth_objects import hemisphere

    rng = np.random.default_rng(3)
    S, H, W = 24, 5, 19
    L = hemisphere(S, 70.0)
    imgs = rng.uniform(0.1, 0.9, (S, H, W, 3)).astype(np.float32)
    drop = rng.random((S, H, W)) < rng.uniform(0.0, 0.8, (1, H, W))
    imgs[drop] = 1.0                                      # saturated: not usable
    th = np.degrees(np.arccos(L[:, 2]))
    fit = BTFFit(H, W, S)
    fit.set_samples(imgs)
    fit.set_lights(L, (np.round(th / 15) * 15).astype(int) * 0)
    kappa, count = texel_kappa(fit, ambient)
    for i in range(H):
        for j in range(W):
            u = ~drop[:, i, j]
            assert count[i, j] == u.sum()
            Lu = L[u]
            M = Lu.T @ Lu - (np.outer(Lu.sum(0), Lu.sum(0)) / max(u.sum(), 1) if ambient else 0.0)
            ev = np.linalg.eigvalsh(M)
            ref = max(ev[0], 0.0) / ev[-1] if ev[-1] > 0 else 0.0
            assert abs(kappa[i, j] - ref) <= 2e-4 + 1e-3 * ref, (i, j, u.sum(), kappa[i, j], ref)


def test_masked_out_texels_carry_no_normal(diligent):
    """A mask that leaves out lit object texels: they are background, (0, 0, 1) in the maps, not fitted results."""
    stack, _ = load_stack(diligent)
    m = stack.mask.copy()
    m[:, :24] = False
    stack.mask = m
    res = fit_stack(stack, FitParams(compare=False, kmax=8))
    np.testing.assert_array_equal(res.background, ~m)
    assert np.all(res.normal[~m] == [0, 0, 1])
    assert res.report["angular_error_deg"]["texels"] == m.sum() and res.report["object_texels"] == m.sum()


def test_a_glossy_object_covering_a_third_of_the_image_fits_from_the_cli(tmp_path, run_cli):
    """The capture that was refused: 50 lights, 16-bit, a glossy sphere (highlight 4x the diffuse) on black covering
    ~28 % of the image, lights.json, no mask. Now the background is detected, not counted, and the fit runs."""
    import cv2

    from clothlab.fit.synth_diligent import render_sphere
    from clothlab.fit.synth_objects import hemisphere

    L = hemisphere(50, 75.0)
    imgs, n, mask = render_sphere(64, 64, L, np.ones((50, 3)), peak=4.0, exponent=50.0, radius=0.3)
    d = tmp_path / "cap"
    d.mkdir()
    entries = []
    for k, img in enumerate(imgs):
        cv2.imwrite(str(d / f"{k:02d}.png"), np.rint(img * 65535).astype(np.uint16)[:, :, ::-1])
        entries.append({"file": f"{k:02d}.png", "direction": L[k].tolist()})
    (d / "lights.json").write_text(json.dumps({"images": entries}))
    np.save(tmp_path / "gt.npy", np.where(mask[..., None], n, [0.0, 0.0, 1.0]).astype(np.float32))
    assert 0.2 < mask.mean() < 0.35
    out = tmp_path / "out"
    r = run_cli("fit", d, "--out", out, "--method", "robust", "--gt", tmp_path / "gt.npy", "--no-figures")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["background_texels"] == (~mask).sum() and rep["unusable_texels"] == 0
    assert rep["angular_error_deg"]["mean"] <= 3.0 and rep["angular_error_deg"]["max"] < 90.0, rep["angular_error_deg"]
    assert "background" in r.stdout


def test_gt_mat_with_zero_normals_outside_the_object_via_the_cli(tmp_path, run_cli, diligent):
    """--gt accepts DiLiGenT's Normal_gt.mat as it is: zero normals (outside the object) carry no truth and are
    left out of the errors; an all-zero map is refused."""
    d = tmp_path / "d"
    shutil.copytree(diligent, d)
    (d / "Normal_gt.mat").unlink()
    out = tmp_path / "o"
    r = run_cli("fit", d, "--out", out, "--gt", diligent / "Normal_gt.mat", "--no-figures")
    assert r.returncode == 0, r.stderr
    ae = json.loads((out / "report.json").read_text())["angular_error_deg"]
    _, mask = _gt(40, 48)
    assert ae["texels"] == mask.sum() and ae["mean"] < 0.05 and "gt" not in ae
    write_mat(tmp_path / "zero.mat", "Normal_gt", np.zeros((40, 48, 3)))
    r = run_cli("fit", d, "--out", tmp_path / "o2", "--gt", tmp_path / "zero.mat", "--no-figures")
    assert r.returncode == 2 and "zero.mat" in r.stderr and "not all zero" in r.stderr, r.stderr
