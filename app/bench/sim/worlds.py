"""Helpers of the simulator benchmarks around sim.World: one World per (scene, res), configured, timed."""
import time

import numpy as np

from clothlab.app.bench import common as B
from clothlab.app.taichi_tuning.tiinit import current_arch

METHODS = ("gauss-seidel", "jacobi", "xpbd")
PASS_KEY = {"gauss-seidel": "iterations", "jacobi": "iterations", "xpbd": "substeps"}
STRETCH_LIMIT_PCT = 1.0          # the visible threshold of the defaults rule (mean stretch)

_WORLDS = {}


def make_world(scene, res):
    """One World per (scene, res), reused (reset + set_params) across configurations: a new World means
    new Taichi fields and so a fresh JIT of every kernel."""
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.sim.world import World

    key = (scene, res)
    if key not in _WORLDS:
        _WORLDS[key] = World(load_scene(scene, res=res), arch=current_arch())
    return _WORLDS[key]


def configure(world, **params):
    """The scene's own settings (= what `clothlab simulate` runs), with `params` on top; then reset."""
    base = {k: getattr(world.scene.params, k) for k in ("solver", "iterations", "substeps", "rate", "spring_k", "tethers")}
    base.update(params)
    world.set_params(**base)
    world.reset()


def timed_run(world, steps, chunks=5, each_step=None):
    """Advance `steps` steps in >= 5 timed chunks; returns median seconds per step (chunk-wise)."""
    B.ti_sync()
    per = max(1, steps // max(chunks, B.MIN_RUNS))
    times, done = [], 0
    while done < steps:
        n = min(per, steps - done)
        t0 = time.perf_counter()
        if each_step is None:
            world.advance(n)
        else:
            for _ in range(n):
                each_step(world)
                world.step()
        B.ti_sync()
        times.append((time.perf_counter() - t0) / n)
        done += n
    return float(np.median(times))


def warm(world, **params):
    configure(world, **params)
    world.advance(2)

def measure(world, steps, ref_x=None):
    s = timed_run(world, steps)
    m = world.metrics()
    x = world.cloth.x.to_numpy()
    rms = float(np.sqrt(np.mean(np.sum((x - ref_x) ** 2, -1)))) * 1e3 if ref_x is not None and m["finite"] else None
    rate = world.params.rate
    return {"ms_per_step": s * 1e3, "ms_per_sim_s": s * 1e3 * rate, "realtime_factor": 1.0 / (s * rate),
            "stretch_mean_pct": m["stretch_mean_pct"], "stretch_max_pct": m["stretch_max_pct"],
            "rms_dev_mm": rms, "finite": m["finite"], "max_speed": m["max_speed"], "rate": rate}, x

