"""Nothing accepted that cannot be right: every vector of a scene file is finite and in range, sizes that
overflow are refused, and each value has one rule wherever it is given (TOML, CLI, scripts, panel)."""
import json
import math

import pytest

from clothlab.app.errors import INPUT_ERRORS
from clothlab.app.offscreen.out_rule import MANIFEST
from clothlab.app.scene.scene_file import load_scene
from clothlab.app.scene.scene_render import camera_for, lights_for, settings_for_scene
from clothlab.app.sandbox.script import parse_script
from clothlab.app.scene.settings_table import check_setting

BAD_SCENES = {
    # the cases a hostile user found accepted (each exited 0), and the other vectors a scene can hold
    "sphere_nan": ("[sphere]\ncenter = [0, nan, 0]\nradius = 0.5\n", "[sphere]", "center"),
    "gravity_nan": ("[sim]\ngravity = [0, nan, 0]\n", "[sim]", "gravity"),
    "wind_inf": ("[wind]\nstrength = 5\ndirection = [inf, 0, -1]\n", "[wind]", "direction"),
    "gravity_huge": ("[sim]\ngravity = [0, -1e308, 0]\n", "[sim]", "gravity"),
    "gravity_2000": ("[sim]\ngravity = [0, -2000, 0]\n", "[sim]", "gravity"),
    "cloth_center": ("[cloth]\ncenter = [0, -inf, 0]\n", "[cloth]", "center"),
    "cloth_size": ("[cloth]\nsize = [nan, 1]\n", "[cloth]", "size"),
    "box_lo": ("[[box]]\nlo = [nan, 0, 0]\nhi = [1, 1, 1]\n", "[[box]]", "lo"),
    "box_hi_huge": ("[[box]]\nlo = [0, 0, 0]\nhi = [1e300, 1, 1]\n", "[[box]]", "hi"),
    "cylinder": ("[[cylinder]]\ncenter = [0, inf, 0]\nradius = 1\nheight = 1\n", "[[cylinder]]", "center"),
    "sphere_radius_huge": ("[sphere]\ncenter = [0, 0, 0]\nradius = 1e300\n", "[sphere]", "radius"),
    "ground_huge": ("[ground]\ny = -1e300\n", "[ground]", "'y'"),
    "wind_zero": ("[wind]\nstrength = 5\ndirection = [0, 0, 0]\n", "[wind]", "zero"),
    "wind_strength": ("[wind]\nstrength = 1000\n", "[wind]", "strength"),
    "rate_59": ("[sim]\nrate = 59\n", "[sim]", "rate"),
    "rate_bool": ("[sim]\nrate = true\n", "[sim]", "rate"),
    "iterations": ("[sim]\niterations = 5000\n", "[sim]", "iterations"),
    "damping": ("[sim]\ndamping = 2.0\n", "[sim]", "damping"),
}


def write(tmp_path, text, name="bad.toml"):
    p = tmp_path / name
    p.write_text(text.replace("[cloth]\n", "[cloth]\nres = 4\n") if text.startswith("[cloth]")
                 else "[cloth]\nres = 4\n" + text)
    return p


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_scene_values_are_refused_naming_file_table_and_field(tmp_path, case):
    text, table, field = BAD_SCENES[case]
    with pytest.raises(INPUT_ERRORS) as e:
        load_scene(write(tmp_path, text))
    msg = str(e.value)
    assert "\n" not in msg
    # the file the user can open, not the scene's name; the table; the field
    assert msg.startswith("scene bad.toml: ") and table in msg and field in msg, msg


def test_sim_errors_name_the_file_not_the_scene_name(tmp_path):
    p = write(tmp_path, '[sim]\ndamping = 5.0\n', "file_name.toml")
    p.write_text('name = "pretty"\n' + p.read_text())
    with pytest.raises(INPUT_ERRORS) as e:
        load_scene(p)
    assert "file_name.toml" in str(e.value) and "pretty" not in str(e.value)


