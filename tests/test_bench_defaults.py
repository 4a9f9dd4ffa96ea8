"""The code's defaults are the ones the benchmarks chose ("model no more than a scene needs").

assets/defaults.json is the copy of DIR/defaults.json from the full `clothlab bench all` run that the
README's Performance section reports; it records the rule and the values it picked. If a benchmark
run picks other values, either the code's defaults change or the README says why not.
"""
import json
from pathlib import Path

import numpy as np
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
    from clothlab.sim.params import SimParams

    p = SimParams()
    rec = record["sim"]
    assert p.solver == rec["solver"]
    key = "substeps" if rec["solver"] == "xpbd" else "iterations"   # the setting that solver uses
    assert getattr(p, key) == rec[key]


def test_scene_resolutions_equal_recorded(record):
    """Each scene file's [cloth] res == the recorded pick == what the rule gives from the recorded measurements."""
    from clothlab.app.bench.sim.resolution import FACET_LIMIT_DEG, SIZES, pick_from_record, scene_res_rule
    from clothlab.app.scene.scene_file import load_scene

    rec = record["sim"]
    assert set(rec["scene_res"]) == {"drape", "hang", "wind", "terrain", "tear"}
    assert pick_from_record(rec) == rec["scene_res"]
    assert rec["scene_res_rule"] == scene_res_rule(SIZES)          # the rule the code states is the one recorded
    for name, res in rec["scene_res"].items():
        c = load_scene(name).cloth
        assert (name, c.nx, c.ny) == (name, res, res)
        f = {int(k): v for k, v in rec["scene_res_facet_deg"][name].items()}
        smooth = [s for s in sorted(f) if f[s] <= FACET_LIMIT_DEG]
        assert rec["scene_res_primary"][name] == (smooth[0] if smooth else min(f, key=lambda s: (f[s], s)))
        assert res <= rec["scene_res_primary"][name]                # the cap only ever lowers the size


def test_record_holds_values_only():
    import re

    text = RECORD.read_text()
    assert not re.search(r"session|bench-s|UTC|\d{4}-\d{2}-\d{2}|\d{1,2}:\d{2}", text)


# ---- the scene-size rule on synthetic inputs --------------------------------------------------------------

def _by(**by):
    return {int(k[1:]): v for k, v in by.items()}


def test_rule_takes_the_smallest_smooth_size_not_the_largest_affordable():
    from clothlab.app.bench.sim.resolution import pick_size

    cheap = _by(s32=1.0, s64=1.5, s128=2.0)                          # every size far under the cap
    r = pick_size(_by(s32=7.0, s64=4.0, s128=2.0), cheap, held=32, limit_deg=5.0, cap=8.0, noise=0.25)
    assert (r["pick"], r["primary"], r["capped"]) == (64, 64, False)
    assert r["facet_margin"] == pytest.approx(5.0 / 4.0, rel=1e-3) and r["cap_margin"] == pytest.approx(8.0 / 1.5, rel=1e-3)
    assert pick_size(_by(s32=3.0, s64=2.0, s128=1.0), cheap, held=128, limit_deg=5.0)["pick"] == 32
    r = pick_size(_by(s32=9.0, s64=6.0, s128=7.0), cheap, held=32, limit_deg=5.0)   # none smooth: the smoothest
    assert (r["pick"], r["primary"]) == (64, 64)


def test_rule_falls_back_to_the_largest_affordable_size_under_the_primary():
    from clothlab.app.bench.sim.resolution import pick_size

    facet = _by(s32=7.0, s64=6.0, s128=3.0)                          # only 128² is smooth enough
    r = pick_size(facet, _by(s32=0.5, s64=2.0, s128=8.0), held=32, cap=8.0, noise=0.25)
    assert (r["pick"], r["primary"], r["capped"]) == (64, 128, True)  # 128²: 16x the 32² step (> 10), 64²: 4x (<= 6.4)
    assert r["cap_margin"] == pytest.approx(8.0 / 4.0, rel=1e-3)
    r = pick_size(facet, _by(s32=0.5, s64=6.0, s128=30.0), held=64, cap=8.0, noise=0.25)
    assert (r["pick"], r["capped"]) == (32, True)                    # nothing else affordable: the smallest size


