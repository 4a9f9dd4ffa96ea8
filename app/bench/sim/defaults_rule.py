"""The simulator's defaults rule: its measurement (the settled drape), the rule, the scene sizes, targets."""
from clothlab.app.bench import common as B
from clothlab.app.bench.sim.resolution import scene_res_record
from clothlab.app.bench.sim.worlds import METHODS, PASS_KEY, STRETCH_LIMIT_PCT, configure, make_world, measure, warm


def bench_settled(mode):
    """The solver rule's measurement: mean stretch of the drape after 5 s (the fall is over; at 64²/128² it may
    still slide slowly) per solver and pass count, at each resolution. Levels rise until a method first reaches the threshold (the rule
    only needs the first passing level), so the cost stays bounded."""
    res_list = mode.pick([32, 64, 128], [32, 64], [16])
    levels = mode.pick([1, 2, 3, 4, 6, 8, 16], [1, 2, 3, 4, 6], [1, 3])
    seconds = mode.pick(5.0, 5.0, 0.2)
    out = {"seconds": seconds, "levels": levels, "scene": "drape", "results": {"drape": {}}}
    for res in res_list:
        w = make_world("drape", res)
        steps = int(round(seconds * w.params.rate))
        curves = {}
        for method in METHODS:
            key = PASS_KEY[method]
            warm(w, solver=method)
            pts = []
            for lv in levels:
                configure(w, solver=method, **{key: lv})
                p, _ = measure(w, steps)
                p[key] = lv
                pts.append(p)
                B.log(f"settled drape {res}^2 {method} {key}={lv}: stretch {p['stretch_mean_pct']}% "
                      f"max speed {p['max_speed']} m/s, {p['ms_per_sim_s']:.0f} ms/sim-s")
                if p["finite"] and p["stretch_mean_pct"] is not None and p["stretch_mean_pct"] <= STRETCH_LIMIT_PCT:
                    break
            curves[method] = pts
        out["results"]["drape"][str(res)] = {"curves": curves}
    return out


TIE = 0.10                   # costs within 10 % tie; then fewer constraint passes per step wins


def choose_defaults(acc, reso=None):
    """Rule: for each solver the fewest iterations (gauss-seidel, jacobi) or substeps (xpbd) whose mean
    stretch is <= 1 % in every benchmarked scene and resolution; of those, the one with the lowest summed
    wall time per simulated second; costs within 10 % tie and then the fewer constraint passes per step wins
    (timing noise must not flip the choice)."""
    cells = [rr for r in acc["results"].values() for rr in r.values()]
    cand = []
    for method, key in PASS_KEY.items():
        for lv in acc["levels"]:
            pts = [p for rr in cells for p in rr["curves"][method] if p[key] == lv]
            if pts and all(p["finite"] and p["stretch_mean_pct"] is not None
                           and p["stretch_mean_pct"] <= STRETCH_LIMIT_PCT for p in pts):
                cand.append({"solver": method, key: lv, "passes": lv,
                             "ms_per_sim_s": float(sum(p.get("ms_per_sim_s", 0.0) for p in pts))})
                break
    rec = {"rule": f"cheapest solver setting (fewest iterations / substeps per solver, then lowest wall time; "
                   f"within {TIE * 100:g} % -> fewer passes) with mean stretch <= {STRETCH_LIMIT_PCT} % on "
                   f"{', '.join(acc['results'])} at {', '.join(next(iter(acc['results'].values())))}² "
                   f"after {acc['seconds']} s",
           "candidates": cand}
    if cand:
        best = min(c["ms_per_sim_s"] for c in cand)
        pick = min((c for c in cand if c["ms_per_sim_s"] <= best * (1 + TIE)), key=lambda c: (c["passes"], c["ms_per_sim_s"]))
        rec["solver"] = pick["solver"]
        rec[PASS_KEY[pick["solver"]]] = pick[PASS_KEY[pick["solver"]]]
    else:
        rec["solver"] = None
    if reso and all("pick" in v for v in reso["scenes"].values()):
        # Each scene at the size it needs (sim_resolution.pick_size); quick runs measure but make no pick
        rec.update(scene_res_record(reso))
    return rec


def targets(acc, peer):
    t = {}
    if "ratio_clothlab_over_warp_cpu" in peer and 128 in peer["dims"]:
        r = peer["ratio_clothlab_over_warp_cpu"][peer["dims"].index(128)]
        t["peer_128_clothlab_over_warp_le_0.5"] = {"value": r, "met": r <= 0.5}
    drape = acc["results"].get("drape", {})
    for res, need in (("64", 10.0), ("128", 1.0)):
        if res in drape:
            p = drape[res]["default"]
            t[f"drape_{res}_realtime_ge_{need:g}x"] = {"value": p["realtime_factor"], "met": p["realtime_factor"] >= need}
            t[f"drape_{res}_stretch_mean_le_1pct"] = {"value": p["stretch_mean_pct"],
                                                       "met": p["stretch_mean_pct"] is not None and p["stretch_mean_pct"] <= 1.0}
    return t