def test_rate_has_one_rule_in_toml_and_on_the_command_line(tmp_path):
    from clothlab.app.scene.config import RATES

    for r in RATES:
        assert load_scene(write(tmp_path, f"[sim]\nrate = {int(r)}\n")).params.rate == r
        assert load_scene("drape", rate=r).params.rate == r
    for r in (59, 59.5, 1000):
        with pytest.raises(INPUT_ERRORS):
            load_scene(write(tmp_path, f"[sim]\nrate = {r}\n"))
        with pytest.raises(INPUT_ERRORS, match="command line: --rate"):
            load_scene("drape", rate=r, where="command line")
        with pytest.raises(INPUT_ERRORS, match=r"^load_scene: rate= must be one of 60, 100"):    # a Python caller
            load_scene("drape", rate=r)


@pytest.mark.parametrize("direction, ok", [([0, 0, 0], False), ([1e-9, 0, 0], False), ([0, 0, -2], True),
                                           ([float("nan"), 0, 1], False), ([2e4, 0, 0], False)])
def test_wind_direction_has_one_rule_in_toml_scripts_and_panel(tmp_path, direction, ok):
    text = "[wind]\nstrength = 5\ndirection = [" + ", ".join(repr(float(c)) for c in direction) + "]\n"
    outcomes = []
    for attempt in (lambda: load_scene(write(tmp_path, text)),
                    lambda: parse_script({"events": [{"t": 0, "wind": {"direction": direction}}]}),
                    lambda: check_setting("wind_direction", direction, "panel")):
        try:
            attempt()
            outcomes.append(True)
        except INPUT_ERRORS:
            outcomes.append(False)
    assert outcomes == [ok] * 3


@pytest.mark.parametrize("strength", [-1.0, 0.0, 50.0, 100.0, 101.0])
def test_wind_strength_has_one_rule_in_toml_and_scripts(tmp_path, strength):
    outcomes = []
    for attempt in (lambda: load_scene(write(tmp_path, f"[wind]\nstrength = {strength}\n")),
                    lambda: parse_script({"events": [{"t": 0, "wind": {"strength": strength}}]})):
        try:
            attempt()
            outcomes.append(True)
        except INPUT_ERRORS:
            outcomes.append(False)
    assert outcomes == [0.0 <= strength <= 100.0] * 2


BAD_RENDER_TABLES = {
    "eye_nan": ("[camera]\neye = [0, nan, 3]\n", "eye"),
    "target_inf": ("[camera]\neye = [0, 1, 3]\ntarget = [inf, 0, 0]\n", "target"),
    "up_zero": ("[camera]\neye = [0, 1, 3]\nup = [0, 0, 0]\n", "up"),
    "up_along_view": ("[camera]\neye = [0, 3, 0]\ntarget = [0, 0, 0]\nup = [0, 1, 0]\n", "up"),
    "far_huge": ("[camera]\neye = [0, 1, 3]\nfar = 1e300\n", "far"),
    "light_dir_nan": ('[[light]]\ntype = "directional"\ndirection = [0, nan, 0]\n', "direction"),
    "light_dir_zero": ('[[light]]\ntype = "directional"\ndirection = [0, 0, 0]\n', "direction"),
    "point_pos": ('[[light]]\ntype = "point"\nposition = [0, 1e300, 0]\n', "position"),
    "spot_dir_zero": ('[[light]]\ntype = "spot"\nposition = [0, 2, 0]\ndirection = [0, 0, 0]\n', "direction"),
    "color_nan": ('[[light]]\ntype = "point"\nposition = [0, 2, 0]\ncolor = [1, nan, 1]\n', "color"),
    "color_negative": ('[[light]]\ntype = "point"\nposition = [0, 2, 0]\ncolor = [1, -1, 1]\n', "color"),
    "ambient_inf": ("[render]\nambient = [0.1, inf, 0.1]\n", "ambient"),
    "attenuation_nan": ('[[light]]\ntype = "point"\nposition = [0, 2, 0]\nattenuation = [1, nan, 0]\n',
                        "attenuation"),
}


@pytest.mark.parametrize("case", sorted(BAD_RENDER_TABLES))
def test_bad_camera_and_light_vectors_are_refused(tmp_path, case):
    text, field = BAD_RENDER_TABLES[case]
    scene = load_scene(write(tmp_path, text))
    with pytest.raises(INPUT_ERRORS) as e:
        s = settings_for_scene(scene)
        lights_for(scene, s)
        camera_for(scene, s)
    assert "bad.toml" in str(e.value) and field in str(e.value), str(e.value)


