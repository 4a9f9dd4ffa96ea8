"""Outputs that never destroy (app/offscreen/out_rule.py, the folder rule of docs/contracts.md): every command that
writes, run as a real subprocess against a folder of the user's files and against a folder holding its
own inputs, is refused with one line and exit 2, and every byte that was there before is still there;
a folder clothlab wrote is replaced, an empty folder is accepted, a symbolic link is refused."""
import hashlib
import json
import os
import zipfile

import numpy as np
import pytest

from clothlab.app.offscreen.atomic import atomic_dir, atomic_file, check_out_place
from clothlab.app.errors import UserError
from clothlab.app.offscreen.out_rule import MANIFEST, check_apart, check_names, foreign_entry, start_manifest

SIM = ["--seconds", "0.05", "--res", "6"]
RENDER = ["--res", "6", "--frames", "2", "--width", "32", "--height", "24", "--no-shadows"]


def snapshot(root):
    """Every entry under root: a file's SHA-256, a folder, a link's target."""
    snap = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = os.path.join(dirpath, name)
            rel = os.path.relpath(p, root)
            if os.path.islink(p):
                snap[rel] = "link -> " + os.readlink(p)
            elif os.path.isdir(p):
                snap[rel] = "folder"
            else:
                with open(p, "rb") as f:
                    snap[rel] = hashlib.sha256(f.read()).hexdigest()
    return snap


def user_folder(root):
    """A folder of the user's files, one in a sub-folder, one hidden."""
    u = root / "u"
    (u / "sub").mkdir(parents=True)
    (u / "important.txt").write_text("precious")
    (u / "sub" / "IMG_0001.jpg").write_bytes(bytes(range(256)) * 4)
    (u / ".hidden").write_text("also mine")
    return u


def inputs_folder(root):
    """A folder holding every kind of input: a scene, a stack (photographs and lights.json), a zip,
    ground truth, a material, a script."""
    d = root / "d"
    d.mkdir()
    (d / "s.toml").write_text('name = "s"\n[cloth]\nres = 6\n')
    (d / "lights.json").write_text(json.dumps({"lights": [[0, 0, 1]] * 3}))
    for k in range(3):
        (d / f"img_{k:03d}.png").write_bytes(b"\x89PNG not really" + bytes([k]))
    with zipfile.ZipFile(d / "UBO_X8.zip", "w") as z:
        z.writestr("a.txt", "x")
    np.save(d / "gt.npy", np.tile([0.0, 0.0, 1.0], (8, 8, 1)))
    (d / "normal.png").write_bytes(b"material")
    (d / "drag.json").write_text(json.dumps({"events": []}))
    return d


# (name, argv) for each writing command against the folder `u` of the user's files
USER_CASES = {
    "simulate": lambda u: ["simulate", "--scene", "drape", *SIM, "--out", u],
    "render frames": lambda u: ["render", "--scene", "hang", *RENDER, "--out", f"{u}/"],
    "render png, no suffix": lambda u: ["render", "--scene", "hang", *RENDER, "--out", u],
    "fit": lambda u: ["fit", "no_such_stack.zip", "--out", u],
    "synth": lambda u: ["synth", "wool", "--size", "8", "--out", u],
    "figures": lambda u: ["figures", "--quick", "--out", u],
    "lesson": lambda u: ["lesson", "--offscreen", "--width", "32", "--height", "24", "--out", u],
    "demo": lambda u: ["demo", "--offscreen", "--seconds", "2", "--width", "32", "--height", "24",
                       "--material-size", "8", "--out", u],
}


