"""`clothlab synth` / `clothlab fit` through the real console script: outputs, report contract, bad input."""
import json
import shutil
import zipfile

import numpy as np
import pytest
from PIL import Image

from clothlab.fit.synth import write_bonn
from fit_data import extract

REPORT_KEYS = {"samples", "size", "method", "seconds", "total_deviation_pct", "per_ring_pct", "exponent",
               "exponent_sweep", "rmse", "psnr_db", "singular_texels", "normal_convention"}
OUTPUTS = {"normal.png", "normal16.png", "normal.npy", "ambient.png", "diffuse.png", "albedo.png", "specular.png",
           "unusable.png", "report.json", "report.md", "fig_reconstruction.png", "fig_difference.png", "fig_mse_hist.png",
           "fig_light_disc.png"}


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory):
    from conftest import clothlab

    d = tmp_path_factory.mktemp("synth")
    r = clothlab("synth", "corduroy", "--out", d, "--size", 24, "--seed", 3)
    assert r.returncode == 0, r.stderr
    return d


def test_synth_writes_bonn_zip_with_two_views_and_ground_truth(synth_dir, tmp_path):
    z = synth_dir / "UBO_CORDUROY24.zip"
    with zipfile.ZipFile(z) as zf:
        names = zf.namelist()
    assert len(names) == 162 and {n.split("/")[0] for n in names} == {"corduroy_tv000_pv000", "corduroy_tv015_pv000"}
    ngt = np.load(synth_dir / "normal_gt.npy")
    assert ngt.shape == (24, 24, 3) and np.allclose(np.linalg.norm(ngt, axis=-1), 1, atol=1e-5)
    assert np.load(synth_dir / "albedo_gt.npy").shape == (24, 24, 3)
    # deterministic per seed, different for another seed
    same = write_bonn(tmp_path / "a", "corduroy", N=24, seed=3)
    other = write_bonn(tmp_path / "b", "corduroy", N=24, seed=4)
    with zipfile.ZipFile(z) as z0, zipfile.ZipFile(same) as z1, zipfile.ZipFile(other) as z2:
        n0 = names[5]
        assert z0.read(n0) == z1.read(n0)
        assert z0.read(n0) != z2.read(n0)


def test_fit_cli_outputs_and_report_contract(synth_dir, tmp_path, run_cli):
    out = tmp_path / "fit"
    r = run_cli("fit", synth_dir / "UBO_CORDUROY24.zip", "--out", out, "--gt", synth_dir / "normal_gt.npy",
                "--method", "robust", "--compare")
    assert r.returncode == 0, r.stderr
    assert OUTPUTS <= {p.name for p in out.iterdir()}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]      # no temp folder left behind
    rep = json.loads((out / "report.json").read_text())
    assert REPORT_KEYS <= set(rep)
    assert rep["samples"] == 81 and rep["size"] == [24, 24]
    assert rep["method"] == "trimmed-irls" and rep["method_requested"] == "robust"     # robust names the default
    assert set(rep["seconds"]) == {"load", "fit", "specular", "total"}
    for v in ("none", "thesis", "improved"):
        assert set(rep["per_ring_pct"][v]) == {"0", "15", "30", "45", "60", "75"}
    assert rep["exponent_sweep"]["n"] == list(range(1, 1025))
    assert set(rep["angular_error_deg"]) == {"mean", "median", "p95", "p99", "max", "over_30_pct", "over_90_pct",
                                             "texels"}
    assert set(rep["methods"]) == {"thesis", "trimmed-irls"}
    assert rep["unusable_texels"] == 0 and set(rep["clipped"]) >= {"samples", "texels_with_clipped_samples"}
    n = np.load(out / "normal.npy")
    png = np.asarray(Image.open(out / "normal.png"), np.float64)
    np.testing.assert_allclose(png / 255.0 * 2 - 1, n, atol=1.01 / 255 * 2)             # eq. 2.11, OpenGL green
    import cv2

    n16 = cv2.imread(str(out / "normal16.png"), cv2.IMREAD_UNCHANGED)[:, :, ::-1] / 65535.0 * 2 - 1
    assert n16.dtype == np.float64 and np.abs(n16 - n).max() < 2.0 / 65535 * 2         # 16-bit copy is finer
    # premultiplied ambient colour: ambient.png = a * T (eq. 4.14), a in ambient.npy
    amb = np.asarray(Image.open(out / "ambient.png"), np.float64) / 255.0
    diffuse = np.asarray(Image.open(out / "diffuse.png"), np.float64) / 255.0
    a = np.load(out / "ambient.npy")
    assert np.abs(amb - np.clip(a[..., None] * diffuse, 0, 1)).max() < 2.5 / 255.0
    # DirectX convention flips only the green channel
    out_dx = tmp_path / "fit_dx"
    r = run_cli("fit", synth_dir / "UBO_CORDUROY24.zip", "--out", out_dx, "--normal-convention", "directx",
                "--method", "robust", "--no-figures")
    assert r.returncode == 0, r.stderr
    dx = np.asarray(Image.open(out_dx / "normal.png"), np.int32)
    gl = png.astype(np.int32)
    assert np.abs(dx[..., 1] - (255 - gl[..., 1])).max() <= 1
    np.testing.assert_array_equal(dx[..., [0, 2]], gl[..., [0, 2]])
    rep_dx = json.loads((out_dx / "report.json").read_text())
    assert rep_dx["normal_convention"] == "directx"
    assert "methods" not in rep_dx           # without --compare only the chosen method is fitted