def test_rule_within_the_timing_noise_keeps_the_size_the_scene_has():
    from clothlab.app.bench.sim.resolution import pick_size

    facet = _by(s32=7.0, s64=4.0, s128=3.0)                          # primary 64²
    cost = _by(s32=1.0, s64=8.0, s128=30.0)                          # 64²: 8x, inside the band 6.4x .. 10x
    assert pick_size(facet, cost, held=64, cap=8.0, noise=0.25)["pick"] == 64    # held: kept
    assert pick_size(facet, cost, held=32, cap=8.0, noise=0.25)["pick"] == 32    # not held: not adopted
    for held in (32, 64):                                            # outside the band the held size does not matter
        assert pick_size(facet, _by(s32=1.0, s64=6.3, s128=30.0), held=held, cap=8.0, noise=0.25)["pick"] == 64
        assert pick_size(facet, _by(s32=1.0, s64=10.1, s128=30.0), held=held, cap=8.0, noise=0.25)["pick"] == 32
    # only ratios count: the same costs on a machine three times slower pick the same
    slow = {k: 3 * v for k, v in cost.items()}
    assert all(pick_size(facet, slow, held=h)["pick"] == pick_size(facet, cost, held=h)["pick"] for h in (32, 64))


# ---- the facet measure against closed forms ---------------------------------------------------------------

def _grid(n, h):
    u = (np.arange(n) - (n - 1) / 2) * h
    return np.meshgrid(u, u, indexing="ij")


def test_facet_measure_of_a_flat_sheet_is_zero():
    from clothlab.app.bench.sim.resolution import dihedral_angles, facet_measure_deg

    U, V = _grid(17, 0.05)
    x = np.stack([U, V, np.zeros_like(U)], -1)
    rot = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]   # any orientation, any offset
    x = x @ rot.T + np.array([0.3, 1.2, -0.7])
    a, b = dihedral_angles(x)
    assert a.size == b.size == 15 * 16 and np.abs(a).max() < 1e-6 and np.abs(b).max() < 1e-6
    assert facet_measure_deg(x) == pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize("R,h", [(0.5, 0.05), (2.0, 0.01)])
def test_dihedral_of_a_cylinder_is_h_over_r(R, h):
    """A cylinder of radius R sampled at arc spacing h around it: neighbouring quads across the curved direction
    turn by exactly h/R, along the axis by 0."""
    from clothlab.app.bench.sim.resolution import dihedral_angles

    U, V = _grid(21, h)
    th = U / R
    x = np.stack([R * np.sin(th), V, R * np.cos(th)], -1)
    a, b = dihedral_angles(x)
    np.testing.assert_allclose(a, h / R, rtol=1e-6)
    np.testing.assert_allclose(b, 0.0, atol=1e-7)


@pytest.mark.parametrize("R,h", [(1.0, 0.01), (0.5, 0.02)])
def test_facet_measure_of_a_sphere_is_h_over_r(R, h):
    """A sphere cap of radius R sampled at arc spacing h along both grid directions (equiangular: the grid lines
    are great circles h/R apart): the median angle is h/R."""
    from clothlab.app.bench.sim.resolution import facet_measure_deg

    U, V = _grid(21, h)
    p = np.stack([np.tan(U / R), np.tan(V / R), np.ones_like(U)], -1)
    x = R * p / np.linalg.norm(p, axis=-1, keepdims=True)
    assert facet_measure_deg(x) == pytest.approx(np.degrees(h / R), rel=0.02)


