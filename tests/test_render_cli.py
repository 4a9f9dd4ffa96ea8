"""`clothlab render` contract: files written, frames, flags, and one-line exit-2 errors with nothing written."""
import json

import numpy as np
import pytest
from PIL import Image

from clothlab.app.offscreen.out_rule import MANIFEST


def write_material(mat):
    mat.mkdir()
    Image.fromarray(np.full((8, 8, 3), (128, 128, 255), np.uint8)).save(mat / "normal.png")
    Image.fromarray(np.full((8, 8, 3), (200, 40, 40), np.uint8)).save(mat / "albedo.png")
    Image.fromarray(np.full((8, 8, 3), (60, 10, 10), np.uint8)).save(mat / "ambient.png")
    Image.fromarray(np.full((8, 8, 3), (30, 30, 30), np.uint8)).save(mat / "specular.png")
    (mat / "report.json").write_text(json.dumps({"exponent": {"thesis": 12, "improved": 20},
                                                 "normal_convention": "opengl"}))


def test_render_writes_the_last_frame(run_cli, tmp_path):
    """The real console script, with a fitted material folder."""
    write_material(tmp_path / "mat")
    out = tmp_path / "a" / "drape.png"
    p = run_cli("render", "--scene", "drape", "--out", out, "--frames", 3, "--width", 64, "--height", 48,
                "--shadow-size", 256, "--pcf", 9, "--material", tmp_path / "mat")
    assert p.returncode == 0, p.stderr
    im = np.asarray(Image.open(out))
    assert im.shape == (48, 64, 3)
    assert im.std() > 5                    # not a blank image: sky, ground, cloth
    assert [f.name for f in out.parent.iterdir()] == ["drape.png"]     # no temp files left


def test_render_every_frame_into_a_folder(tmp_path, run_cli):
    """A real subprocess: it loads the renderer's kernels from the offline cache (a second Renderer in the
    test process would compile them again)."""
    out = tmp_path / "frames"
    p = run_cli("render", "--scene", "hang", "--out", f"{out}/", "--frames", "3", "--width", "48", "--height", "32",
                "--no-shadows", "--no-normal-map", "--light", "spot", "--time-of-day", "21", "--res", "8")
    assert p.returncode == 0, p.stderr
    names = sorted(f.name for f in out.iterdir() if f.name != MANIFEST)
    assert names == ["frame_00000.png", "frame_00001.png", "frame_00002.png"] and (out / MANIFEST).is_file()
    assert np.asarray(Image.open(out / names[0])).shape == (32, 48, 3)
    assert [f.name for f in tmp_path.iterdir()] == ["frames"]


@pytest.mark.parametrize("args, words", [
    (["--scene", "nope", "--out", "x.png"], "unknown scene"),
    (["--scene", "drape", "--out", "x.jpg"], ".png"),
    (["--scene", "drape", "--out", "x.png", "--frames", "0"], "--frames"),
    (["--scene", "drape", "--out", "x.png", "--width", "5"], "--width"),
    (["--scene", "drape", "--out", "x.png", "--pcf", "4"], "--pcf"),
    (["--scene", "drape", "--out", "x.png", "--light", "moon"], "--light"),
    (["--scene", "drape", "--out", "x.png", "--time-of-day", "25"], "--time-of-day"),
    (["--scene", "drape", "--out", "x.png", "--shadow-size", "4"], "--shadow-size"),
    (["--scene", "drape", "--out", "x.png", "--material", "no/such/dir"], "--material"),
    (["--scene", "drape"], "--out"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, args, words):
    """In-process through app.commands.cli.main (the console script's entry point; one real subprocess run below)."""
    from clothlab.app.commands.cli import main

    args = [str(tmp_path / a) if a in ("x.png", "x.jpg") else a for a in args]
    try:
        rc = main(["render", *args])
    except SystemExit as e:      # argparse errors
        rc = e.code
    assert rc == 2
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if not ln.startswith("[Taichi]")]
    assert len(err) == 1 and words in err[0]
    assert not list(tmp_path.iterdir())


def test_bad_argument_through_the_console_script(run_cli, tmp_path):
    p = run_cli("render", "--scene", "drape", "--out", tmp_path / "x.png", "--frames", "-1")
    assert p.returncode == 2 and "--frames" in p.stderr and "Traceback" not in p.stderr
    assert not list(tmp_path.iterdir())


def test_bad_material_folder_and_scene_tables(tmp_path, capsys):
    from clothlab.app.commands.cli import main

    mat = tmp_path / "mat"
    mat.mkdir()
    (mat / "normal.png").write_text("not an image")
    out = str(tmp_path / "o.png")
    assert main(["render", "--scene", "drape", "--out", out, "--frames", "1", "--material", str(mat)]) == 2
    assert "normal.png" in capsys.readouterr().err
    scene = tmp_path / "s.toml"
    cases = {'[[light]]\ntype = "spot"\nposition = [0, 2, 0]\ndirection = [0, -1, 0]\ninner_deg = 30\n'
             'outer_deg = 20\n': "outer_deg",
             '[render]\npcf = 5\n': "pcf",
             '[camera]\neye = [0, 1, 2]\nfov = 40\n': "fov",
             '[[light]]\ntype = "point"\nposition = [0, 2]\n': "position",
             '[[light]]\ntype = "spot"\nposition = [0, 2, 0]\ndirection = [0, -1, 0]\ngobo = "nope.png"\n': "gobo"}
    for text, word in cases.items():
        scene.write_text("[cloth]\nres = 4\n" + text)
        assert main(["render", "--scene", str(scene), "--out", out, "--frames", "1"]) == 2, text
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0] and "s.toml" in err[0], err
    assert not (tmp_path / "o.png").exists()