@pytest.mark.parametrize("case", sorted(USER_CASES))
def test_a_folder_of_user_files_is_refused_and_kept_byte_for_byte(tmp_path, run_cli, case):
    u = user_folder(tmp_path)
    before = snapshot(tmp_path)
    p = run_cli(*USER_CASES[case](u), env={"CLOTHLAB_CACHE": str(tmp_path / "cache")})
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(err) == 1 and "--out" in err[0] and "Traceback" not in p.stderr, p.stderr
    assert str(u) in err[0]
    if case.startswith("render png"):
        assert "is a folder" in err[0] and "trailing slash" in err[0]
    else:
        assert "important.txt" in err[0] and "did not write" in err[0]     # an example of what it keeps
    assert snapshot(tmp_path) == before


def test_render_png_that_is_an_existing_folder_is_refused(tmp_path, run_cli):
    photos = tmp_path / "photos.png"
    photos.mkdir()
    (photos / "IMG_0001.jpg").write_bytes(b"a photograph")
    (photos / "table.csv").write_text("a,b\n")
    before = snapshot(tmp_path)
    p = run_cli("render", "--scene", "hang", *RENDER, "--out", photos)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "is a folder" in p.stderr, p.stderr
    assert snapshot(tmp_path) == before


# (name, argv) for each command against the folder `d` that holds its own inputs
INPUT_CASES = {
    "simulate, scene": lambda d: ["simulate", "--scene", d / "s.toml", *SIM, "--out", d],
    "render frames, scene": lambda d: ["render", "--scene", d / "s.toml", *RENDER, "--out", f"{d}/"],
    "render frames, material": lambda d: ["render", "--scene", "hang", *RENDER, "--material", d, "--out", f"{d}/"],
    "render png into the material": lambda d: ["render", "--scene", "hang", *RENDER, "--material", d,
                                               "--out", d / "normal.png"],
    "render frames, script": lambda d: ["render", "--scene", "hang", *RENDER, "--script", d / "drag.json",
                                        "--out", f"{d}/"],
    "render video into the material": lambda d: ["render", "--scene", "hang", *RENDER, "--material", d,
                                                 "--out", d.parent / "a.png", "--video", d / "v.gif"],
    "run, screenshot into the material": lambda d: ["run", "--material", d, "--screenshot", d / "shot.png"],
    "fit, folder stack": lambda d: ["fit", d, "--out", d],
    "fit, inside the folder stack": lambda d: ["fit", d, "--out", d / "fit"],
    "fit, zip": lambda d: ["fit", d / "UBO_X8.zip", "--out", d],
    "fit, gt": lambda d: ["fit", "no_such_stack.zip", "--gt", d / "gt.npy", "--out", d],
    "figures, cache": lambda d: ["figures", "--quick", "--out", d],
    "demo, cache": lambda d: ["demo", "--offscreen", "--out", d],
    "lesson, cache": lambda d: ["lesson", "--offscreen", "--out", d],
    "figures, inside the cache": lambda d: ["figures", "--quick", "--out", d / "cache" / "figs"],
}


@pytest.mark.parametrize("case", sorted(INPUT_CASES))
def test_an_output_that_is_holds_or_lies_inside_an_input_is_refused(tmp_path, run_cli, case):
    d = inputs_folder(tmp_path)
    (d / "cache").mkdir()                  # the material cache, an input of figures, demo and render
    (d / "cache" / "wool.txt").write_text("cached")
    before = snapshot(tmp_path)
    p = run_cli(*INPUT_CASES[case](d), env={"CLOTHLAB_CACHE": str(d / "cache")})
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(err) == 1 and "Traceback" not in p.stderr, p.stderr
    assert "the input" in err[0] and any(f in err[0] for f in ("--out", "--video", "--screenshot")), err
    assert snapshot(tmp_path) == before


