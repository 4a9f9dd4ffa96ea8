"""SIGKILL `simulate`, `render` and `fit` at random points: whatever is at --out afterwards is a complete
output (an older one, or the new one), never a half-written one; the next run onto the same --out
completes and leaves no temporaries, beside or inside it.

The default suite kills `simulate` once; the slow version kills each command 8 times (24 kills)."""
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from clothlab.app.offscreen.out_rule import MANIFEST
from conftest import ROOT, VENV_BIN

FRAMES = 12


def popen(args):
    exe = VENV_BIN / "clothlab"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "clothlab.app.commands.cli"]
    return subprocess.Popen(cmd + [str(a) for a in args], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def simulate_args(out):
    return ["simulate", "--scene", "drape", "--res", "8", "--seconds", "0.5", "--out", out]


def render_args(out):
    return ["render", "--scene", "hang", "--res", "6", "--frames", FRAMES, "--width", "32", "--height", "24",
            "--no-shadows", "--out", f"{out}/"]


def fit_args(out, stack):
    return ["fit", stack, "--out", out]


def check_simulate(out):
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "metrics.json", "positions.npy"]
    assert np.load(out / "positions.npy").shape == (8, 8, 3)
    assert json.loads((out / "metrics.json").read_text())["steps"] == 50


def check_render(out):
    names = sorted(p.name for p in out.iterdir() if p.name != MANIFEST)
    assert names == [f"frame_{k:05d}.png" for k in range(FRAMES)] and (out / MANIFEST).is_file()
    for n in names:
        with Image.open(out / n) as im:
            im.load()
            assert im.size == (32, 24)


def check_fit(out):
    names = {p.name for p in out.iterdir()}
    assert {"normal.png", "normal.npy", "report.json", "report.md"} <= names
    assert np.load(out / "normal.npy").ndim == 3
    json.loads((out / "report.json").read_text())
    with Image.open(out / "normal.png") as im:
        im.load()


def no_leftovers(out: Path):
    hidden_beside = [p.name for p in out.parent.iterdir() if p.name.startswith(".")]
    hidden_inside = [p.name for p in out.iterdir() if p.name.startswith(".") and p.name != MANIFEST] \
        if out.is_dir() else []
    assert hidden_beside == [] and hidden_inside == [], (hidden_beside, hidden_inside)


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    from fit_data import generic_stack

    folder, _ = generic_stack(tmp_path_factory.mktemp("stack") / "s", N=16)
    return folder


def kill_and_rerun(tmp_path, make_args, check, kills, seed, first_run=True):
    rng = random.Random(seed)
    out = tmp_path / "o" / "out"
    span = 4.0
    if first_run:
        # a complete run first: the older output a killed run must leave whole, and the time a run takes
        t0 = time.monotonic()
        p = popen(make_args(out))
        assert p.wait(timeout=600) == 0, p.stderr.read()
        span = time.monotonic() - t0
        check(out)
    for _ in range(kills):
        p = popen(make_args(out))
        time.sleep(rng.uniform(0.05, 1.1) * span)       # anywhere from start-up to the final rename
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=60)
        p.stderr.close()
        if out.exists():
            check(out)             # the older output or the new one, whole
    p = popen(make_args(out))
    assert p.wait(timeout=600) == 0, p.stderr.read()
    p.stderr.close()
    check(out)
    no_leftovers(out)


def test_one_kill_then_clean(tmp_path):
    """Default suite: `simulate` killed once (somewhere in its first 4 s), then a complete run."""
    kill_and_rerun(tmp_path, simulate_args, check_simulate, kills=1, seed=7, first_run=False)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["simulate", "render", "fit"])
def test_eight_kills_each_then_clean(tmp_path, stack, which):
    """3 x 8 = 24 SIGKILLs at random points."""
    make = {"simulate": simulate_args, "render": render_args, "fit": lambda o: fit_args(o, stack)}[which]
    check = {"simulate": check_simulate, "render": check_render, "fit": check_fit}[which]
    kill_and_rerun(tmp_path, make, check, kills=8, seed=len(which))