def test_the_bundled_scenes_still_load_with_their_cameras_and_lights():
    from clothlab.app.scene.config import list_scenes

    for name in list_scenes():
        scene = load_scene(name)
        s = settings_for_scene(scene)
        cam = camera_for(scene, s)
        assert all(math.isfinite(c) for c in (*cam.eye, *cam.target))
        assert lights_for(scene, s).lights


def test_json_writer_never_writes_a_bare_nan(tmp_path):
    import numpy as np

    from clothlab.app.offscreen.atomic import write_json

    p = write_json(tmp_path / "m.json", {"a": float("nan"), "b": [np.float32("inf"), -np.inf, 1.5],
                                         "c": {"d": np.float64("nan")}, "e": (np.int64(3), np.bool_(True))})

    def refuse(token):
        raise AssertionError(f"bare {token} in JSON")

    doc = json.loads(p.read_text(), parse_constant=refuse)
    assert doc == {"a": None, "b": ["inf", "-inf", 1.5], "c": {"d": None}, "e": [3, True]}


# ---- each input checked where it enters: file bytes, images, grids, seeds, scripts, output names ----------

def refused_in_one_line(capsys, argv, *words):
    """app.commands.cli.main on argv exits 2 (returned, or argparse's SystemExit) with one stderr line holding words."""
    from clothlab.app.commands.cli import main

    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    return err


def float_heightmap(tmp_path, values):
    import numpy as np
    from PIL import Image

    Image.fromarray(np.asarray(values, np.float32), mode="F").save(tmp_path / "h.tiff")   # a 32-bit float image
    return write(tmp_path, '[terrain]\nheightmap = "h.tiff"\n')


@pytest.mark.parametrize("bad", [float("inf"), float("nan"), 1e38, -1.0])
def test_float_heightmap_texels_must_be_finite_and_in_range(tmp_path, bad):
    import numpy as np

    h = np.full((6, 5), 0.25, np.float32)
    h[4, 2] = bad
    with pytest.raises(INPUT_ERRORS) as e:
        load_scene(float_heightmap(tmp_path, h))
    msg = str(e.value)
    assert msg.startswith("scene bad.toml: [terrain]") and "h.tiff" in msg and "0..65535" in msg, msg
    assert "row 4, column 2" in msg, msg


def test_a_float_heightmap_in_range_is_read_on_the_16_bit_scale(tmp_path):
    import numpy as np

    h = np.linspace(0, 65535, 30, dtype=np.float32).reshape(6, 5)
    terrain = [c for c in load_scene(float_heightmap(tmp_path, h)).colliders if hasattr(c, "heights")][0]
    np.testing.assert_allclose(terrain.heights, h / 65535.0, rtol=1e-6)


def test_pin_ids_outside_the_grid_are_refused_not_dropped(tmp_path):
    ok = load_scene(write(tmp_path, "[pins]\nids = [0, 15]\n"))     # res 4: ids 0..15
    assert ok.pin_ids() == [0, 15]
    with pytest.raises(INPUT_ERRORS, match=r"scene bad.toml: \[pins\]: field 'ids' .*4x4 grid \(0\.\.15\), got 16"):
        load_scene(write(tmp_path, "[pins]\nids = [0, 16]\n"))
    # a --res that shrinks the grid under the ids is refused too, and says so
    with pytest.raises(INPUT_ERRORS, match=r"with --res 3.*3x3 grid"):
        load_scene(write(tmp_path, "[pins]\nids = [0, 15]\n"), res=3)


@pytest.mark.parametrize("argv", [
    ["simulate", "--scene", "drape", "--seconds", "1", "--seed", "-1", "--out", "{d}/s"],
    ["render", "--scene", "drape", "--seed", "-1", "--out", "{d}/r.png"],
    ["synth", "wool", "--seed", "-1", "--out", "{d}/w"],
    ["simulate", "--scene", "drape", "--seconds", "1", "--seed", "4294967296", "--out", "{d}/s"],
    ["render", "--scene", "drape", "--seed", "1.5", "--out", "{d}/r.png"],
], ids=["simulate", "render", "synth", "simulate-2^32", "render-float"])
def test_seeds_outside_the_stated_range_get_one_line(tmp_path, capsys, argv):
    refused_in_one_line(capsys, [a.format(d=tmp_path) for a in argv], "--seed", "0..4294967295")
    assert list(tmp_path.iterdir()) == []


