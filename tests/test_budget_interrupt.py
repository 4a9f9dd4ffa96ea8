"""The work budget and Ctrl-C: a run beyond the budget is refused before any work (one line, exit 2,
nothing written); a long run stops within a second of SIGINT with exit code 130 and leaves nothing behind;
slicing the stepping into bounded launches does not change a single bit of the result."""
import fcntl
import os
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time

import numpy as np
import pytest

from clothlab.app.commands.cli import main
from conftest import ROOT, VENV_BIN

# (arguments, words of the one line) of runs beyond the budget; each is refused before ti.init or any output
OVER_BUDGET = [
    (["render", "--scene", "drape", "--frames", "1", "--fps", "1e-300", "--out", "{d}/r.png"], "1e+302 steps"),
    (["render", "--scene", "drape", "--frames", "1000000000", "--out", "{d}/r.png"], "--frames"),
    (["render", "--scene", "drape", "--frames", "100000", "--fps", "1000", "--width", "8192", "--height", "8192",
      "--out", "{d}/frames/"], "pixels"),
    (["render", "--scene", "drape", "--res", "1024", "--frames", "1", "--fps", "0.00002", "--out", "{d}/r.png"],
     "particle-steps"),
    (["simulate", "--scene", "drape", "--res", "1024", "--seconds", "1e5", "--out", "{d}/s"], "particle-steps"),
    (["simulate", "--scene", "drape", "--seconds", "1e5", "--export", "npz", "--out", "{d}/s"], "frames"),
    (["simulate", "--scene", "drape", "--seconds", "1e-300", "--out", "{d}/s"], "less than one step"),
    (["simulate", "--scene", "drape", "--seconds", "0.004", "--out", "{d}/s"], "less than one step"),
    (["demo", "--offscreen", "--seconds", "600", "--width", "8192", "--height", "8192", "--out", "{d}/demo"],
     "pixels"),
]


@pytest.mark.parametrize("args, words", OVER_BUDGET, ids=[f"{a[0]}-{i}-{w}" for i, (a, w) in enumerate(OVER_BUDGET)])
def test_runs_beyond_the_budget_are_refused_in_one_line(tmp_path, capsys, args, words):
    rc = main([a.format(d=tmp_path) for a in args])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and words in err and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_the_budget_is_stated_in_every_commands_help(capsys):
    for cmd in ("simulate", "render", "demo"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        out = " ".join(capsys.readouterr().out.split())
        assert "work budget" in out and ("1e11 pixels" if cmd == "demo" else "1e7 steps") in out, (cmd, out)


def test_slicing_does_not_change_the_result():
    """Sliced(world.advance)(n) is n steps in the same order as one world.advance(n): bit for bit."""
    from clothlab.app.offscreen.budget import Sliced
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.sim.world import World

    a, b = World(load_scene("drape", res=8)), World(load_scene("drape", res=8))
    a.advance(300)
    calls = []

    def advance(k):
        calls.append(k)
        b.advance(k)
    Sliced(advance, slice_s=1e-9)(300)          # every launch "slow": slices stay at 1 step
    Sliced(advance)(0)
    assert sum(calls) == 300 and len(calls) == 300
    sliced = Sliced(b.advance)                  # quick launches: slices double, and stay large for the next call
    for n in (1, 2, 3, 694):
        sliced(n)
    a.advance(700)
    assert a.steps == b.steps == 1000
    np.testing.assert_array_equal(a.cloth.x.to_numpy(), b.cloth.x.to_numpy())


def test_slices_grow_while_quick_and_shrink_when_slow(monkeypatch):
    import types

    from clothlab.app.offscreen import budget

    clock = {"t": 0.0, "launches": 0}
    calls = []

    def advance(k):                                     # 1 ms a step, the first launch (compiling) 5 s
        calls.append(k)
        clock["launches"] += 1
        clock["t"] += 5.0 if clock["launches"] == 1 else 1e-3 * k
    monkeypatch.setattr(budget, "time", types.SimpleNamespace(perf_counter=lambda: clock["t"]))
    sliced = budget.Sliced(advance, slice_s=0.1)
    sliced(10_000)
    assert sum(calls) == 10_000
    # never more than twice the target per launch after the first, and not thousands of tiny launches
    assert max(calls[1:]) * 1e-3 <= 0.2 and len(calls) < 200, calls
    # warm: a frame's few steps go in one launch
    del calls[:]
    for _ in range(10):
        sliced(3)
    assert calls == [3] * 10


def popen_on_tty(args, cwd):
    """The command with stderr on a pseudo-terminal, so that its progress bar of steps is drawn."""
    exe = VENV_BIN / "clothlab"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "clothlab.app.commands.cli"]
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))     # 100 columns, 24 rows
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen(cmd + args, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave,
                         env=env, start_new_session=True)
    os.close(slave)
    return p, master


def read_some(fd, wait):
    r, _, _ = select.select([fd], [], [], wait)
    if not r:
        return b""
    try:
        return os.read(fd, 65536)
    except OSError:                  # the child closed the terminal
        return b""


def interrupt_when_stepping(args, cwd, min_steps=3, start_timeout=300):
    """Start the command, wait until its bar has counted min_steps steps (compiled, stepping in slices), send
    SIGINT; returns (seconds from SIGINT to exit, exit code, everything it wrote to the terminal)."""
    p, fd = popen_on_tty(args, cwd)
    seen = b""
    try:
        t_end = time.monotonic() + start_timeout
        while True:
            seen += read_some(fd, 0.05)
            counts = [int(c) for c in re.findall(rb"\| *(\d+)/\d+", seen)]
            if counts and max(counts) >= min_steps:
                break
            assert p.poll() is None, f"ended before stepping: {seen[-2000:]!r}"
            assert time.monotonic() < t_end, f"never started stepping: {seen[-2000:]!r}"
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        while p.poll() is None and time.monotonic() - t0 < 120:
            seen += read_some(fd, 0.02)
        dt = time.monotonic() - t0
        seen += read_some(fd, 0.1)
        return dt, p.returncode, seen.decode("utf-8", "replace")
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        os.close(fd)


LONG_RUNS = {
    # 10^7 steps each (the most the budget allows): before the stepping ran in slices the serial step kernel
    # took them in one launch, and Ctrl-C was seen only when it returned, a minute or more later
    "simulate": ["simulate", "--scene", "drape", "--seconds", "1e5", "--out", "out"],
    "render": ["render", "--scene", "drape", "--frames", "1", "--fps", "1e-5", "--material", "plain",
               "--width", "16", "--height", "16", "--no-shadows", "--out", "out.png"],
}


@pytest.mark.parametrize("name", sorted(LONG_RUNS))
def test_ctrl_c_stops_a_long_run_within_a_second_and_leaves_nothing(tmp_path, name):
    dt, rc, text = interrupt_when_stepping(LONG_RUNS[name], tmp_path)
    assert rc == 130, text[-2000:]
    assert "interrupted" in text and "Traceback" not in text, text[-2000:]
    # a second is the contract; the rest is slack for a loaded machine (the process's exit included)
    assert dt < 2.0, f"{dt:.2f} s from SIGINT to exit"
    assert list(tmp_path.iterdir()) == [], "left behind: " + ", ".join(p.name for p in tmp_path.iterdir())
