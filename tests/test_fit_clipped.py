"""Clipped samples (saturated, black, not finite) never enter the fit; texels with too few usable samples are marked
and counted; a stack where most texels are unusable is refused with one line (exit 2, nothing written)."""
import json

import numpy as np
import pytest

from clothlab.fit.errors import FitError
from clothlab.fit.loader import load_stack
from clothlab.fit.numpy_ref import clipped_numpy, fit_numpy
from clothlab.fit.pipeline import FitParams, fit_stack
from clothlab.fit.probe import angle_map_deg, unit_normals
from clothlab.fit.report import write_output
from clothlab.fit.stack import Stack, light_dir
from fit_data import bonn, lambert_params


def _flat_stack(folder, value, n_lights=12, N=16):
    """A lights.json stack whose every pixel of every image is `value` (8-bit PNG)."""
    import cv2

    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    L = light_dir(rng.uniform(5, 60, n_lights), rng.uniform(0, 360, n_lights))
    entries = []
    for k, l in enumerate(L):
        cv2.imwrite(str(folder / f"i{k}.png"), np.full((N, N, 3), value, np.uint8))
        entries.append({"file": f"i{k}.png", "direction": [float(x) for x in l]})
    (folder / "lights.json").write_text(json.dumps({"images": entries}))
    return folder


@pytest.mark.parametrize("value, needle", [(255, "usable samples"), (0, "usable samples"), (128, "singular")])
@pytest.mark.parametrize("method", ["thesis", "robust"])
def test_saturated_black_or_constant_stack_is_refused(tmp_path, run_cli, value, needle, method):
    src = _flat_stack(tmp_path / "stack", value)
    out = tmp_path / "out"
    r = run_cli("fit", src, "--out", out, "--method", method, "--no-figures")
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, r.stderr, r.stdout)
    assert "Traceback" not in r.stderr and len(err.splitlines()) == 1, err
    assert "cannot be fitted" in err and needle in err and "stack" in err, err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["stack"]


@pytest.fixture(scope="module")
def lambert(tmp_path_factory):
    z, ngt, _ = bonn(tmp_path_factory.mktemp("lambert"), "polyacryl", N=24, params=lambert_params())
    stack, _ = load_stack(z)
    return stack, ngt


def _with(stack, images):
    return Stack(images, stack.lights, stack.theta, stack.phi, stack.rings, stack.names, "edited", "btf")


def test_an_all_nan_stack_is_refused(lambert):
    stack, _ = lambert
    with pytest.raises(FitError, match="cannot be fitted"):
        fit_stack(_with(stack, np.full_like(stack.images, np.nan)), FitParams(compare=False, kmax=8))


@pytest.mark.parametrize("method", ["thesis", "robust"])
def test_clipped_samples_do_not_enter_the_fit(lambert, method):
    """Lambert data: the fit over any subset of the samples is exact, so texels whose brightest samples are
    replaced by saturated values, or some samples by NaN or black, keep their true normals, while a least squares
    that takes those samples in is pulled off."""
    stack, ngt = lambert
    imgs = stack.images.copy()
    rng = np.random.default_rng(1)
    region = (slice(4, 12), slice(6, 14))
    for k in rng.choice(stack.samples, 20, replace=False):
        imgs[k][region] = 1.0                          # saturated
    imgs[3][2:4, 2:4] = np.nan                         # not finite
    imgs[7][2:4, 2:4] = 0.0                            # black
    res = fit_stack(_with(stack, imgs), FitParams(method=method, compare=False, kmax=16), gt=ngt)
    ang = angle_map_deg(res.normal, ngt)
    assert ang[region].max() < 0.3 and ang[2:4, 2:4].max() < 0.3, (ang[region].max(), ang[2:4, 2:4].max())
    rep = res.report
    clip = clipped_numpy(imgs)                          # the rule, in numpy: what the kernels must have counted
    assert clip[:, region[0], region[1]].sum() >= 20 * 64 and clip[:, 2:4, 2:4].sum() >= 8
    assert rep["clipped"]["samples"] == clip.sum()
    assert rep["clipped"]["texels_with_clipped_samples"] == clip.any(axis=0).sum()
    assert rep["unusable_texels"] == 0 and not res.unusable.any()
    if method == "thesis":                              # the same as the numpy reference over the usable samples
        ref = fit_numpy(imgs, stack.lights)
        np.testing.assert_allclose(res.n_raw, ref["n"], atol=2e-4)
    # taken in as data, the saturated samples pull the plain least squares far off
    plain = fit_numpy(np.where(np.isnan(imgs), 0.0, imgs) * 0.99, stack.lights)     # x 0.99: none saturated
    assert angle_map_deg(unit_normals(plain["n"]), ngt)[region].mean() > 2.0


def test_texels_with_too_few_usable_samples_are_marked_counted_and_written(lambert, tmp_path):
    stack, ngt = lambert
    imgs = stack.images.copy()
    keep = [0, 20, 40, 60, 80]                          # 5 usable samples < min_usable (6)
    for k in range(stack.samples):
        if k not in keep:
            imgs[k][5:8, 9:12] = 1.0
    res = fit_stack(_with(stack, imgs), FitParams(compare=False, kmax=16), gt=ngt)
    mask = np.zeros(stack.size, bool)
    mask[5:8, 9:12] = True
    np.testing.assert_array_equal(res.unusable, mask)
    assert res.report["unusable_texels"] == 9 and res.report["singular_texels"] == 9
    assert res.report["angular_error_deg"]["texels"] == 24 * 24 - 9      # the error covers the usable texels
    np.testing.assert_array_equal(res.normal[mask], np.broadcast_to([0, 0, 1], (9, 3)))
    out = write_output(res, tmp_path / "o", figures=False)
    import cv2

    png = cv2.imread(str(out / "unusable.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(png == 255, mask)
    assert json.loads((out / "report.json").read_text())["unusable_texels"] == 9