def test_an_input_the_scene_names_keeps_its_folder(tmp_path, run_cli):
    """simulate with a scene whose [cloth] mask lies in the --out folder (the scene file elsewhere)."""
    from PIL import Image

    d = tmp_path / "d"
    with atomic_dir(d / "x") as w:     # a folder clothlab wrote (the folder rule lets it go) holds the mask
        Image.fromarray(np.full((4, 4), 255, np.uint8)).save(w / "mask.png")
    scene = tmp_path / "s.toml"
    scene.write_text(f'name = "s"\n[cloth]\nres = 6\nmask = "{d / "x" / "mask.png"}"\n')
    before = snapshot(tmp_path)
    p = run_cli("simulate", "--scene", scene, *SIM, "--out", d / "x")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "[cloth] mask" in p.stderr and "holds the input" in p.stderr
    assert snapshot(tmp_path) == before


def test_a_fit_into_the_synth_folder_it_reads_is_refused(tmp_path, run_cli):
    """A folder clothlab wrote (the folder rule would let it go) that holds the stack is still kept."""
    syn = tmp_path / "syn"
    assert run_cli("synth", "wool", "--size", "8", "--out", syn).returncode == 0
    before = snapshot(tmp_path)
    p = run_cli("fit", syn / "UBO_WOOL8.zip", "--out", syn, "--no-figures")
    assert p.returncode == 2 and "holds the input STACK" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert snapshot(tmp_path) == before


# ------------------------------------------------------------------------------------------ what is accepted

def test_a_folder_clothlab_wrote_is_replaced_and_an_empty_one_accepted(tmp_path, run_cli):
    out = tmp_path / "sim"
    out.mkdir()                                                   # empty: accepted
    for _ in range(2):                                            # the second run replaces the first's folder
        p = run_cli("simulate", "--scene", "drape", *SIM, "--out", out)
        assert p.returncode == 0, p.stderr
        assert sorted(q.name for q in out.iterdir()) == [MANIFEST, "metrics.json", "positions.npy"]
    m = json.loads((out / MANIFEST).read_text())
    assert sorted(m["files"]) == ["metrics.json", "positions.npy"] and m["folders"] == []
    assert m["files"]["positions.npy"]["bytes"] == (out / "positions.npy").stat().st_size
    (out / "positions.npy").write_bytes(b"edited by the user")   # changed since: kept
    p = run_cli("simulate", "--scene", "drape", *SIM, "--out", out)
    assert p.returncode == 2 and "changed since clothlab wrote it" in p.stderr, p.stderr
    assert (out / "positions.npy").read_bytes() == b"edited by the user"


def test_symlinked_outputs_are_refused(tmp_path, run_cli):
    target = tmp_path / "target"
    with atomic_dir(target) as d:                   # even a folder clothlab wrote, behind a link
        (d / "a.txt").write_text("x")
    (tmp_path / "link").symlink_to(target)
    (tmp_path / "photo.png").write_bytes(b"the user's photo")
    (tmp_path / "link.png").symlink_to(tmp_path / "photo.png")
    before = snapshot(tmp_path)
    for argv in (["simulate", "--scene", "drape", *SIM, "--out", tmp_path / "link"],
                 ["render", "--scene", "hang", *RENDER, "--out", tmp_path / "link.png"]):
        p = run_cli(*argv)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert "symbolic link" in p.stderr
    assert snapshot(tmp_path) == before and (tmp_path / "link").is_symlink()


# ------------------------------------------------------------------------------------------ bench

def test_bench_refuses_to_write_over_a_file_it_did_not_write(tmp_path, run_cli):
    u = user_folder(tmp_path)
    (u / "summary.md").write_text("my own summary")
    before = snapshot(tmp_path)
    p = run_cli("bench", "sim", "--tiny", "--out", u)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "summary.md" in p.stderr, p.stderr
    assert snapshot(tmp_path) == before


