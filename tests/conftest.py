"""Shared fixtures. Taichi is initialised once per test process, here (never at import)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
VENV_BIN = Path(sys.executable).parent
# Taichi's daily online version check races process exit without a network (app/taichi_tuning/tiinit.py); the test
# processes and every subprocess they start (plain Taichi programs too) run without it.
os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")


@pytest.fixture(scope="session", autouse=True)
def ti_cpu():
    from clothlab.app import taichi_tuning
    from clothlab.app.taichi_tuning.tiinit import init_taichi

    taichi_tuning.apply()          # as the `clothlab` command does (CLOTHLAB_TUNING=off: stock Taichi)
    init_taichi("cpu")
    yield


def clothlab(*args, env=None, timeout=600, cwd=None):
    """Run the real `clothlab` console script; returns CompletedProcess (text)."""
    exe = VENV_BIN / "clothlab"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "clothlab.app.commands.cli"]
    e = dict(os.environ)
    e.setdefault("VK_ICD_FILENAMES", "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")
    if env:
        e.update(env)
    return subprocess.run(cmd + [str(a) for a in args], capture_output=True, text=True,
                          env=e, timeout=timeout, cwd=cwd or ROOT)


@pytest.fixture
def run_cli():
    return clothlab
