"""The code's defaults are the ones the benchmarks chose ("model no more than a scene needs").

assets/defaults.json is the copy of DIR/defaults.json from the full `clothlab bench all` run that the
README's Performance section reports; it records the rule and the values it picked. If a benchmark
run picks other values, either the code's defaults change or the README says why not.
"""
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RECORD = ROOT / "assets" / "defaults.json"


@pytest.fixture(scope="module")
def record():
    assert RECORD.is_file(), "assets/defaults.json missing: run `clothlab bench all --out DIR` and copy DIR/defaults.json"
    return json.loads(RECORD.read_text())


def test_record_states_its_rules(record):
    assert record["sim"]["rule"] and record["render"]["rule"]
    assert "scene_res_rule" in record["sim"]


def test_sim_defaults_equal_recorded(record):
    from sim.params import SimParams

    p = SimParams()
    rec = record["sim"]
    assert p.solver == rec["solver"]
    key = "substeps" if rec["solver"] == "xpbd" else "iterations"   # the setting that solver uses
    assert getattr(p, key) == rec[key]


def test_scene_resolutions_equal_recorded(record):
    from app.scene_file import load_scene

    for name, res in record["sim"]["scene_res"].items():
        c = load_scene(name).cloth
        assert (name, c.nx, c.ny) == (name, res, res)


def test_render_defaults_equal_recorded(record):
    from app.scene_render import settings_for_scene
    from render.settings import RenderSettings
    from app.scene_file import load_scene

    rec = record["render"]
    for s in (RenderSettings(), settings_for_scene(load_scene("terrain"))):   # the benchmarked scene too
        assert (s.shadow_size, s.pcf, s.normal_map) == (rec["shadow_size"], rec["pcf"], rec["normal_map"])
