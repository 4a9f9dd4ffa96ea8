"""Simulator benchmark 7: where each solver fails — against resolution (32²-256²) and stiffness (constraint passes
per step: iterations for gauss-seidel / jacobi, substeps for xpbd), with and without tethers, defaults marked.

Each cell runs the hang scene from its start for a few seconds and is classed by its end state:
  explodes  non-finite, a particle > 10 m from the pins, or faster than 1000 m/s
  jitters   still faster than 0.05 m/s at the end (it never settles)
  stretches mean stretch above 1 %
  ok        at rest and stretched by at most 1 %
"""
import numpy as np

from clothlab.app.bench import common as B
from clothlab.app.bench.sim.stability import MAX_SPEED
from clothlab.app.bench.sim.tethers import REST_SPEED
from clothlab.app.bench.sim.worlds import METHODS, PASS_KEY, STRETCH_LIMIT_PCT, configure, make_world, warm

CLASSES = ("ok", "stretches", "jitters", "explodes")


def classify(world, seconds):
    steps = int(round(seconds * world.params.rate))
    centre = world.cloth.x.to_numpy().reshape(-1, 3)[np.asarray(world.pins, np.int64)].mean(0) \
        if world.pins else np.zeros(3)
    done = 0
    while done < steps:
        n = min(50, steps - done)
        world.advance(n)
        done += n
        x = world.cloth.x.to_numpy()
        if not np.isfinite(x).all() or np.abs(x - centre).max() > 10.0:
            return "explodes", None, None
    m = world.metrics()
    if m["max_speed"] is None or m["max_speed"] > MAX_SPEED:
        return "explodes", m["stretch_mean_pct"], m["max_speed"]
    if m["max_speed"] > REST_SPEED:
        return "jitters", m["stretch_mean_pct"], m["max_speed"]
    if m["stretch_mean_pct"] > STRETCH_LIMIT_PCT:
        return "stretches", m["stretch_mean_pct"], m["max_speed"]
    return "ok", m["stretch_mean_pct"], m["max_speed"]


def bench_failure_map(mode):
    from clothlab.sim.params import SimParams

    d = SimParams()
    res_list = mode.pick([32, 64, 128, 256], [32, 64], [16])
    passes = mode.pick([1, 2, 3, 4, 8], [1, 3], [1])
    seconds = mode.pick(3.0, 2.0, 0.1)
    out = {"scene": "hang", "seconds": seconds, "res": res_list, "passes": passes, "classes": list(CLASSES),
           "default": {"solver": d.solver, "passes": getattr(d, PASS_KEY[d.solver]), "tethers": d.tethers},
           "cells": {}}
    methods = mode.pick(METHODS, METHODS, (d.solver,))      # tiny (the contract test): the default solver only
    for method in methods:
        key = PASS_KEY[method]
        out["cells"][method] = {}
        for on in (False, True):
            grid = []
            for lv in passes:
                row = []
                for res in res_list:
                    w = make_world("hang", res)
                    if not grid and not row:
                        warm(w, solver=method)
                    configure(w, solver=method, tethers=on, **{key: lv})
                    cls, st, sp = classify(w, seconds)
                    row.append({"class": cls, "stretch_mean_pct": st, "max_speed": sp})
                grid.append(row)
                B.log(f"failure map {method} {key}={lv} tethers {'on' if on else 'off'}: "
                      + " ".join(c["class"][0] for c in row))
            out["cells"][method]["on" if on else "off"] = grid
    return out


COLOURS = {"ok": "C2", "stretches": "C1", "jitters": "C4", "explodes": "C3"}
MARKERS = {"ok": "o", "stretches": "s", "jitters": "^", "explodes": "x"}


def chart_failure_map(fm, path):
    methods = list(fm["cells"])
    fig, axes = B.new_figure(2, len(methods), size=(4.0, 3.0))
    dflt = fm["default"]
    for r, method in enumerate(methods):
        for c, key in enumerate(("off", "on")):
            a = axes[r, c]
            for i, lv in enumerate(fm["passes"]):
                for j, res in enumerate(fm["res"]):
                    cls = fm["cells"][method][key][i][j]["class"]
                    a.plot(res, lv, MARKERS[cls], color=COLOURS[cls], ms=8)
            if method == dflt["solver"] and (key == "on") == bool(dflt["tethers"]):
                a.plot(fm["res"], [dflt["passes"]] * len(fm["res"]), "*", color="k", ms=14, mfc="none",
                       label="default")
                a.legend(fontsize=7, loc="upper left")
            a.set_xscale("log", base=2)
            a.set_xticks(fm["res"], [f"{x}²" for x in fm["res"]])
            a.set_yscale("log", base=2)
            a.set_yticks(fm["passes"], [str(p) for p in fm["passes"]])
            a.set_xlabel("cloth grid (hang)")
            a.set_ylabel(f"{PASS_KEY[method]} per step")
            a.set_title(f"{method}, tethers {key}", fontsize=9)
    handles = [a.plot([], [], MARKERS[k], color=COLOURS[k], label=k)[0] for k in CLASSES]
    fig.legend(handles=handles, loc="lower center", ncol=len(CLASSES), fontsize=8)
    B.save_chart(fig, path)