def test_facet_measure_skips_pairs_with_a_dead_quad():
    """A sharp crease inside a hole or across a tear is not drawn, so it does not count."""
    from clothlab.app.bench.sim.resolution import dihedral_angles, facet_measure_deg

    U, V = _grid(11, 0.1)
    x = np.stack([U, V, np.where(U > 0, 5 * U, 0.0)], -1)          # flat, creased by 79° along u = 0
    a, _ = dihedral_angles(x)
    assert np.degrees(a.max()) == pytest.approx(np.degrees(np.arctan(5.0)), rel=1e-6)
    alive = np.ones((10, 10), int)
    alive[4:6, :] = 0                                               # the quads beside the crease line
    a, b = dihedral_angles(x, alive)
    assert a.size == 6 * 10 and b.size == 8 * 9 and np.abs(a).max() < 1e-6
    assert facet_measure_deg(x, alive) == pytest.approx(0.0, abs=1e-4)


def test_render_defaults_equal_recorded(record):
    from clothlab.app.scene.scene_render import settings_for_scene
    from clothlab.render.settings import RenderSettings
    from clothlab.app.scene.scene_file import load_scene

    rec = record["render"]
    for s in (RenderSettings(), settings_for_scene(load_scene("terrain"))):   # the benchmarked scene too
        assert (s.shadow_size, s.pcf, s.normal_map) == (rec["shadow_size"], rec["pcf"], rec["normal_map"])


def test_only_resolution_measures_and_a_quick_run_makes_no_pick(tmp_path):
    """`clothlab bench sim --only resolution` in a reduced mode: measurements in DIR/sim_resolution.json, no pick
    and no defaults.json (only a full run may change the recorded scene sizes)."""
    from clothlab.app.bench.sim.part import run
    from clothlab.app.bench.common import Mode

    out = run(Mode("tiny"), tmp_path, only="resolution")
    saved = json.loads((tmp_path / "sim_resolution.json").read_text())
    sc = saved["resolution"]["scenes"]["hang"]
    assert set(sc["facet_deg"]) == {"8", "16"} and all(v == pytest.approx(0.0, abs=1e-3) for v in sc["facet_deg"].values())
    assert all(v > 0 for v in sc["cpu_ms_per_step"].values())
    assert "pick" not in sc and "pick" not in out["resolution"]["scenes"]["hang"]
    assert not (tmp_path / "defaults.json").exists()


def test_only_is_refused_outside_bench_sim(run_cli, tmp_path):
    r = run_cli("bench", "fit", "--only", "resolution", "--out", tmp_path / "b")
    assert r.returncode == 2 and "--only" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "b").exists()


def test_size_rule_rest_clause_keeps_a_size_the_solver_cannot_bring_to_rest_out():
    from clothlab.app.bench.sim.resolution import pick_size
    facet = _by(s32=7.0, s64=4.0, s128=2.0)                  # 64² is the smooth-enough size
    cheap = _by(s32=1.0, s64=3.5, s128=14.0)
    assert pick_size(facet, cheap, held=32, max_speed=_by(s32=0.001, s64=0.01, s128=0.02))["pick"] == 64
    # 32² rests, 64² still sways: the rest clause drops back to 32²
    r = pick_size(facet, cheap, held=64, max_speed=_by(s32=0.001, s64=0.13, s128=1.2))
    assert r["pick"] == 32 and r["primary"] == 64 and r["capped"]
    # a scene that never rests, even at 32² (wind), is held only to moving no faster than 2x its 32² cloth
    assert pick_size(facet, cheap, held=32, max_speed=_by(s32=2.5, s64=3.0, s128=3.5))["pick"] == 64
    assert pick_size(facet, cheap, held=32, max_speed=_by(s32=2.5, s64=5.1, s128=3.5))["pick"] == 32
    # nearly at rest at 32² (0.06 m/s) does not excuse a 64² cloth that still swings (0.57 m/s)
    assert pick_size(facet, cheap, held=64, max_speed=_by(s32=0.061, s64=0.573, s128=1.2))["pick"] == 32
    # a size that does not even stay finite (inf) never passes where 32² rests
    assert pick_size(facet, cheap, held=64, max_speed=_by(s32=0.0, s64=float("inf"), s128=0.0))["pick"] == 32
