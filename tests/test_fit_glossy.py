"""Where least squares fails: glossy, curved, shadowed objects (fit.synth_objects) and the robust fit's targets at
the extremes; stacks as users have them (50 generic lights, 16-bit grey, per-light intensities) through the CLI."""
import json

import numpy as np
import pytest

from clothlab.fit.errors import FitError
from clothlab.fit.loader import load_stack
from clothlab.fit.pipeline import FitParams, fit_stack
from clothlab.fit.synth_objects import ObjectParams, hemisphere, write_object_stack
from fit_data import bonn, lambert_params

N = 48


def _obj(tmp, name, **kw):
    f = write_object_stack(tmp / name, name, N=N, p=ObjectParams(**kw))
    stack, _ = load_stack(f.parent)
    return stack, np.load(f.parent / "normal_gt.npy")


def _ae(stack, gt, method, **kw):
    rep = fit_stack(stack, FitParams(method=method, compare=False, kmax=kw.pop("kmax", 16), **kw), gt=gt).report
    return rep["angular_error_deg"], rep


def test_hemisphere_lights_are_spread_over_the_cap():
    L = hemisphere(50, 75.0)
    assert L.shape == (50, 3) and np.allclose(np.linalg.norm(L, axis=1), 1.0)
    theta = np.degrees(np.arccos(L[:, 2]))
    assert theta.min() < 10.0 and 70.0 < theta.max() <= 75.0
    # evenly spread: every light's nearest neighbour is about as far as the others' (no clusters, no holes)
    d = np.degrees(np.arccos(np.clip(L @ L.T, -1, 1))) + np.eye(50) * 1e3
    nn = d.min(axis=1)
    assert nn.max() < 1.6 * nn.min()


@pytest.mark.parametrize("name, kw", [("sphere", dict(peak=1.0, exponent=50)),
                                      ("bumps", dict(peak=4.0, exponent=200)),
                                      ("sphere", dict(peak=2.0, exponent=50, ambient=0.1))])
def test_glossy_cast_shadows_50_lights_robust_within_3_degrees(tmp_path, name, kw):
    """Peak specular >= diffuse, cast shadows, 50 lights: the thesis LS fails, the robust fit holds the target."""
    stack, gt = _obj(tmp_path, name, **kw)
    assert stack.samples == 50
    thesis, _ = _ae(stack, gt, "thesis")
    robust, rep = _ae(stack, gt, "robust")
    assert thesis["mean"] > 2.5, thesis                                  # a stack where least squares fails
    assert robust["mean"] <= 3.0 and robust["over_30_pct"] <= 0.5, robust
    assert rep["ambient"]["held_at_zero"] == (kw.get("ambient", 0.0) == 0.0)    # the automatic check


@pytest.mark.parametrize("name", ["sphere", "bumps"])
def test_lambertian_with_cast_shadows_robust_within_1_5_degrees(tmp_path, name):
    stack, gt = _obj(tmp_path, name, peak=0.0, ambient=0.1)
    thesis, _ = _ae(stack, gt, "thesis")
    robust, _ = _ae(stack, gt, "robust")
    assert robust["mean"] <= 1.5 and robust["mean"] < thesis["mean"], (robust, thesis)


def test_where_least_squares_is_exact_robust_is_at_most_0_2_degrees_worse(tmp_path):
    """Lambert, no shadows, n . l > 0 for every light: the thesis LS is exact up to quantisation."""
    z, gt, _ = bonn(tmp_path, "polyacryl", N=32, params=lambert_params())
    stack, _ = load_stack(z)
    thesis, _ = _ae(stack, gt, "thesis")
    for m in ("trimmed", "trimmed-irls", "ls-irls"):
        r, _ = _ae(stack, gt, m)
        assert r["mean"] <= thesis["mean"] + 0.2, (m, r, thesis)


def test_ls_start_irls_keeps_the_wrong_split_the_trimmed_start_does_not(tmp_path):
    """The IRLS alone (no lobe refit of the normals, which repairs most of either start)."""
    stack, gt = _obj(tmp_path, "bumps", peak=2.0, exponent=30, ambient=0.1)
    ls_start, _ = _ae(stack, gt, "ls-irls", lobe_refit=False)
    trimmed, _ = _ae(stack, gt, "trimmed-irls", lobe_refit=False)
    assert trimmed["mean"] < 0.5 * ls_start["mean"], (trimmed, ls_start)