def test_files_written_into_a_folder_are_listed_and_nothing_else_goes(tmp_path):
    """bench's way: files renamed into a folder that keeps the user's files; each listed in its manifest."""
    u = user_folder(tmp_path)
    before = snapshot(u)
    start_manifest(u)
    for name in ("sim.json", "sim_peer.png"):
        with atomic_file(u / name) as tmp:
            tmp.write_text(name)
    m = json.loads((u / MANIFEST).read_text())
    assert sorted(m["files"]) == ["sim.json", "sim_peer.png"]
    after = snapshot(u)
    assert {k: after[k] for k in before} == before
    check_names(u, r"^sim.*\.(json|png)$")            # bench's own files: written over again
    (u / "sim.json").write_text("edited")
    with pytest.raises(UserError, match="sim.json"):
        check_names(u, r"^sim.*\.(json|png)$")
    with pytest.raises(UserError, match="did not write"):     # the user's files keep the folder from going
        check_out_place(u, "--out", "dir")


@pytest.mark.slow
def test_bench_keeps_the_users_files(tmp_path, run_cli):
    u = user_folder(tmp_path)
    before = snapshot(u)
    p = run_cli("bench", "startup", "--tiny", "--out", u)
    assert p.returncode == 0, p.stderr
    after = snapshot(u)
    assert {k: after[k] for k in before} == before and "startup.json" in after


# ------------------------------------------------------------------------------------------ the rule itself

def test_the_folder_rule(tmp_path):
    assert foreign_entry(tmp_path / "missing") is None
    empty = tmp_path / "empty"
    empty.mkdir()
    assert foreign_entry(empty) is None
    out = tmp_path / "out"
    with atomic_dir(out) as d:
        (d / "frames").mkdir()
        (d / "frames" / "frame_00000.png").write_bytes(b"x")
        (d / "a.json").write_text("{}")
    assert foreign_entry(out) is None
    (out / "frames" / "mine.txt").write_text("x")                  # deep inside: still found
    assert "frames/mine.txt" in foreign_entry(out)
    (out / "frames" / "mine.txt").unlink()
    (out / "frames" / "link").symlink_to(tmp_path)                 # a link is never clothlab's
    assert "frames/link" in foreign_entry(out)
    (out / "frames" / "link").unlink()
    (out / MANIFEST).write_text("not json")
    assert "no clothlab manifest" in foreign_entry(out)


def test_a_cache_entry_is_replaced_whatever_it_holds(tmp_path):
    """The material cache is clothlab's own (no output may lie in it): a damaged entry is rebuilt."""
    entry = tmp_path / "fit"
    entry.mkdir()
    (entry / "normal.png").write_bytes(b"truncated, no manifest")
    with atomic_dir(entry, owned=True) as d:
        (d / "normal.png").write_bytes(b"rebuilt")
    assert (entry / "normal.png").read_bytes() == b"rebuilt" and foreign_entry(entry) is None


def test_apart_resolves_links(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "s.toml").write_text("")
    (tmp_path / "alias").symlink_to(d)
    for out, word in ((tmp_path / "alias", "holds"), (tmp_path / "alias" / "x", "lies inside"),
                      (d / "s.toml", "is")):
        with pytest.raises(UserError, match=word):
            check_apart(out, [("--scene", d / "s.toml"), ("--material", d)])
    check_apart(tmp_path / "other", [("--scene", d / "s.toml"), ("--gt", None), ("--x", tmp_path / "nope")])


@pytest.mark.slow
def test_the_demo_replaces_the_folder_it_wrote(tmp_path, run_cli):
    out = tmp_path / "demo"
    argv = ["demo", "--offscreen", "--seconds", "2", "--width", "32", "--height", "24", "--material-size", "8",
            "--out", out]
    for _ in range(2):                    # the second run replaces the first's DIR as a whole
        p = run_cli(*argv, env={"CLOTHLAB_CACHE": str(tmp_path / "cache")})
        assert p.returncode == 0, p.stderr
        assert sorted(q.name for q in out.iterdir()) == [MANIFEST, "demo.mp4", "drag.json", "frames"]
        assert len(list((out / "frames").glob("frame_*.png"))) == 60
        assert sorted(q.name for q in tmp_path.iterdir()) == ["cache", "demo"]     # no temporaries beside it
    assert foreign_entry(out) is None
