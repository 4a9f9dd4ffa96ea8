"""Nothing left behind: output places checked before any work, folders clothlab wrote replaced as a whole,
stale temporaries of killed runs swept, permissions from the umask (app/offscreen/atomic.py and every command using it).
What an output may replace (the folder rule, inputs, links) is tested in tests/test_never_destroy.py."""
import json
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

from clothlab.app.offscreen.atomic import TAG, atomic_dir, atomic_file, check_out_place, sweep, temp_name
from clothlab.app.errors import UserError
from clothlab.app.offscreen.out_rule import MANIFEST


def main(argv, capsys):
    from clothlab.app.commands.cli import main as cli_main

    try:
        rc = cli_main([str(a) for a in argv])
    except SystemExit as e:
        rc = e.code
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if not ln.startswith("[Taichi]")]
    return rc, err


def dead_pid():
    """A PID that is certainly gone: a child that has exited and been reaped."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


# ------------------------------------------------------------------------------------------ output places

def place_cases(tmp_path):
    f = tmp_path / "existing_file"
    f.write_text("x")
    return {"under_a_file": f / "sub", "proc": "/proc/clothlab_x/sub"}


COMMANDS = {
    # the stack / scene given is bad as well: the error naming the output place shows it is checked first
    "simulate": lambda out: ["simulate", "--scene", "no_such_scene", "--seconds", "1", "--out", out],
    "render_dir": lambda out: ["render", "--scene", "no_such_scene", "--out", f"{out}/"],
    "render_png": lambda out: ["render", "--scene", "no_such_scene", "--out", f"{out}.png"],
    "fit": lambda out: ["fit", "no_such_stack.zip", "--out", out],
    "synth": lambda out: ["synth", "wool", "--size", "8", "--out", out],
    "figures": lambda out: ["figures", "--quick", "--out", out],
    "bench": lambda out: ["bench", "sim", "--tiny", "--out", out],
    "demo": lambda out: ["demo", "--offscreen", "--out", out],
    "lesson": lambda out: ["lesson", "--offscreen", "--out", out],
}


@pytest.mark.parametrize("cmd", sorted(COMMANDS))
@pytest.mark.parametrize("place", ["under_a_file", "proc"])
def test_unwritable_out_is_refused_first_with_one_line(tmp_path, capsys, cmd, place):
    out = place_cases(tmp_path)[place]
    before = sorted(p.name for p in tmp_path.iterdir())
    rc, err = main(COMMANDS[cmd](out), capsys)
    assert rc == 2
    assert len(err) == 1 and "--out" in err[0] and "Traceback" not in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before       # nothing written


def test_unwritable_video_is_refused_first(tmp_path, capsys):
    f = tmp_path / "existing_file"
    f.write_text("x")
    rc, err = main(["render", "--scene", "no_such_scene", "--out", tmp_path / "a.png",
                    "--video", f / "v.mp4"], capsys)
    assert rc == 2 and len(err) == 1 and "--video" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing_file"]


def test_out_that_is_a_file_or_a_precious_folder(tmp_path, capsys, monkeypatch):
    f = tmp_path / "f"
    f.write_text("x")
    for kind in ("dir",):
        with pytest.raises(UserError, match="not a folder"):
            check_out_place(f, "--out", kind)
    with pytest.raises(UserError, match="is a folder"):
        check_out_place(tmp_path, "--out", "file")
    monkeypatch.chdir(tmp_path)
    for precious in (".", str(tmp_path.parent), "/"):
        with pytest.raises(UserError, match="replaced as a whole"):
            check_out_place(precious, "--out", "dir")
    assert f.read_text() == "x"
    assert check_out_place(tmp_path / "new" / "deeper", "--out", "dir")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]       # the probe left nothing


# ------------------------------------------------------------------------------------------ atomic writes

def test_atomic_dir_replaces_the_folder_as_a_whole_or_not_at_all(tmp_path):
    out = tmp_path / "out"
    with atomic_dir(out) as d:                                            # an older output clothlab wrote
        (d / "stale.txt").write_text("old")
        (d / "sub").mkdir()
        (d / "sub" / "old.txt").write_text("old")
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "stale.txt", "sub"])
    with pytest.raises(RuntimeError):
        with atomic_dir(out) as d:
            (d / "new.txt").write_text("half")
            raise RuntimeError("boom")
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "stale.txt", "sub"])   # untouched on failure
    with atomic_dir(out) as d:
        (d / "new.txt").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "new.txt"]      # replaced, not merged
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]         # no temporaries beside it


def test_atomic_dir_checks_the_folder_rule_again_before_it_replaces(tmp_path):
    """A file put into the old folder while the new one is written keeps the old folder where it is."""
    out = tmp_path / "out"
    with atomic_dir(out) as d:
        (d / "a.txt").write_text("old")
    with pytest.raises(UserError, match="notes.txt"):
        with atomic_dir(out) as d:
            (d / "a.txt").write_text("new")
            (out / "notes.txt").write_text("the user's")
    assert (out / "notes.txt").read_text() == "the user's" and (out / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_atomic_file_renames_only_a_complete_file(tmp_path):
    p = tmp_path / "a.json"
    with pytest.raises(KeyboardInterrupt):
        with atomic_file(p) as tmp:
            tmp.write_text("{")
            raise KeyboardInterrupt
    assert not list(tmp_path.iterdir())
    with atomic_file(p) as tmp:
        assert tmp.suffix == ".json" and tmp.parent == p.parent
        tmp.write_text("{}")
    assert json.loads(p.read_text()) == {} and [q.name for q in tmp_path.iterdir()] == ["a.json"]


def test_sweep_removes_temporaries_of_dead_processes_only(tmp_path):
    gone = dead_pid()
    stale_dir = tmp_path / f".out.{TAG}-{gone}-abcdef"
    stale_dir.mkdir()
    (stale_dir / "frame_00000.png").write_bytes(b"x")
    stale_file = tmp_path / f".v.mp4.{TAG}-{gone}-123456.mp4"
    stale_file.write_bytes(b"x")
    mine = temp_name(tmp_path / "out")
    mine.mkdir()
    parent_alive = tmp_path / f".o.{TAG}-{os.getppid()}-aaaaaa"
    parent_alive.mkdir()
    user = tmp_path / ".hidden_user_file"
    user.write_text("keep")
    removed = sweep(tmp_path)
    assert sorted(removed) == sorted([stale_dir, stale_file])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([mine.name, parent_alive.name, user.name])


def test_outputs_get_the_users_umask(tmp_path):
    old = os.umask(0o027)
    try:
        with atomic_dir(tmp_path / "d") as d:
            (d / "f.txt").write_text("x")
        with atomic_file(tmp_path / "g.png") as tmp:
            tmp.write_bytes(b"x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "d").stat().st_mode) == 0o750
    assert stat.S_IMODE((tmp_path / "d" / "f.txt").stat().st_mode) == 0o640
    assert stat.S_IMODE((tmp_path / "g.png").stat().st_mode) == 0o640


# ------------------------------------------------------------------------------------------ the commands

# The whole commands run as real subprocesses: a fresh process loads its kernels from Taichi's offline cache,
# where a second World or Renderer in this process would compile them again.

def test_render_into_an_existing_folder_leaves_no_stale_frame(tmp_path, run_cli):
    out = tmp_path / "frames"
    with atomic_dir(out) as d:                                     # an older render's folder (with its manifest)
        (d / "frame_00009.png").write_bytes(b"stale")
    stale = tmp_path / f".frames.{TAG}-{dead_pid()}-abcdef"        # a killed run's temporary
    stale.mkdir()
    p = run_cli("render", "--scene", "hang", "--out", f"{out}/", "--frames", "2", "--width", "32",
                "--height", "24", "--no-shadows", "--res", "6")
    assert p.returncode == 0, p.stderr
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "frame_00000.png", "frame_00001.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames"]


def test_simulate_replaces_its_folder_sweeps_and_writes_valid_json_with_umask(tmp_path, run_cli):
    out = tmp_path / "sim"
    with atomic_dir(out) as d:                                     # an older output clothlab wrote
        (d / "positions.npy").write_bytes(b"older")
        (d / "stale_extra.txt").write_text("old")
    stale = tmp_path / f".sim.{TAG}-{dead_pid()}-abcdef"
    stale.mkdir()
    old = os.umask(0o022)          # the child inherits it
    try:
        p = run_cli("simulate", "--scene", "drape", "--res", "6", "--seconds", "0.05", "--out", out)
    finally:
        os.umask(old)
    assert p.returncode == 0, p.stderr
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "metrics.json", "positions.npy"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    assert stat.S_IMODE((out / "metrics.json").stat().st_mode) == 0o644
    assert stat.S_IMODE((out / MANIFEST).stat().st_mode) == 0o644

    def refuse(token):
        raise AssertionError(f"bare {token}")

    m = json.loads((out / "metrics.json").read_text(), parse_constant=refuse)
    assert m["finite"] is True and m["steps"] == 5
    assert np.isfinite(np.load(out / "positions.npy")).all()


@pytest.mark.parametrize("cmd", ["simulate", "render", "fit", "synth", "demo", "figures", "bench", "run"])
def test_every_subcommand_help_states_its_contract(capsys, cmd):
    from clothlab.app.commands.cli import main as cli_main

    with pytest.raises(SystemExit) as e:
        cli_main([cmd, "--help"])
    assert e.value.code == 0
    text = " ".join(capsys.readouterr().out.split()).lower()
    assert "refused" in text and ("written" in text or "writes" in text), text[:300]
    if cmd != "run":
        assert "replaced" in text or "renamed into place" in text, text[-600:]