def test_the_largest_seed_is_accepted(tmp_path):
    assert load_scene(write(tmp_path, "[cloth]\njitter = 0.01\n"), seed=2 ** 32 - 1).seed == 2 ** 32 - 1
    with pytest.raises(INPUT_ERRORS, match="--seed"):
        load_scene("drape", seed=-1)


def test_a_rest_spacing_below_the_minimum_is_refused_naming_it(tmp_path):
    with pytest.raises(INPUT_ERRORS) as e:
        load_scene(write(tmp_path, "[cloth]\nsize = [1e-30, 1e-30]\n"))
    msg = str(e.value)
    assert msg.startswith("scene bad.toml: [cloth]") and "'size'" in msg and "at least 0.0001 m" in msg, msg
    # just above the minimum is accepted (3 spacings of a little over 0.1 mm across 4 particles)
    assert load_scene(write(tmp_path, "[cloth]\nsize = [0.00031, 0.00031]\n")).cloth.size == (0.00031, 0.00031)


@pytest.mark.parametrize("data", [b"\xff\xfe\x00[cloth]\n", b"name = \"caf\xe9\"\n", bytes(range(256))],
                         ids=["utf16-bom", "latin1", "binary"])
def test_binary_or_non_utf8_scene_files_get_one_line_naming_the_file(tmp_path, capsys, data):
    p = tmp_path / "s.toml"
    p.write_bytes(data)
    refused_in_one_line(capsys, ["simulate", "--scene", p, "--seconds", "1", "--out", tmp_path / "o"],
                        "s.toml", "not a UTF-8 text file")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["s.toml"]


def test_a_scene_nested_deeper_than_the_bound_gets_one_line(tmp_path):
    p = tmp_path / "deep.toml"
    p.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(INPUT_ERRORS, match=r"scene .*deep.toml: nested 100000 deep, more than the 32 levels"):
        load_scene(p)


@pytest.mark.parametrize("content", [b"not an image", b"\x89PNG\r\n\x1a\n" + b"\0" * 20], ids=["text", "truncated-png"])
def test_a_cloth_mask_that_is_not_an_image_gets_one_line(tmp_path, content):
    (tmp_path / "m.png").write_bytes(content)
    with pytest.raises(INPUT_ERRORS) as e:
        load_scene(write(tmp_path, '[cloth]\nmask = "m.png"\n'))
    msg = str(e.value)
    assert msg.startswith("scene bad.toml: [cloth]") and "'mask'" in msg and "m.png" in msg and "\n" not in msg, msg


@pytest.mark.parametrize("text, field", [
    ("box = [1, 2]\n", "[[box]]"), ("cylinder = {center = [0, 0, 0]}\n", "[[cylinder]]"),
    ("light = 5\n", "[[light]]"), ("camera = [1]\n", "[camera]"), ("render = 1\n", "[render]"),
    ("name = 3\n", "'name'"), ('[terrain]\nheightmap = 5\n', "[terrain]"), ('[cloth]\nmask = [1]\n', "[cloth]"),
])
def test_tables_of_the_wrong_type_or_shape_get_one_line(tmp_path, text, field):
    p = write(tmp_path, text)
    if not text.startswith("["):                  # a top-level key: before the first table
        p.write_text(text + "[cloth]\nres = 4\n")
    with pytest.raises(INPUT_ERRORS) as e:
        load_scene(p)
    assert str(e.value).startswith("scene bad.toml: ") and field in str(e.value), str(e.value)


