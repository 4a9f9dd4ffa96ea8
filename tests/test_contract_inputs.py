"""Nothing accepted that cannot be right: every vector of a scene file is finite and in range, sizes that
overflow are refused, and each value has one rule wherever it is given (TOML, CLI, scripts, panel)."""
import json
import math

import pytest

from app.errors import INPUT_ERRORS
from app.scene_file import load_scene
from app.scene_render import camera_for, lights_for, settings_for_scene
from app.script import parse_script
from app.settings_table import check_setting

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
    from app.config import RATES

    for r in RATES:
        assert load_scene(write(tmp_path, f"[sim]\nrate = {int(r)}\n")).params.rate == r
        assert load_scene("drape", rate=r).params.rate == r
    for r in (59, 59.5, 1000):
        with pytest.raises(INPUT_ERRORS):
            load_scene(write(tmp_path, f"[sim]\nrate = {r}\n"))
        with pytest.raises(INPUT_ERRORS, match="--rate"):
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
    from app.config import list_scenes

    for name in list_scenes():
        scene = load_scene(name)
        s = settings_for_scene(scene)
        cam = camera_for(scene, s)
        assert all(math.isfinite(c) for c in (*cam.eye, *cam.target))
        assert lights_for(scene, s).lights


def test_json_writer_never_writes_a_bare_nan(tmp_path):
    import numpy as np

    from app.atomic import write_json

    p = write_json(tmp_path / "m.json", {"a": float("nan"), "b": [np.float32("inf"), -np.inf, 1.5],
                                         "c": {"d": np.float64("nan")}, "e": (np.int64(3), np.bool_(True))})

    def refuse(token):
        raise AssertionError(f"bare {token} in JSON")

    doc = json.loads(p.read_text(), parse_constant=refuse)
    assert doc == {"a": None, "b": ["inf", "-inf", 1.5], "c": {"d": None}, "e": [3, True]}
