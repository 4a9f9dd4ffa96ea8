"""Clock, scene files and the `clothlab simulate` contract (files, JSON keys, exit codes)."""
import json
import math

import numpy as np
import pytest

from clothlab.app.errors import UserError
from clothlab.app.offscreen.out_rule import MANIFEST
from clothlab.sim.clock import FixedClock
from clothlab.app.scene.scene_file import load_scene

SCENES = ["drape", "hang", "wind", "terrain", "tear", "box", "cylinder"]


def test_clock_runs_exactly_floor_elapsed_times_rate():
    rng = np.random.default_rng(0)
    for rate in (60, 100):
        clk = FixedClock(rate, max_catchup_steps=1000)
        t, total = 0.0, 0
        for _ in range(2000):
            t += float(rng.uniform(0, 0.05))
            total += clk.due(t)
            assert total == math.floor(t * rate)
        assert clk.due(t) == 0 and clk.due(t - 1.0) == 0      # never ahead, also if time goes back


def test_clock_caps_catch_up_and_does_not_replay_a_stall():
    clk = FixedClock(100, max_catchup_steps=5)
    assert clk.due(0.03) == 3
    assert clk.due(10.0) == 5                                # a 10 s stall: 5 steps, not 997
    assert clk.due(10.011) == 1                              # then back to real time, no backlog
    assert clk.steps + clk.dropped == math.floor(10.011 * 100)


@pytest.mark.parametrize("name", SCENES)
def test_scenes_load_and_keep_renderer_tables(name):
    s = load_scene(name)
    assert s.cloth.nx == s.cloth.ny and s.cloth.nx in (32, 64, 128) and s.raw["name"] == name   # the size rule's pick
    assert load_scene(name, res=16).cloth.nx == 16


