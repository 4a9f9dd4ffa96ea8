"""bundled_material(): synthesise + fit on demand into $CLOTHLAB_CACHE, then reuse the cached folder."""
import json

from clothlab.app.scene.bundled import bundled_material


def test_bundled_material_is_fitted_once_and_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("CLOTHLAB_CACHE", str(tmp_path))
    d = bundled_material("granite", size=16, seed=1)
    assert d.is_relative_to(tmp_path)
    for f in ("normal.png", "albedo.png", "ambient.png", "specular.png", "report.json"):
        assert (d / f).is_file()
    rep = json.loads((d / "report.json").read_text())
    assert rep["size"] == [16, 16] and "angular_error_deg" in rep and rep["normal_convention"] == "opengl"
    stamp = (d / "report.json").stat().st_mtime_ns
    assert bundled_material("granite", size=16, seed=1) == d
    assert (d / "report.json").stat().st_mtime_ns == stamp        # second call: the cache, no refit
