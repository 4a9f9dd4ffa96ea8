"""The look's switches outside the renderer: the window panel's and the input scripts' settings (one table,
app/scene/settings_table.py; the thesis switch sets exactly what RenderSettings.thesis() does, and a single
change of its parts turns it off) and the `clothlab render` flags --antialias and --thesis-look."""
import argparse

import pytest


def test_thesis_look_switch_sets_the_three_parts_and_reads_them_back():
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.render.settings import RenderSettings

    sb, _ = build_sandbox("hang", 96, 64, material="plain", res=8)
    rs, d = sb.renderer.settings, RenderSettings()
    assert not sb.get("thesis_look")
    sb.set("thesis_look", True)
    assert (rs.translucency, rs.ambient_model, rs.antialias) == (0.0, "constant", "off") and sb.get("thesis_look")
    sb.set("antialias", "edges")                      # one part back on: no longer the thesis's model
    assert rs.antialias == "edges" and not sb.get("thesis_look")
    sb.set("thesis_look", False)
    assert (rs.translucency, rs.ambient_model, rs.antialias) == (d.translucency, d.ambient_model, d.antialias)
    sb.set("translucency", 0.5)
    sb.set("ambient_model", "constant")
    assert (rs.translucency, rs.ambient_model) == (0.5, "constant")


@pytest.mark.parametrize("name,value", [("translucency", 1.5), ("translucency", "x"), ("antialias", "msaa"),
                                        ("ambient_model", "sky"), ("thesis_look", 1)])
def test_bad_look_values_from_the_panel_or_a_script_name_the_field(name, value):
    from clothlab.app.errors import UserError
    from clothlab.app.scene.settings_table import check_setting

    with pytest.raises(UserError, match=rf"a\.json: events\[0\]\.set\.?{name}"):
        check_setting(name, value, "a.json: events[0].set")


def test_render_flags_antialias_and_thesis_look():
    from clothlab.app.commands.render import register
    from clothlab.app.offscreen.frames import settings_from_args
    from clothlab.app.scene.scene_file import load_scene

    p = argparse.ArgumentParser()
    register(p.add_subparsers())
    scene = load_scene("hang", res=8)
    base = ["render", "--scene", "hang", "--out", "x.png"]
    s = settings_from_args(scene, p.parse_args(base))
    assert (s.antialias, s.ambient_model) == ("edges", "hemisphere") and s.translucency > 0
    assert settings_from_args(scene, p.parse_args(base + ["--antialias", "off"])).antialias == "off"
    t = settings_from_args(scene, p.parse_args(base + ["--thesis-look"]))
    assert t == s.thesis()


def test_bench_render_only_look_reports_both_ratios_by_name(run_cli, tmp_path):
    """`clothlab bench render --only look`: the two ratios by name in render_look.json (each the defaults' median
    over the thesis's), its targets, and the chart."""
    import json

    out = tmp_path / "bench"
    r = run_cli("bench", "render", "--only", "look", "--tiny", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    j = json.loads((out / "render_look.json").read_text())
    lc = j["look_cost"]
    for kind, ratio in (("incremental_ms", "ratio_incremental"), ("full_redraw_ms", "ratio_full_redraw")):
        assert set(lc[kind]) == {"thesis", "thesis_antialiased", "look"} and min(lc[kind].values()) > 0
        assert lc[ratio] == pytest.approx(lc[kind]["look"] / lc[kind]["thesis"])
    assert set(j["targets"]) == {"look_incremental_le_1.15x_thesis", "look_full_redraw_le_1.15x_thesis"}
    assert all((out / c).stat().st_size > 1000 for c in j["charts"])
