"""`bundled_material(name)`: the demo's materials, synthesised and fitted on demand, cached on disk.

Cache: $CLOTHLAB_CACHE (default ~/.cache/clothlab)/materials/<name>_<size>_s<seed>_<method>_v<VERSION>/
  synth/  UBO_<NAME><size>.zip, normal_gt.npy, albedo_gt.npy
  fit/    the `clothlab fit` output folder (what render.material.load_material reads)  <- returned
Nothing large is committed to the repository; a second call returns the cached folder at once.

A cache heals: an entry is used only when render.material.load_material reads it; a damaged one (a cut or
changed file, a missing map) is reported in one line (app.scene.cache_dirs.note), removed and fitted again. A cache place that
cannot be written falls back to a temporary folder for the run, with one line (app/scene/cache_dirs.py).
"""
import fcntl
import os
import shutil
from pathlib import Path

from clothlab.app.errors import UserError
from clothlab.fit.synth import MATERIALS

VERSION = 3  # bump when synth or fit output changes, so stale caches are not reused
DEFAULT_NAME, DEFAULT_SIZE = "wool", 128   # the default look: `clothlab render`, the window and the demo
_checked = set()                            # entries read whole by this process


def cache_root() -> Path:
    return Path(os.environ.get("CLOTHLAB_CACHE") or Path.home() / ".cache" / "clothlab")


def writable_root() -> Path:
    """cache_root(), or a temporary folder for this run where it cannot be written (one line on stderr)."""
    from clothlab.app.scene.cache_dirs import usable

    return usable(cache_root(), "the material cache (CLOTHLAB_CACHE)", "cache")


def _key(name, size, seed, method):
    return Path("materials") / f"{name}_{size}_s{seed}_{method}_v{VERSION}"


def damage(out: Path):
    """None if `out` is a complete fitted folder (report.json and maps as load_material reads them), else why."""
    from clothlab.render.errors import RenderError
    from clothlab.render.material import load_material

    if not (out / "report.json").is_file():
        return "no report.json"
    try:
        load_material(out)
    except (RenderError, OSError, ValueError) as e:
        return str(e)
    return None


def _valid(out: Path, heal: bool) -> bool:
    """Is `out` a usable entry? A damaged one is reported and (heal) removed, to be fitted again."""
    if out in _checked:
        return True
    if not out.exists():
        return False
    why = damage(out)
    if why is None:
        _checked.add(out)
        return True
    if heal:
        from clothlab.app.scene.cache_dirs import note

        note(f"cached material {out} is damaged ({why}); fitting it again")
        if out.is_symlink() or not out.is_dir():     # (the cache's own folder: clothlab wrote it)
            out.unlink(missing_ok=True)
        else:
            shutil.rmtree(out, ignore_errors=True)
    return False


def _cached(key, heal=False):
    """The usable entry for `key` in the cache (or in this run's temporary cache), else None."""
    from clothlab.app.scene.cache_dirs import chosen

    for root in dict.fromkeys((cache_root(), chosen(cache_root(), "cache"))):
        if root is not None and _valid(root / key / "fit", heal):
            return root / key / "fit"
    return None


def is_cached(name=DEFAULT_NAME, size=DEFAULT_SIZE, seed=0, method="thesis") -> bool:
    """Whether bundled_material(name, size, seed, method) would return at once (no synthesis, no fit)."""
    return _cached(_key(name, size, seed, method)) is not None


def default_material() -> Path:
    """The default look's fitted folder: the bundled wool at the demo's size (fitted on first use, then cached)."""
    return bundled_material(DEFAULT_NAME, size=DEFAULT_SIZE)


def bundled_material(name="wool", size=256, seed=0, method="thesis", figures=False) -> Path:
    """-> Path of the fitted folder for a synthetic material (normal.png, albedo.png, ..., report.json)."""
    if name not in MATERIALS:
        raise UserError(f"unknown bundled material {name!r} (choose from {', '.join(MATERIALS)})")
    key = _key(name, size, seed, method)
    found = _cached(key, heal=True)
    if found is not None:
        return found
    base = writable_root() / key
    out = base / "fit"
    base.mkdir(parents=True, exist_ok=True)
    with open(base / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)          # concurrent callers wait for one synthesis + fit
        if _valid(out, heal=True):
            return out
        from clothlab.app.taichi_tuning.tiinit import init_taichi, is_initialised
        from clothlab.fit.loader import load_stack
        from clothlab.fit.pipeline import FitParams, fit_stack
        from clothlab.fit.report import write_output
        from clothlab.fit.synth import write_bonn

        if not is_initialised():
            init_taichi("cpu")
        import numpy as np

        zpath = write_bonn(base / "synth", name, N=size, seed=seed)
        stack, t_load = load_stack(zpath)
        gt = np.load(base / "synth" / "normal_gt.npy")
        res = fit_stack(stack, FitParams(method=method), gt=gt, load_seconds=t_load)
        from clothlab.app.offscreen.atomic import atomic_dir

        with atomic_dir(out, owned=True) as d:     # a cached material is complete or absent
            write_output(res, d, figures=figures)
        why = damage(out)
        if why is not None:
            raise UserError(f"the material cache {out}: the fitted folder just written cannot be read ({why})")
        _checked.add(out)
    return out
