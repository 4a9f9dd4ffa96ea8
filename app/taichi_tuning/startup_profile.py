"""Where a command's start-up time goes (`clothlab bench startup`).

With CLOTHLAB_STARTUP_PROFILE=FILE.json in the environment, `app.taichi_tuning.tiinit.init_taichi` installs this before
`ti.init`; at exit FILE.json gets (seconds):
  - front_end_s: Taichi's Python front end (kernel AST -> IR, once per kernel and process);
  - compile_s:   the first launch of each kernel (code generation, or loading it from the offline cache);
  - launch_s:    every later launch (the kernels' run time, plus argument passing);
  - io_s:        reading and writing the command's files (fit stack in, outputs out, PNG, .npy);
  - init_s:      ti.init itself; process_s: wall time from the interpreter's start to exit;
  - codegen:     the code-generation level the process ran at (app/taichi_tuning/codegen.py);
  - kernels:     per kernel name, front end / first launch seconds and launch count.
"""
import atexit
import collections
import json
import os
import time

_state = {"on": False, "io_depth": 0}
_acc = collections.defaultdict(float)


def process_age():
    """Seconds since this process started (from /proc; 0 where it cannot be read)."""
    try:
        with open("/proc/self/stat") as f:
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as f:
            up = float(f.read().split()[0])
        return max(up - start_ticks / os.sysconf("SC_CLK_TCK"), 0.0)
    except (OSError, ValueError, IndexError):
        return 0.0


def _wrap(mod, name, acc, key):
    f = getattr(mod, name, None)
    if f is None or getattr(f, "_startup_wrapped", False):
        return

    def wrapped(*a, **k):
        t = time.perf_counter()
        _state["io_depth"] += 1
        try:
            return f(*a, **k)
        finally:
            _state["io_depth"] -= 1
            if _state["io_depth"] == 0:        # a reader calling a wrapped reader counts once
                acc[key] += time.perf_counter() - t

    wrapped._startup_wrapped = True
    setattr(mod, name, wrapped)


def install(path):
    """Wrap Taichi's kernel materialisation and launch, and the file readers/writers; write `path` at exit."""
    if _state["on"]:
        return
    _state["on"] = True
    from taichi.lang import kernel_impl as K

    acc = _acc
    per = collections.defaultdict(lambda: [0.0, 0.0, 0])
    seen = set()
    materialize, launch = K.Kernel.materialize, K.Kernel.launch_kernel

    def mat(self, key=None, args=None, arg_features=None):
        t = time.perf_counter()
        try:
            return materialize(self, key, args, arg_features)
        finally:
            dt = time.perf_counter() - t
            acc["front_end_s"] += dt
            per[self.func.__name__][0] += dt

    def lau(self, t_kernel, *args):
        t = time.perf_counter()
        try:
            return launch(self, t_kernel, *args)
        finally:
            dt = time.perf_counter() - t
            name = self.func.__name__
            if id(t_kernel) not in seen:
                seen.add(id(t_kernel))
                acc["compile_s"] += dt
                per[name][1] += dt
            else:
                acc["launch_s"] += dt
            per[name][2] += 1

    K.Kernel.materialize, K.Kernel.launch_kernel = mat, lau
    import numpy as np
    from PIL import Image

    _wrap(np, "save", acc, "io_s")
    _wrap(np, "load", acc, "io_s")
    _wrap(Image, "open", acc, "io_s")
    _wrap(Image.Image, "save", acc, "io_s")
    try:
        import cv2

        _wrap(cv2, "imdecode", acc, "io_s")
        _wrap(cv2, "imread", acc, "io_s")
        _wrap(cv2, "imwrite", acc, "io_s")
        _wrap(cv2, "imencode", acc, "io_s")     # (images are encoded in memory, then written by Python)
    except ImportError:
        pass
    for modname, names in (("clothlab.fit.loader", ("load_stack",)), ("clothlab.fit.report", ("write_output",))):
        try:
            mod = __import__(modname, fromlist=["_"])
        except ImportError:
            continue
        for n in names:
            _wrap(mod, n, acc, "io_s")

    @atexit.register
    def _write():
        out = {k: round(v, 4) for k, v in acc.items()}
        out["process_s"] = round(process_age(), 4)
        import sys

        cg = sys.modules.get("clothlab.app.taichi_tuning.codegen")
        out["codegen"] = (cg.applied() if cg is not None else None) or "taichi"    # the level it ran at
        out["kernels"] = {k: {"front_end_s": round(v[0], 4), "first_launch_s": round(v[1], 4), "launches": v[2]}
                          for k, v in sorted(per.items(), key=lambda kv: -(kv[1][0] + kv[1][1]))}
        from clothlab.app.offscreen.atomic import atomic_file

        with atomic_file(path) as tmp, open(tmp, "w") as f:
            json.dump(out, f, indent=1)


def note(key, seconds):
    """Add a measured interval (e.g. init_s) to the profile, if one is being taken."""
    if _state["on"]:
        _acc[key] += seconds
