"""Simulator benchmark 5: the cloth resolution per scene (shape against the finest mesh, cost per step)."""
import numpy as np

from app.bench import common as B
from app.bench.sim_worlds import configure, make_world, timed_run, warm

REALTIME_NEED = 10.0         # the resolution rule: default solver at >= 10x real time on this machine
RES_LIMIT = 0.01             # RMS shape deviation <= 1 % of the cloth's size counts as "looks the same"


def resample(x_fine, n):
    """Bilinear sample of an (nf, nf, 3) grid at the uv of an n x n grid (u = i/(n-1))."""
    nf = x_fine.shape[0]
    t = np.linspace(0.0, nf - 1.0, n)
    i0 = np.minimum(np.floor(t).astype(int), nf - 2)
    f = (t - i0)[:, None, None]
    rows = x_fine[i0] * (1 - f) + x_fine[i0 + 1] * f                    # (n, nf, 3)
    g = (t - i0)[None, :, None]
    return rows[:, i0] * (1 - g) + rows[:, i0 + 1] * g


RES_SOLVER = {"solver": "xpbd", "substeps": 16}   # converged (hang 128²: 0.004 % stretch): only the mesh differs


def bench_resolution(mode):
    """Per scene: the settled shape at 32², 64², 128² with a converged solve, compared with the finest at the
    same uv. With the default solver the comparison would measure its stretch (which grows with resolution),
    not what the mesh can represent."""
    from app.scene_file import load_scene

    scenes = mode.pick(["drape", "hang", "wind", "terrain", "tear"], ["drape", "hang"], ["hang"])
    res_list = mode.pick([32, 64, 128], [32, 64, 128], [16])
    seconds = mode.pick(3.0, 1.0, 0.1)
    out = {"seconds": seconds, "res": res_list, "limit_rel": RES_LIMIT, "solver": RES_SOLVER, "scenes": {}}
    for scene in scenes:
        size = max(load_scene(scene).cloth.size)
        shapes, cost = {}, {}
        for res in res_list:
            w = make_world(scene, res)
            warm(w, **RES_SOLVER)
            configure(w, **RES_SOLVER)
            w.advance(int(round(seconds * w.params.rate)))
            shapes[res] = w.cloth.x.to_numpy()
            configure(w)                           # and what the scene's own default costs at this size
            cost[res] = timed_run(w, mode.pick(50, 20, 5)) * 1e3
        finest = res_list[-1]
        dev = {r: float(np.sqrt(np.mean(np.sum((shapes[r] - resample(shapes[finest], r)) ** 2, -1))))
               for r in res_list}
        # Per scene: the largest resolution at which its default solver still runs >= REALTIME_NEED x real time
        # (each scene gets its own; sim_defaults.two_run_clause). Shape error cannot choose: the folds of
        # drape/wind/terrain/tear bifurcate, so no coarser mesh comes within RES_LIMIT of the finest (dev shows it).
        rate = load_scene(scene).params.rate
        fast = [r for r in res_list if 1000.0 / (cost[r] * rate) >= REALTIME_NEED]
        chosen = max(fast) if fast else res_list[0]
        out["scenes"][scene] = {"rms_dev_vs_finest_m": dev, "default_ms_per_step": cost, "cloth_size_m": size,
                                "chosen": chosen, "current": load_scene(scene).cloth.nx}
        B.log(f"resolution {scene}: " + ", ".join(f"{r}² {dev[r] * 1e3:.1f} mm" for r in res_list) + f" -> {chosen}²")
    return out

