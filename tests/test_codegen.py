"""The code-generation levels (app/taichi_tuning/codegen.py): the options reach Taichi's own LLVM, they change which passes
run and nothing of what the kernels compute."""
import ctypes
import os
import platform
import sys

import numpy as np
import pytest

from conftest import ROOT, clothlab

LINUX_X64 = sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")
PROBE = """
import taichi as ti
from clothlab.app import taichi_tuning
from clothlab.app.taichi_tuning.tiinit import init_taichi
taichi_tuning.apply()                    # as the clothlab command does
init_taichi("cpu")
x = ti.field(ti.f32, shape=64)
@ti.kernel
def twice():
    for i in x:
        x[i] = x[i] * 2.0 + 1.0
twice()
ti.sync()
"""


def passes_run(tmp_path, level):
    """The pass list of a small kernel's code generation in a process at `level`: from the offline cache once a
    first run filled it (a kernel compiled afresh also runs Taichi's IR optimization, LSR among its passes)."""
    import subprocess

    probe = tmp_path / "probe.py"            # (a file: Taichi reads a kernel's source from it)
    probe.write_text(PROBE)
    env = dict(os.environ, CLOTHLAB_CODEGEN=level, CLOTHLAB_LLVM_OPTIONS="-debug-pass=Structure",
               CLOTHLAB_TI_CACHE=str(tmp_path / "cache"))
    r = subprocess.run([sys.executable, str(probe)], capture_output=True, text=True, env=env, cwd=ROOT,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stderr


@pytest.mark.skipif(not LINUX_X64, reason="the LLVM entry point is looked up in Linux x86-64 builds of Taichi")
def test_each_level_runs_its_passes(tmp_path):
    passes_run(tmp_path, "taichi")           # fills the cache
    own = passes_run(tmp_path, "taichi")
    lean = passes_run(tmp_path, "lean")
    quick = passes_run(tmp_path, "quick")
    assert "Loop Strength Reduction" in own and "Post RA top-down list latency scheduler" in own
    assert "Greedy Register Allocator" in own
    for text in (lean, quick):          # the passes that cost a warm start much and the kernels nothing
        assert "Loop Strength Reduction" not in text and "Post RA top-down" not in text
    assert "Greedy Register Allocator" in lean and "Fast Register Allocator" not in lean
    assert "Fast Register Allocator" in quick and "Greedy Register Allocator" not in quick


@pytest.mark.skipif(not LINUX_X64, reason="the LLVM entry point is looked up in Linux x86-64 builds of Taichi")
def test_the_test_process_runs_lean_and_the_entry_point_is_where_the_library_is():
    from clothlab.app.taichi_tuning import codegen

    assert codegen.applied() == "lean"      # init_taichi (conftest) applied the default
    path = codegen.core_library()
    found = codegen.elf_symbols(path, (codegen.ENTRY, codegen.ANCHOR))
    assert set(found) == {codegen.ENTRY, codegen.ANCHOR}
    lib = ctypes.CDLL(path)
    anchor = ctypes.cast(lib[codegen.ANCHOR.decode()], ctypes.c_void_p).value
    base = None                              # where the file's first page is mapped: the symbols' origin
    with open("/proc/self/maps") as f:
        for ln in f:
            parts = ln.split()
            if len(parts) >= 6 and parts[5] == os.path.realpath(path) and int(parts[2], 16) == 0:
                base = int(parts[0].split("-")[0], 16)
                break
    assert base is not None and anchor - found[codegen.ANCHOR] == base


def test_elf_symbols_of_a_file_that_is_not_elf_or_lacks_them(tmp_path):
    from clothlab.app.taichi_tuning import codegen

    f = tmp_path / "not_elf.so"
    f.write_bytes(b"#!/bin/sh\n" * 100)
    assert codegen.elf_symbols(f, (codegen.ENTRY,)) == {}
    assert codegen.elf_symbols(sys.executable, (b"no_such_symbol_anywhere_4711",)) == {}


def test_levels_rule_and_override(monkeypatch):
    from clothlab.app.taichi_tuning import codegen

    assert codegen.for_run(frames=1) == "quick" and codegen.for_run(steps=codegen.QUICK_MAX_STEPS) == "quick"
    assert codegen.for_run(frames=codegen.QUICK_MAX_FRAMES + 1) == "lean"
    assert codegen.for_run(steps=codegen.QUICK_MAX_STEPS + 1) == "lean"
    monkeypatch.setenv("CLOTHLAB_CODEGEN", "taichi")
    assert codegen.level_for("quick") == "taichi"
    monkeypatch.delenv("CLOTHLAB_CODEGEN")
    assert codegen.level_for("quick") == "quick"
    with pytest.raises(ValueError):
        codegen.level_for("fastest")
    monkeypatch.setenv("CLOTHLAB_LLVM_OPTIONS", "-disable-lsr  -debug-pass=Structure")
    assert codegen.extra_options() == ("-disable-lsr", "-debug-pass=Structure")


@pytest.mark.parametrize("env, value", [("CLOTHLAB_CODEGEN", "fastest"), ("CLOTHLAB_LLVM_OPTIONS", "-help"),
                                        ("CLOTHLAB_LLVM_OPTIONS", "O0")])
def test_a_bad_environment_value_is_one_line_and_writes_nothing(tmp_path, env, value):
    out = tmp_path / "sim"
    r = clothlab("simulate", "--scene", "hang", "--seconds", "0.05", "--res", "8", "--out", out, env={env: value})
    assert r.returncode == 2 and env in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr and not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("level", ["quick", "taichi"])
def test_a_level_changes_no_position_and_no_pixel(tmp_path, level):
    """The same simulation and frame at `level` and at the default: equal bit for bit."""
    out = {}
    for lv in ("lean", level):
        env = {"CLOTHLAB_CODEGEN": lv}
        r = clothlab("simulate", "--scene", "drape", "--seconds", "0.3", "--res", "16", "--out", tmp_path / f"s_{lv}",
                     env=env)
        assert r.returncode == 0, r.stderr
        r = clothlab("render", "--scene", "drape", "--frames", "2", "--width", "160", "--height", "90", "--out",
                     tmp_path / f"r_{lv}.png", env=env)
        assert r.returncode == 0, r.stderr
        from PIL import Image

        out[lv] = (np.load(tmp_path / f"s_{lv}" / "positions.npy"), np.asarray(Image.open(tmp_path / f"r_{lv}.png")))
    assert np.array_equal(out["lean"][0], out[level][0])
    assert np.array_equal(out["lean"][1], out[level][1]) and out["lean"][1].std() > 0
