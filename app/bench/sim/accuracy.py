"""Simulator benchmark 2: speed against accuracy per solver and pass count (reference: a converged xpbd)."""
from clothlab.app.bench import common as B
from clothlab.app.bench.sim.stability import explicit_bound_dt
from clothlab.app.bench.sim.worlds import METHODS, STRETCH_LIMIT_PCT, configure, make_world, measure, warm


def bench_accuracy(mode):
    from clothlab.sim.params import SimParams

    d = SimParams()
    scenes = mode.pick(["drape", "hang"], ["drape", "hang"], ["hang"])
    resolutions = mode.pick([64, 128], [64], [16])
    levels = mode.pick([1, 2, 3, 4, 6, 8, 16, 32, 64], [1, 2, 3, 4, 8, 16], [1, 4])
    seconds = mode.pick(1.0, 1.0, 0.1)
    ref_sub = mode.pick(128, 32, 8)
    out = {"seconds": seconds, "levels": levels, "reference": {"solver": "xpbd", "substeps": ref_sub},
           "default": {"solver": d.solver, "iterations": d.iterations, "substeps": d.substeps, "rate": d.rate},
           "results": {}}
    steps = int(round(seconds * d.rate))
    for scene in scenes:
        for res in resolutions:
            w = make_world(scene, res)
            warm(w, solver="xpbd", substeps=ref_sub)
            configure(w, solver="xpbd", substeps=ref_sub)
            ref, ref_x = measure(w, steps)
            r = {"reference": ref, "curves": {}}
            for method in METHODS:
                key = "substeps" if method == "xpbd" else "iterations"
                warm(w, solver=method)
                pts = []
                for lv in levels:
                    configure(w, solver=method, **{key: lv})
                    p, _ = measure(w, steps, ref_x)
                    p[key] = lv
                    pts.append(p)
                    B.log(f"accuracy {scene} {res}^2 {method} {key}={lv}: {p['ms_per_sim_s']:.0f} ms/sim-s, "
                          f"stretch {p['stretch_mean_pct']}% rms {p['rms_dev_mm']} mm")
                r["curves"][method] = pts
            r["curves"]["explicit"] = [_explicit_point(w, steps, ref_x, seconds)]
            configure(w)   # the code's defaults
            p, _ = measure(w, steps, ref_x)
            r["default"] = p
            out["results"].setdefault(scene, {})[str(res)] = r
    return out


def _explicit_point(w, steps, ref_x, seconds):
    """Explicit Euler at its largest stable dt: try fractions of the analytic bound, keep the first stable."""
    from clothlab.sim.params import SimParams

    d = SimParams()
    m = d.mass / (w.cloth.nx * w.cloth.ny)
    bound = explicit_bound_dt(d.spring_k, m)
    warm(w, solver="explicit", rate=1.0 / (0.5 * bound))
    for frac in (1.0, 0.9, 0.75, 0.5, 0.25):
        rate = 1.0 / (frac * bound)
        configure(w, solver="explicit", rate=rate)
        p, _ = measure(w, int(round(seconds * rate)), ref_x)
        ok = p["finite"] and p["stretch_max_pct"] is not None and p["stretch_max_pct"] < 100.0
        if ok:
            p.update(dt=1.0 / rate, bound_dt=bound, fraction_of_bound=frac, spring_k=d.spring_k)
            B.log(f"accuracy explicit dt={1 / rate:.2e} ({frac} x bound): {p['ms_per_sim_s']:.0f} ms/sim-s")
            return p
    return {"dt": None, "bound_dt": bound, "note": "unstable down to 0.25 x bound"}


def chart_accuracy(acc, out_dir):
    paths = []
    colours = {"gauss-seidel": "C0", "jacobi": "C1", "xpbd": "C2", "explicit": "C3"}
    for scene, by_res in acc["results"].items():
        fig, axes = B.new_figure(3, len(by_res), size=(4.6, 3.6))
        for row, (res, r) in enumerate(by_res.items()):
            for col, (key, label) in enumerate([("stretch_mean_pct", "mean stretch %"),
                                                ("stretch_max_pct", "max stretch %"),
                                                ("rms_dev_mm", "RMS deviation from reference, mm")]):
                a = axes[row, col]
                for method, pts in r["curves"].items():
                    xs = [p.get("ms_per_sim_s") for p in pts if p.get(key) is not None]
                    ys = [p.get(key) for p in pts if p.get(key) is not None]
                    if not xs:
                        continue
                    a.plot(xs, ys, "o-" if len(xs) > 1 else "s", color=colours[method], label=method, ms=4)
                    for p in pts:
                        lv = p.get("iterations", p.get("substeps"))
                        if lv is not None and p.get(key) is not None and method != "explicit":
                            a.annotate(str(lv), (p["ms_per_sim_s"], p[key]), fontsize=6, alpha=0.7)
                dp = r["default"]
                if dp.get(key) is not None:
                    a.plot([dp["ms_per_sim_s"]], [dp[key]], "*", color="k", ms=12, label="default")
                if key == "stretch_mean_pct":
                    a.axhline(STRETCH_LIMIT_PCT, color="grey", ls="--", lw=0.8)
                a.axvline(1000.0, color="grey", ls=":", lw=0.8)   # real time: 1000 ms per simulated second
                a.set_xscale("log")
                a.set_yscale("log")
                a.set_xlabel("wall ms per simulated second")
                a.set_ylabel(label)
                a.set_title(f"{scene} {res}²")
                a.grid(True, which="both", alpha=0.3)
                if row == 0 and col == 0:
                    a.legend(fontsize=7)
        path = out_dir / f"sim_speed_accuracy_{scene}.png"
        B.save_chart(fig, path)
        paths.append(path.name)
    return paths