def test_scene_keeps_unknown_renderer_tables(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('[cloth]\nres = 8\n[camera]\neye = [0, 1, 3]\nwhatever = "kept"\n[[light]]\nkind = "sun"\n[render]\nwidth = 64\n')
    s = load_scene(p)
    assert s.raw["camera"]["whatever"] == "kept" and s.raw["light"][0]["kind"] == "sun"


@pytest.mark.parametrize("text,field", [
    ("[sphere]\ncenter = [0, 1, 0]\nradius = -1\n", "radius"),
    ("[cloth]\nress = 8\n", "ress"),
    ("[sim]\nsolver = \"magic\"\n", "solver"),
    ("[sim]\niterations = 0\n", "iterations"),
    ("[terrain]\nheightmap = \"nope.png\"\n", "heightmap"),
    ("[pins]\ncorners = [\"middle\"]\n", "corners"),
    ("[[box]]\nlo = [0, 0, 0]\nhi = [1, -1, 1]\n", "hi"),
    ("[wind]\ndirection = [1, 0]\n", "direction"),
])
def test_bad_scene_fields_name_file_and_field(tmp_path, text, field):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(UserError) as e:
        load_scene(p)
    msg = str(e.value)
    assert "bad.toml" in msg and field in msg and "\n" not in msg


def test_simulate_writes_the_contract_files(run_cli, tmp_path):
    out = tmp_path / "o"
    r = run_cli("simulate", "--scene", "drape", "--seconds", "0.3", "--out", out, "--res", "9", "--seed", "2")
    assert r.returncode == 0, r.stderr
    x = np.load(out / "positions.npy")
    assert x.dtype == np.float32 and x.shape == (9, 9, 3) and np.isfinite(x).all()
    m = json.loads((out / "metrics.json").read_text())
    for k in ("particles", "links", "steps", "wall_s", "rest_spacing", "stretch_mean_pct", "stretch_max_pct",
              "max_speed", "finite"):
        assert k in m, k
    assert m["particles"] == 81 and m["steps"] == 30 and m["finite"] is True
    assert set(m["sphere"]) >= {"center", "radius", "min_distance"} and m["sphere"]["min_distance"] >= m["sphere"]["radius"]
    assert "terrain" not in m
    assert not [p for p in out.iterdir() if p.name not in ("positions.npy", "metrics.json", MANIFEST)]   # no temp left


def test_simulate_terrain_with_flags(run_cli, tmp_path):
    r = run_cli("simulate", "--scene", "terrain", "--seconds", "0.2", "--out", tmp_path, "--res", "8",
                "--solver", "xpbd", "--substeps", "2", "--rate", "60")
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["terrain"]["below_count"] == 0 and m["steps"] == 12 and m["solver"] == "xpbd"
    assert "sphere" in m


@pytest.mark.parametrize("args", [
    ["--scene", "nope", "--seconds", "1"],
    ["--scene", "drape", "--seconds", "-1"],
    ["--scene", "drape", "--seconds", "1", "--rate", "50"],
    ["--scene", "drape", "--seconds", "1", "--solver", "magic"],
    ["--scene", "drape", "--seconds", "1", "--res", "1"],
    ["--scene", "drape", "--seconds", "1", "--iterations", "0"],
    ["--scene", "drape"],
])
def test_simulate_bad_arguments_exit_2_with_one_line(run_cli, tmp_path, args):
    out = tmp_path / "o"
    r = run_cli("simulate", *args, "--out", out)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (out / "positions.npy").exists()


@pytest.mark.parametrize("name", ["drape", "hang", "tear"])
def test_advance_equals_single_steps_bit_for_bit(name):
    """World.advance(n) runs the steps after the first in one launch where nothing acts between them (the tear
    scene checks its links after every step, so it steps one by one): the cloth, the clock and the counters
    equal n calls of step() exactly, with tethers (hang) and a grab held during the steps."""
    from clothlab.sim.world import World

    a, b = (World(load_scene(name, res=12)) for _ in range(2))
    for w in (a, b):
        w.grab([5], np.array([[0.3, 1.9, 0.4]]))
    a.advance(37)
    for _ in range(37):
        b.step()
    assert np.array_equal(a.cloth.x.to_numpy(), b.cloth.x.to_numpy())
    assert np.array_equal(a.cloth.x_prev.to_numpy(), b.cloth.x_prev.to_numpy())
    assert np.array_equal(a.cloth.normal.to_numpy(), b.cloth.normal.to_numpy())
    assert (a.steps, a.time, a.torn_links) == (b.steps, b.time, b.torn_links) and a.steps == 37
    a.release(), b.release()
    a.advance(1), b.step()
    assert np.array_equal(a.cloth.x.to_numpy(), b.cloth.x.to_numpy())


@pytest.mark.parametrize("colliders", ["sphere and ground", "ground"])
def test_the_branch_free_collision_pass_equals_the_general_one(colliders):
    """With only a ground and spheres the serial step runs its collisions branch-free (ColliderSet.project_flat);
    a box far away from the cloth forces the general pass (a scalar loop over the colliders). From the same
    state, with the cloth lying on the sphere or the ground, one step of each agrees: bit for bit on the ground
    alone, to a unit in the last place where a sphere is touched (the vector code rounds differently there; over
    many steps the contacts' stick-or-slip amplifies that, as it does any rounding)."""
    from clothlab.sim.colliders import Box, ColliderSet, Plane, Sphere
    from clothlab.sim.world import World

    flat, general = (World(load_scene("drape", res=16)) for _ in range(2))
    for w in (flat, general):
        if colliders == "ground":
            w.colliders[:] = [c for c in w.colliders if not isinstance(c, Sphere)]
    general.colliders.append(Box(lo=(50.0, 50.0, 50.0), hi=(51.0, 51.0, 51.0)))
    ground = next(c for c in general.colliders if isinstance(c, Plane))
    general.advance(40)                                        # on the sphere (reached at about step 15)
    while colliders == "ground" and general.cloth.x.to_numpy()[..., 1].min() > ground.y + 0.05:
        general.step()                                         # falling flat: it lands in the next step
    flat.advance(1)                                            # (builds its kernel)
    state = general.cloth.x.to_numpy(), general.cloth.x_prev.to_numpy()
    flat.cloth.x.from_numpy(state[0])
    flat.cloth.x_prev.from_numpy(state[1])
    for w in (flat, general):
        w.step()
    assert ColliderSet.flat(flat._colset.kinds) and not ColliderSet.flat(general._colset.kinds)
    a, b = flat.cloth.x.to_numpy(), general.cloth.x.to_numpy()
    assert np.abs(a - state[0]).max() > 1e-4                                  # the step moved the cloth
    tol = flat.params.collision_tolerance
    if colliders == "ground":
        assert np.isclose(a[..., 1].min(), ground.y + tol)                    # landed on it
        assert np.array_equal(a, b)
    else:
        assert np.abs(a - b).max() <= 1e-6, np.abs(a - b).max()
        sph = next(c for c in flat.colliders if isinstance(c, Sphere))
        d = np.linalg.norm(a.reshape(-1, 3) - np.asarray(sph.center), axis=1)
        assert sph.radius <= d.min() < sph.radius + 0.05                     # lying on it, not inside


def test_the_branch_free_tether_pass_equals_the_general_one():
    """The serial step with only a ground runs its tethers branch-free from a copy of the anchors' positions
    made once a step (sim/tethers.gather_anchors); a box far away forces the general pass, which reads each
    anchor every substep. With a grabbed particle dragged between steps (a moving anchor), the two stay equal
    bit for bit; and the tethers act: the same drag without them ends elsewhere."""
    from clothlab.sim.colliders import Box, ColliderSet
    from clothlab.sim.world import World

    flat, general, off = (World(load_scene("hang", res=16)) for _ in range(3))
    general.colliders.append(Box(lo=(50.0, 50.0, 50.0), hi=(51.0, 51.0, 51.0)))
    off.set_params(tethers=False)
    gid = 8 * 16 + 15                                           # the middle of the bottom edge
    start = flat.cloth.x.to_numpy().reshape(-1, 3)[gid].astype(np.float64)
    for w in (flat, general, off):
        w.grab([gid], start[None])
    for k in range(30):
        target = start + np.array([0.0, -0.03, 0.02]) * (k + 1)   # pulled down and out, 1 m in all
        for w in (flat, general, off):
            w.move_grab(target[None])
            w.step()
    assert ColliderSet.flat(flat._colset.kinds) and not ColliderSet.flat(general._colset.kinds)
    assert flat._tether_slots(flat.params) > 0
    a = flat.cloth.x.to_numpy()
    assert np.array_equal(a, general.cloth.x.to_numpy())
    assert np.array_equal(flat.cloth.x_prev.to_numpy(), general.cloth.x_prev.to_numpy())
    assert np.allclose(a.reshape(-1, 3)[gid], target, atol=1e-6)          # the grab holds its particle
    assert np.abs(a - off.cloth.x.to_numpy()).max() > 1e-3