# ---------------------------------------------------------------- bad input: one line, exit 2, nothing written
@pytest.fixture(scope="module")
def frontal_folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    z = write_bonn(d / "src", "wool", N=16, seed=0)
    folder = extract(z, d / "unz") / "wool_tv000_pv000"
    return folder


def _copy(src, dst, keep=None):
    dst.mkdir(parents=True)
    files = sorted(src.iterdir())
    for f in files[:keep] if keep else files:
        shutil.copy(f, dst / f.name)
    return dst


def _case(name, src, tmp):
    """-> (input path, extra args, text the error must contain)."""
    d = tmp / name
    if name == "missing":
        return tmp / "nope.zip", [], "nope.zip"
    if name == "empty_folder":
        d.mkdir()
        return d, [], "empty"
    if name == "empty_zip":
        z = tmp / "empty.zip"
        zipfile.ZipFile(z, "w").close()
        return z, [], "empty"
    if name == "no_names_no_lights":
        d.mkdir()
        for k, f in enumerate(sorted(src.iterdir())[:8]):
            shutil.copy(f, d / f"photo{k}.jpg")
        return d, [], "lights.json"
    if name == "view_absent":
        return _copy(src, d), ["--view", "30,0"], "view tv=30 pv=0"
    if name == "duplicate_angles":
        _copy(src, d)
        shutil.copy(d / "00003 tl015 pl120 tv000 pv000.jpg", d / "09999 tl015 pl120 tv000 pv000.jpg")
        return d, [], "duplicate light angle tl=15 pl=120"
    if name == "fewer_than_3":
        return _copy(src, d, keep=2), [], "only 2 light"
    if name == "coplanar":
        d.mkdir()
        for f in sorted(src.iterdir()):
            if " tl045 " in f.name:
                shutil.copy(f, d / f.name)
        return d, ["--allow-partial"], "one plane"      # (18 of 81 lights: refused as partial without it)
    if name == "different_sizes":
        _copy(src, d)
        f = d / "00010 tl030 pl090 tv000 pv000.jpg"
        Image.open(f).resize((12, 16)).save(f)
        return d, [], "00010 tl030 pl090"
    if name == "truncated_image":
        _copy(src, d)
        f = d / "00020 tl045 pl020 tv000 pv000.jpg"
        f.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 2])
        return d, [], "00020 tl045 pl020"
    if name == "not_an_image":
        _copy(src, d)
        (d / "00030 tl045 pl220 tv000 pv000.jpg").write_text("this is not a JPEG")
        return d, [], "not an image"
    if name == "lights_json_malformed":
        d.mkdir()
        (d / "lights.json").write_text('{"images": [ {"file": "a.png", ')
        return d, [], "lights.json"
    if name == "lights_json_zero_direction":
        d.mkdir()
        imgs = sorted(src.iterdir())[:7]
        entries = [{"file": f.name, "direction": [0.1 * k, 0.2, 1.0]} for k, f in enumerate(imgs)]
        entries[4]["direction"] = [0, 0, 0]
        for f in imgs:
            shutil.copy(f, d / f.name)
        (d / "lights.json").write_text(json.dumps({"images": entries}))
        return d, [], "images[4]: 'direction' has zero length"
    raise KeyError(name)


BAD = ["missing", "empty_folder", "empty_zip", "no_names_no_lights", "view_absent", "duplicate_angles",
       "fewer_than_3", "coplanar", "different_sizes", "truncated_image", "not_an_image", "lights_json_malformed",
       "lights_json_zero_direction"]


@pytest.mark.parametrize("name", BAD)
def test_bad_input_one_line_exit_2_nothing_written(name, frontal_folder, tmp_path, run_cli):
    path, extra, needle = _case(name, frontal_folder, tmp_path)
    out = tmp_path / "out"
    r = run_cli("fit", path, "--out", out, *extra)
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and len(err.splitlines()) == 1, err
    assert needle in err, err
    assert str(path.name) in err or name.startswith("lights") or name == "no_names_no_lights"
    assert not out.exists()


def test_output_path_that_is_a_file_is_refused(frontal_folder, tmp_path, run_cli):
    out = tmp_path / "taken"
    out.write_text("keep me")
    r = run_cli("fit", frontal_folder, "--out", out)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "taken" in r.stderr and "is not a folder" in r.stderr
    assert out.read_text() == "keep me"