def test_three_lights_fit_with_the_ambient_held_at_zero_and_thesis_refused(tmp_path):
    stack, gt = _obj(tmp_path, "bumps", peak=0.0, shadows=False, count=3, max_theta=35.0)
    assert stack.samples == 3
    r, rep = _ae(stack, gt, "robust", min_usable=3)
    assert rep["ambient"]["held_at_zero"] and r["mean"] < 1.0, (r, rep["ambient"])
    with pytest.raises(FitError, match="cannot be separated"):
        fit_stack(stack, FitParams(method="thesis", compare=False))
    with pytest.raises(FitError, match="--ambient fit"):
        fit_stack(stack, FitParams(method="robust", ambient="fit", compare=False))


@pytest.mark.parametrize("exponent", [10, 50, 200])
def test_specular_exponent_recovered_within_25_percent(tmp_path, exponent):
    """The extremes of 10-200 and one between: after the robust fit the diffuse part is refitted with the lobe
    modelled (fit.lobe), so a broad lobe is no longer absorbed by it; without that refit it is (10 -> ~60)."""
    stack, gt = _obj(tmp_path, "sphere", peak=1.0, exponent=exponent, lights="bonn81", shadows=False)
    _, rep = _ae(stack, gt, "robust", kmax=400)
    k = rep["exponent"]["improved"]
    assert abs(k - exponent) <= 0.25 * exponent, rep["exponent"]
    assert abs(rep["lobe_refit"]["exponent"] - exponent) <= 0.25 * exponent, rep["lobe_refit"]
    if exponent == 10:                      # what the refit fixes: the broad lobe absorbed by the diffuse fit
        _, plain = _ae(stack, gt, "robust", kmax=400, lobe_refit=False)
        assert plain["exponent"]["improved"] > 1.5 * exponent, plain["exponent"]


def test_50_light_generic_stack_end_to_end_through_the_cli(tmp_path, run_cli):
    src, out = tmp_path / "glossy", tmp_path / "fit"
    r = run_cli("synth", "sphere", "--out", src, "--size", N, "--peak", 2, "--exponent", 50, "--grey",
                "--intensities")
    assert r.returncode == 0, r.stderr
    lights = json.loads((src / "lights.json").read_text())["images"]
    assert len(lights) == 50 and all(0.6 <= e["intensity"] <= 1.0 for e in lights)
    import cv2

    img = cv2.imread(str(src / lights[0]["file"]), cv2.IMREAD_UNCHANGED)
    assert img.dtype == np.uint16 and img.ndim == 2                        # 16-bit grey
    r = run_cli("fit", src, "--out", out, "--method", "robust", "--gt", src / "normal_gt.npy", "--no-figures",
                "--compare")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["samples"] == 50 and rep["input_kind"] == "stack" and len(rep["light_intensities"]) == 50
    assert rep["method"] == "trimmed-irls" and rep["ambient"]["held_at_zero"] is True
    ae = rep["angular_error_deg"]
    assert ae["mean"] <= 3.0 and ae["over_30_pct"] <= 0.5, ae
    assert rep["methods"]["thesis"]["angular_error_deg"]["mean"] > ae["mean"]
    # the intensities matter: ignoring them (a lights.json without) makes the same fit worse
    for e in lights:
        del e["intensity"]
    (src / "lights.json").write_text(json.dumps({"images": lights}))
    r = run_cli("fit", src, "--out", tmp_path / "fit2", "--method", "robust", "--gt", src / "normal_gt.npy",
                "--no-figures")
    assert r.returncode == 0, r.stderr
    worse = json.loads((tmp_path / "fit2" / "report.json").read_text())["angular_error_deg"]
    assert worse["mean"] > 1.5 * ae["mean"], (worse, ae)


@pytest.mark.parametrize("args, needle", [(["--exponent", "nan"], "--exponent"), (["--peak", "-1"], "--peak"),
                                          (["--ambient", "inf"], "--ambient"), (["--size", "4"], "--size")])
def test_synth_object_options_out_of_range_are_refused(tmp_path, run_cli, args, needle):
    out = tmp_path / "o"
    r = run_cli("synth", "sphere", "--out", out, *args)
    err = r.stderr.strip()
    assert r.returncode == 2 and len(err.splitlines()) == 1 and needle in err and "Traceback" not in err, err
    assert not out.exists()
