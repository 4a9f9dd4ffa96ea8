"""Simulator benchmark 4: ms per step against particles (default solver)."""
import numpy as np

from clothlab.app.bench import common as B
from clothlab.app.bench.sim.worlds import configure, make_world, timed_run, warm


def bench_scaling(mode):
    res_list = mode.pick([32, 64, 128, 192, 256], [32, 64, 128], [16])
    scene = mode.pick("drape", "drape", "hang")       # tiny: reuse the accuracy run's world (no extra JIT)
    steps = mode.pick(100, 50, 10)
    ms, ppl = [], []
    for res in res_list:
        w = make_world(scene, res)
        warm(w)
        configure(w)
        ms.append(timed_run(w, steps) * 1e3)
        ppl.append(res * res)
        B.log(f"scaling {res}^2: {ms[-1]:.2f} ms/step")
    return {"scene": scene, "res": res_list, "particles": ppl, "ms_per_step": ms,
            "us_per_particle_step": [1e3 * t / n for t, n in zip(ms, ppl)]}


def chart_scaling(sc, path):
    fig, ax = B.new_figure()
    a = ax[0, 0]
    a.plot(sc["particles"], sc["ms_per_step"], "o-", label="default solver, drape")
    p = np.array(sc["particles"], float)
    a.plot(p, sc["ms_per_step"][-1] * p / p[-1], "k--", lw=0.8, label="linear in particles")
    a.axhline(10.0, color="grey", ls=":", lw=0.8, label="real time at 100 Hz (10 ms)")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("particles")
    a.set_ylabel("ms per step")
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=8)
    B.save_chart(fig, path)

