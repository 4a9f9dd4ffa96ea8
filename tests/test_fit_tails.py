"""Robust where least squares fails, tails included: glossy objects with cast shadows (16-bit, 50 lights, highlights
up to 4x the diffuse) within 3 degrees mean and no texel more than 90 degrees off; woven BTFs (self-shadowing,
JPEG) without a heavy tail (mean within 1.5x the median); the percentiles in the report."""
import numpy as np
import pytest

from clothlab.fit.loader import load_stack
from clothlab.fit.pipeline import FitParams, fit_stack
from clothlab.fit.synth import DEFAULTS, params_for
from clothlab.fit.synth_diligent import write_diligent
from clothlab.fit.synth_objects import ObjectParams, write_object_stack
from fit_data import bonn


def _ae(stack, gt, method):
    return fit_stack(stack, FitParams(method=method, compare=False, kmax=8), gt=gt).report["angular_error_deg"]


@pytest.mark.parametrize("name, kw", [("sphere", dict(peak=4.0, exponent=10)), ("sphere", dict(peak=4.0, exponent=20)),
                                      ("sphere", dict(peak=4.0, exponent=50)), ("sphere", dict(peak=4.0, exponent=200)),
                                      ("bumps", dict(peak=4.0, exponent=20)), ("bumps", dict(peak=4.0, exponent=50)),
                                      ("bumps", dict(peak=2.0, exponent=100, ambient=0.1)),
                                      ("bumps", dict(peak=4.0, exponent=20, ambient=0.1))])
def test_glossy_with_cast_shadows_16bit_50_lights(tmp_path, name, kw):
    """Broad lobes (exponent 10-20) included: there the highlight lifts most lit samples and is no outlier; the
    robust fit holds the target with the lobe modelled in its normals (fit.robust_lobe)."""
    f = write_object_stack(tmp_path / name, name, N=48, p=ObjectParams(bits=16, **kw))
    stack, _ = load_stack(f.parent)
    gt = np.load(f.parent / "normal_gt.npy")
    assert stack.samples == 50
    thesis, robust = _ae(stack, gt, "thesis"), _ae(stack, gt, "robust")
    assert thesis["mean"] > 3.0, thesis                                   # least squares fails here
    assert robust["mean"] <= 3.0 and robust["over_90_pct"] == 0.0 and robust["max"] < 90.0, robust
    assert robust["median"] <= robust["p95"] <= robust["p99"] <= robust["max"]
    if kw["exponent"] <= 20:               # what the lobe refit of the normals does: without it the target is missed
        plain = fit_stack(stack, FitParams(method="robust", compare=False, kmax=8, lobe_refit=False),
                          gt=gt).report["angular_error_deg"]
        assert plain["mean"] > 3.0 and robust["mean"] < 0.5 * plain["mean"], (plain, robust)


@pytest.mark.parametrize("exponent", [10.0, 20.0, 50.0])
def test_glossy_sphere_on_black_in_the_diligent_layout(tmp_path, exponent):
    """The capture of the report: a glossy object (highlight 4x the diffuse, broad to sharp) on a black background,
    16-bit, with a mask and per-light RGB intensities: fitted out of the box, the background not counted."""
    d = write_diligent(tmp_path / "g", H=48, W=48, count=50, max_theta=75.0, peak=4.0, exponent=exponent)
    stack, _ = load_stack(d)
    res = fit_stack(stack, FitParams(method="robust", compare=False, kmax=8))
    ae = res.report["angular_error_deg"]
    assert ae["mean"] <= 3.0 and ae["max"] < 90.0, ae
    assert res.report["background_texels"] == int((~stack.mask).sum()) > 0


@pytest.mark.parametrize("material, relief", [("corduroy", 1.0), ("upholstery", 1.0), ("polyacryl", 1.0),
                                              ("wool", 1.0), ("wool", 2.0)])
def test_woven_btf_has_no_heavy_tail(tmp_path, material, relief):
    """Synthetic fabrics (cast shadows of the weave, cavity occlusion, a lobe, 8-bit JPEG, 81 lights): the robust
    mean stays within 1.5x its median. Wool's groove bottoms have most of their lights in cast shadow under an
    ambient (at twice the relief ~70 % of the facing ones): the texel's shadow level, not a rank, decides there."""
    p = params_for(material, relief_px=DEFAULTS[material].relief_px * relief)
    z, gt, _ = bonn(tmp_path, material, N=48, params=p)
    stack, _ = load_stack(z)
    ae = _ae(stack, gt, "robust")
    assert ae["mean"] <= 1.5 * ae["median"], ae
    assert ae["over_90_pct"] == 0.0, ae
    if relief > 1.0:                           # the case the rank-trimmed start failed: thesis has the heavy tail
        th = _ae(stack, gt, "thesis")
        assert th["mean"] > 2.0 * th["median"] and th["mean"] > 2.0 * ae["mean"], (th, ae)
