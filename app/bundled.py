"""`bundled_material(name)`: the demo's materials, synthesised and fitted on demand, cached on disk.

Cache: $CLOTHLAB_CACHE (default ~/.cache/clothlab)/materials/<name>_<size>_s<seed>_<method>_v<VERSION>/
  synth/  UBO_<NAME><size>.zip, normal_gt.npy, albedo_gt.npy
  fit/    the `clothlab fit` output folder (what render.material.load_material reads)  <- returned
Nothing large is committed to the repository; a second call returns the cached folder at once.
"""
import fcntl
import os
from pathlib import Path

from app.errors import UserError
from fit.synth import MATERIALS

VERSION = 3  # bump when synth or fit output changes, so stale caches are not reused
DEFAULT_NAME, DEFAULT_SIZE = "wool", 128   # the default look: `clothlab render`, the window and the demo


def cache_root() -> Path:
    return Path(os.environ.get("CLOTHLAB_CACHE") or Path.home() / ".cache" / "clothlab")


def is_cached(name=DEFAULT_NAME, size=DEFAULT_SIZE, seed=0, method="thesis") -> bool:
    """Whether bundled_material(name, size, seed, method) would return at once (no synthesis, no fit)."""
    return (cache_root() / "materials" / f"{name}_{size}_s{seed}_{method}_v{VERSION}" / "fit" / "report.json").is_file()


def default_material() -> Path:
    """The default look's fitted folder: the bundled wool at the demo's size (fitted on first use, then cached)."""
    return bundled_material(DEFAULT_NAME, size=DEFAULT_SIZE)


def bundled_material(name="wool", size=256, seed=0, method="thesis", figures=False) -> Path:
    """-> Path of the fitted folder for a synthetic material (normal.png, albedo.png, ..., report.json)."""
    if name not in MATERIALS:
        raise UserError(f"unknown bundled material {name!r} (choose from {', '.join(MATERIALS)})")
    base = cache_root() / "materials" / f"{name}_{size}_s{seed}_{method}_v{VERSION}"
    out = base / "fit"
    if (out / "report.json").is_file():
        return out
    base.mkdir(parents=True, exist_ok=True)
    with open(base / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)          # concurrent callers wait for one synthesis + fit
        if (out / "report.json").is_file():
            return out
        from app.tiinit import init_taichi, is_initialised
        from fit.loader import load_stack
        from fit.pipeline import FitParams, fit_stack
        from fit.report import write_output
        from fit.synth import write_bonn

        if not is_initialised():
            init_taichi("cpu")
        import numpy as np

        zpath = write_bonn(base / "synth", name, N=size, seed=seed)
        stack, t_load = load_stack(zpath)
        gt = np.load(base / "synth" / "normal_gt.npy")
        res = fit_stack(stack, FitParams(method=method), gt=gt, load_seconds=t_load)
        from app.atomic import atomic_dir

        with atomic_dir(out, owned=True) as d:     # a cached material is complete or absent
            write_output(res, d, figures=figures)
    return out
