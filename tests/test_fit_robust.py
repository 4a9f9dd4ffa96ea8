"""--method robust against ground truth on materials with cast shadows and highlights."""
import pytest

from clothlab.fit.loader import load_stack
from clothlab.fit.pipeline import FitParams, fit_stack
from clothlab.fit.synth import params_for
from fit_data import bonn

CASES = {
    # full synthetic wool: cast shadows, specular lobe, occlusion, 8-bit JPEG
    "wool": (None, 0.8),
    # corduroy's deep wales with lossless PNG and no lobe: the cast shadows alone
    "corduroy": (params_for("corduroy", jpeg_quality=0, ks=0.0, views=((0, 0),)), 0.6),
}


@pytest.mark.parametrize("material", sorted(CASES))
def test_robust_cuts_mean_angular_error_on_cast_shadow_material(tmp_path, material):
    params, ratio = CASES[material]
    z, ngt, _ = bonn(tmp_path, material, N=48, params=params)
    stack, _ = load_stack(z)
    rep = fit_stack(stack, FitParams(method="robust"), gt=ngt).report
    thesis = rep["methods"]["thesis"]["angular_error_deg"]
    robust = rep["methods"][rep["method"]]["angular_error_deg"]
    assert rep["angular_error_deg"] == robust            # the written maps are the robust ones
    assert robust["mean"] < ratio * thesis["mean"], (thesis, robust)
    assert robust["p95"] < thesis["p95"]
