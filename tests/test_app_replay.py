"""Input scripts drive the same controller as the mouse: a scripted grab puts the picked particle on the
cursor ray; replays are deterministic; bad scripts and scenes exit 2 naming the field."""
import json

import numpy as np
import pytest
from PIL import Image

W, H = 96, 72


@pytest.fixture(scope="module")
def hang():
    from clothlab.app.sandbox.setup import build_sandbox

    sb, _rig = build_sandbox("hang", W, H, material="plain", res=12)
    return sb


def _pixel_of(sb, p):
    """Script pixel (x, y from the top) where world point p appears."""
    pv = sb.camera.view_proj(W / H) @ np.r_[p, 1.0]
    ndc = pv[:3] / pv[3]
    return [(ndc[0] + 1) / 2 * W - 0.5, H - (ndc[1] + 1) / 2 * H - 0.5]


def _ray_dist(sb, script_pixel, q):
    o, d = sb.camera.ray(script_pixel[0], script_pixel[1], W, H)
    v = np.asarray(q, float) - o
    return float(np.linalg.norm(v - (v @ d) * d))


def test_scripted_grab_puts_the_picked_particle_on_the_cursor_ray(hang):
    from clothlab.app.sandbox.script import ScriptPlayer, parse_script

    sb = hang
    sb.reset()
    x0 = sb.world.cloth.x.to_numpy()
    nx, ny = x0.shape[:2]
    p0 = _pixel_of(sb, x0[nx // 2, ny // 2])
    p1 = [min(W - 1, p0[0] + 25), max(0, p0[1] - 10)]
    script = parse_script({"events": [{"t": 0.0, "grab": {"pixel": p0}}, {"t": 0.2, "move": {"pixel": p1}}]},
                          "t.json", W, H)
    player = ScriptPlayer(script, sb)
    player.advance(1)
    pid = sb.grab.picked
    assert pid is not None and sb.grab.ids.tolist() == [pid]
    x = sb.world.cloth.x.to_numpy().reshape(-1, 3)
    assert _ray_dist(sb, p0, x[pid]) < 1e-4          # grabbed onto the ray of the click
    assert _ray_dist(sb, p1, x[pid]) > 0.05          # ... which is not yet the ray it will be moved to
    player.advance(40)
    x = sb.world.cloth.x.to_numpy().reshape(-1, 3)
    assert _ray_dist(sb, p1, x[pid]) < 1e-4          # moved onto the new cursor ray...
    # ... in the camera-facing plane through the picked point
    assert abs((x[pid] - sb.grab.point) @ sb.grab.normal) < 1e-4
    assert float(sb.world.cloth.inv_mass.to_numpy().reshape(-1)[pid]) == 0.0
    sb.release()
    assert float(sb.world.cloth.inv_mass.to_numpy().reshape(-1)[pid]) > 0.0


def test_side_grab_moves_the_whole_handle_edge_rigidly(hang):
    sb = hang
    sb.reset()
    x0 = sb.world.cloth.x.to_numpy()
    nx, ny = x0.shape[:2]
    p0 = _pixel_of(sb, x0[1, ny // 2])                  # near the i = 0 edge
    pid = sb.grab_at(p0[0], p0[1], side=True)
    assert pid is not None
    ids = sb.grab.ids
    assert sorted(ids.tolist()) == [j for j in range(ny)]          # the whole i = 0 side
    before = sb.world.cloth.x.to_numpy().reshape(-1, 3)[ids]
    sb.move_to(p0[0] + 10, p0[1] - 5)
    sb.advance(3)
    after = sb.world.cloth.x.to_numpy().reshape(-1, 3)[ids]
    shift = after - before
    assert np.linalg.norm(shift[0]) > 0.05 and np.allclose(shift, shift[0], atol=1e-5)
    sb.release()


def test_set_and_wind_events_reach_the_world_and_renderer(hang):
    from clothlab.app.sandbox.script import ScriptPlayer, parse_script

    sb = hang
    sb.reset()
    script = parse_script({"events": [
        {"t": 0.0, "set": {"shadows": False, "pcf": 9, "iterations": 3, "bend_distance": 4, "paused": False}},
        {"t": 0.05, "wind": {"strength": 7.5, "direction": [0, 0, -2]}}]}, "s.json", W, H)
    player = ScriptPlayer(script, sb)
    player.advance(4)                  # the wind event (step 5) has not fired yet
    assert sb.renderer.settings.shadows is False and sb.renderer.settings.pcf == 9
    assert sb.world.params.iterations == 3 and sb.world.params.bend_distance == 4
    assert sb.world.params.wind_strength == 0.0
    player.advance(2)
    assert sb.world.params.wind_strength == 7.5 and tuple(sb.world.params.wind_direction) == (0.0, 0.0, -2.0)
    sb.set("bend_distance", 2)
    sb.set("shadows", True)
    sb.set_wind(0.0)


def _script_file(tmp_path, events):
    p = tmp_path / "input.json"
    p.write_text(json.dumps({"events": events}))
    return p


def test_replay_is_deterministic_frame_for_frame(run_cli, tmp_path):
    s = _script_file(tmp_path, [{"t": 0.1, "grab": {"pixel": [48, 30]}}, {"t": 0.2, "move": {"pixel": [70, 20]}},
                                {"t": 0.4, "wind": {"strength": 5, "direction": [1, 0, 0]}},
                                {"t": 0.5, "set": {"shadows": False}}, {"t": 0.6, "release": {}}])
    outs = []
    for k in range(2):
        r = run_cli("render", "--scene", "hang", "--res", 12, "--width", W, "--height", H, "--frames", 21,
                    "--out", f"{tmp_path}/run{k}/", "--script", s, "--video", tmp_path / f"run{k}.gif")
        assert r.returncode == 0, r.stderr
        outs.append(sorted((tmp_path / f"run{k}").glob("frame_*.png")))
    assert len(outs[0]) == len(outs[1]) == 21
    frames = [[np.asarray(Image.open(f)) for f in o] for o in outs]
    for k, (a, b) in enumerate(zip(*frames)):
        assert np.array_equal(a, b), f"frame {k} differs in {(a != b).any(-1).sum()} pixels"
    # the script changed the picture: the grab moved the cloth, shadows went off
    assert not np.array_equal(frames[0][1], frames[0][10])
    gif = Image.open(tmp_path / "run0.gif")
    total_ms = 0
    for k in range(gif.n_frames):        # Pillow merges identical consecutive frames, adding their durations
        gif.seek(k)
        total_ms += gif.info["duration"]
    assert gif.size == (W, H) and total_ms == 21 * 30    # GIF delays are in 1/100 s: 30 fps -> 30 ms


@pytest.mark.parametrize("events, needle", [
    ([{"t": 0.1, "grab": {"pixel": [W, 5]}}], f"script input.json: events[0].grab.pixel must be [x, y] inside 0..{W - 1}, 0..{H - 1}"),
    ([{"t": 0.1, "set": {"pcf": 3}}], "script input.json: events[0].set.pcf must be one of 1, 9, 16"),
])
def test_bad_script_exits_2_naming_the_field_and_writes_nothing(run_cli, tmp_path, events, needle):
    s = _script_file(tmp_path, events)
    r = run_cli("render", "--scene", "hang", "--res", 8, "--width", W, "--height", H, "--frames", 3,
                "--out", f"{tmp_path}/frames/", "--script", s, "--video", tmp_path / "v.mp4")
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "frames").exists() and not (tmp_path / "v.mp4").exists()


def test_bad_scene_and_video_exit_2_naming_them(run_cli, tmp_path):
    r = run_cli("run", "--scene", "no_such_scene")
    assert r.returncode == 2 and "unknown scene 'no_such_scene'" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text('[cloth]\nres = 8\n[sphere]\ncenter = [0, 1, 0]\nradius = -1\n')
    r = run_cli("run", "--scene", bad, env={"DISPLAY": ":0"})
    assert r.returncode == 2 and "bad.toml" in r.stderr and "radius" in r.stderr, r.stderr
    r = run_cli("render", "--scene", "hang", "--out", tmp_path / "a.png", "--video", tmp_path / "v.avi")
    assert r.returncode == 2 and "--video" in r.stderr and ".mp4 or .gif" in r.stderr


def test_demo_drag_script_grabs_the_settled_cloth():
    """The offscreen demo's script starts its drag on the cloth (it is computed from a dry run)."""
    from clothlab.app.commands.demo import drag_script
    from clothlab.app.sandbox.setup import camera_for, render_settings_for
    from clothlab.app.sandbox.picking import Picker
    from clothlab.app.sandbox.script import parse_script
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.sim.world import World

    w, h = 160, 90
    data = drag_script("drape", w, h, 6.0, res=16)
    script = parse_script(data, "drag.json", w, h)          # valid against its own image size
    grab = script.events[0]
    assert grab.kind == "grab" and [e.kind for e in script.events].count("release") == 1
    scene = load_scene("drape", res=16)
    world = World(scene)
    world.advance(script.step_index(grab, world.params.rate))
    cam = camera_for(scene, render_settings_for(scene, w, h))
    o, d = cam.ray(*grab.args["pixel"], w, h)
    assert Picker().pick(world.cloth, o, d) is not None