def test_script_times_are_bounded_by_the_budget_and_nesting_before_json(tmp_path):
    from clothlab.app.sandbox.script import load_script

    with pytest.raises(INPUT_ERRORS, match=r"events\[0\]\.t must be a number >= 0 and <= 100000 s"):
        parse_script({"events": [{"t": 1e308, "release": {}}]})
    assert parse_script({"events": [{"t": 1e5, "release": {}}]}).events[0].t == 1e5
    deep = tmp_path / "deep.json"
    deep.write_text('{"events": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(INPUT_ERRORS, match="deep.json: nested 100001 deep"):
        load_script(deep)
    big = tmp_path / "big.json"
    big.write_text('{"events": [{"t": 1' + "0" * 5000 + ', "release": {}}]}')    # an integer json cannot convert
    with pytest.raises(INPUT_ERRORS, match="big.json: not valid JSON"):
        load_script(big)
    brackets = tmp_path / "strings.json"      # brackets inside strings are not nesting
    brackets.write_text('{"events": [{"t": 0, "set": {"material": "' + "[" * 100 + '"}}]}')
    with pytest.raises(INPUT_ERRORS, match="material"):
        load_script(brackets)


def test_a_scripts_set_material_is_read_in_full_before_any_work(tmp_path, capsys):
    import numpy as np
    from PIL import Image

    mat = tmp_path / "mat"
    mat.mkdir()
    Image.fromarray(np.full((8, 8, 3), 128, np.uint8)).save(mat / "normal.png")
    (mat / "albedo.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")      # normal.png is fine, albedo.png is not
    script = tmp_path / "s.json"
    script.write_text(json.dumps({"events": [{"t": 0.05, "set": {"material": str(mat)}}]}))
    refused_in_one_line(capsys, ["render", "--scene", "drape", "--frames", "2", "--script", script,
                                 "--out", tmp_path / "r.png"], "s.json", "events[0].set.material", "albedo")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["mat", "s.json"]


def test_an_export_place_that_is_a_folder_is_refused_before_the_png(tmp_path, capsys):
    (tmp_path / "r.obj").mkdir()
    refused_in_one_line(capsys, ["render", "--scene", "drape", "--frames", "1", "--export", "obj",
                                 "--out", tmp_path / "r.png"], "--export", "r.obj")
    (tmp_path / "r.obj").rmdir()
    (tmp_path / "r_colliders.obj").mkdir()
    refused_in_one_line(capsys, ["render", "--scene", "drape", "--frames", "1", "--export", "obj",
                                 "--out", tmp_path / "r.png"], "--export", "r_colliders.obj")
    assert [q.name for q in tmp_path.iterdir()] == ["r_colliders.obj"]


def test_names_an_ascii_terminal_cannot_show_are_escaped_not_a_crash(tmp_path):
    from conftest import clothlab

    env = {"PYTHONIOENCODING": "ascii", "LANG": "C", "LC_ALL": "C"}
    r = clothlab("simulate", "--scene", tmp_path / "n\u00f6pe.toml", "--seconds", "1", "--out", tmp_path / "o",
                 env=env)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "n\\xf6pe.toml" in r.stderr and r.stderr.count("\n") == 1, r.stderr
    out = tmp_path / "\u00fcber"
    r = clothlab("simulate", "--scene", "drape", "--res", "4", "--seconds", "0.02", "--out", out, env=env)
    assert r.returncode == 0 and "\\xfcber" in r.stdout, r.stdout + r.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "metrics.json", "positions.npy"])


def huge_png(path, w=100_000, h=100_000):
    """A PNG whose header declares w x h pixels (no pixel data follows): decoding it would take gigabytes."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
                     + chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize("table", ["mask", "heightmap", "gobo"])
@pytest.mark.parametrize("side", [100_000, 9000])
def test_an_image_a_scene_names_is_checked_by_its_declared_size_before_decoding(tmp_path, run_cli, table, side):
    img = huge_png(tmp_path / "bomb.png", side, side)
    text = {"mask": f'[cloth]\nmask = "{img}"\n',
            "heightmap": f'[terrain]\nheightmap = "{img}"\n',
            "gobo": f'[[light]]\ntype = "spot"\nposition = [0, 3, 0]\ndirection = [0, -1, 0]\ngobo = "{img}"\n'}[table]
    scene = tmp_path / "s.toml"
    scene.write_text(text)
    out = tmp_path / ("o.png" if table == "gobo" else "o")
    cmd = ("render", "--scene", scene, "--frames", "1", "--width", "32", "--height", "32", "--material", "plain",
           "--out", out) if table == "gobo" else ("simulate", "--scene", scene, "--seconds", "0.05", "--out", out)
    r = run_cli(*cmd)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "declares" in r.stderr and "(8192 x 8192)" in r.stderr and "bomb.png" in r.stderr, r.stderr
    assert not out.exists()
