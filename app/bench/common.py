"""Shared benchmark plumbing: timing (medians after warm-up), machine info, atomic output.

Every speed number is the median of >= 5 timed runs taken after at least one
warm-up run (which absorbs Taichi's JIT / Warp's module build), and every ratio
compares numbers from the same process and run.
"""
import json
import os
import platform
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

MIN_RUNS = 5


@dataclass
class Mode:
    """How big a grid to run: 'full' (README numbers), 'quick' (CI, minutes), 'tiny' (tests, seconds)."""
    name: str = "full"

    @property
    def quick(self):
        return self.name in ("quick", "tiny")

    @property
    def tiny(self):
        return self.name == "tiny"

    def pick(self, full, quick, tiny=None):
        if self.name == "tiny":
            return quick if tiny is None else tiny
        return quick if self.name == "quick" else full


@dataclass
class Timing:
    median_s: float
    runs_s: list = field(default_factory=list)

    @property
    def ms(self):
        return 1e3 * self.median_s


def time_runs(fn, runs=MIN_RUNS, warmup=1, sync=None):
    """Call fn() `warmup` times untimed, then `runs` times timed; median wall seconds.

    sync (optional) is called before reading the clock so asynchronous backends
    (Taichi on GPU) are measured to completion.
    """
    return time_interleaved({"fn": fn}, runs, warmup, sync)["fn"]


def time_interleaved(fns, runs=MIN_RUNS, warmup=1, sync=None):
    """time_runs for several callables {name: fn}, run round-robin (A, B, A, B, ...): on a shared machine a
    load spike or a slow stretch then hits each of them alike, so their ratio is measured in the same run.
    -> {name: Timing}."""
    runs = max(int(runs), MIN_RUNS)
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    if sync:
        sync()
    times = {k: [] for k in fns}
    for _ in range(runs):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            if sync:
                sync()
            times[k].append(time.perf_counter() - t0)
    return {k: Timing(statistics.median(v), v) for k, v in times.items()}


def ti_sync():
    import taichi as ti

    ti.sync()


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_avg():
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def machine_info(arch="cpu"):
    import numpy as np
    import taichi as ti

    info = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "cpu_model": cpu_model(),
        "cores": os.cpu_count(),
        "arch": arch,
        "python": platform.python_version(),
        "taichi": ".".join(map(str, ti.__version__)),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "timing": f"median of >= {MIN_RUNS} runs after warm-up",
        # the machine is shared: the load average says how much of its 2 cores others were using
        "load_avg_1min": load_avg(),
    }
    return info


def _atomic_write(path: Path, write):
    """write(tmp) then rename onto path: app/offscreen/atomic.py (umask permissions, stale temporaries swept)."""
    from clothlab.app.offscreen.atomic import atomic_file

    with atomic_file(path) as tmp:
        write(tmp)


def _clean(obj):
    """JSON-safe copy: numpy scalars/arrays to Python, non-finite floats to None."""
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def write_json(path, obj):
    def w(tmp):
        with open(tmp, "w") as f:
            json.dump(_clean(obj), f, indent=2)
            f.write("\n")

    _atomic_write(Path(path), w)


def save_chart(fig, path):
    import matplotlib.pyplot as plt

    fig.tight_layout()

    def w(tmp):
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")

    _atomic_write(Path(path), w)
    plt.close(fig)


def new_figure(ncols=1, nrows=1, size=(6.4, 4.2)):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False)
    return fig, axes


def read_defaults(path):
    """A defaults.json as a dict ({} when missing or unreadable)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}


def merge_defaults(out_dir, part, record):
    """Read-modify-write DIR/defaults.json so `bench sim` and `bench render` can run separately."""
    path = Path(out_dir) / "defaults.json"
    data = read_defaults(path)
    data[part] = record
    write_json(path, data)
    return data


def log(msg):
    print(f"[bench {time.strftime('%H:%M:%S')}] {msg}", flush=True)
