"""Simulator benchmark 6: tethers (sim/tethers.py) — stretch and time to rest against resolution with and without
them (hang scene, default solver), and their cost: ms per step with tethers off / on, interleaved in one process."""
from clothlab.app.bench import common as B
from clothlab.app.bench.sim.worlds import STRETCH_LIMIT_PCT, configure, make_world, warm

REST_SPEED = 0.05            # m/s: "at rest" = no particle faster than this


def settle_curve(world, seconds, every=10):
    """Advance `seconds` from the start, sampling metrics every `every` steps -> (times, mean stretch %, max speed)."""
    steps = int(round(seconds * world.params.rate))
    ts, st, sp = [], [], []
    done = 0
    while done < steps:
        n = min(every, steps - done)
        world.advance(n)
        done += n
        m = world.metrics()
        ts.append(world.time)
        st.append(m["stretch_mean_pct"] if m["finite"] else None)
        sp.append(m["max_speed"] if m["finite"] else None)
    return ts, st, sp


def time_to_rest(ts, sp, limit=REST_SPEED):
    """The first sample time after which every sample stays at or below `limit`; None if the last one is above."""
    rest = None
    for t, v in zip(ts, sp):
        if v is None or v > limit:
            rest = None
        elif rest is None:
            rest = t
    return rest


def bench_tethers(mode):
    res_list = mode.pick([32, 64, 128, 256], [32, 64, 128], [16])
    seconds = mode.pick(8.0, 5.0, 0.2)
    out = {"scene": "hang", "seconds": seconds, "res": res_list, "rest_speed_m_s": REST_SPEED,
           "stretch_limit_pct": STRETCH_LIMIT_PCT, "curves": {}, "final": {}}
    for on in (False, True):
        key = "on" if on else "off"
        out["curves"][key], out["final"][key] = {}, {}
        for res in res_list:
            w = make_world("hang", res)
            configure(w, tethers=on)
            ts, st, sp = settle_curve(w, seconds)
            rest = time_to_rest(ts, sp)
            out["curves"][key][str(res)] = {"t": ts, "stretch_mean_pct": st, "max_speed": sp}
            out["final"][key][str(res)] = {"stretch_mean_pct": st[-1], "max_speed": sp[-1], "time_to_rest_s": rest}
            B.log(f"tethers {key} hang {res}^2: stretch {st[-1]} %, max speed {sp[-1]} m/s after {seconds} s, "
                  f"at rest from {rest} s")
    out["cost"] = bench_tether_cost(mode)
    return out


def bench_tether_cost(mode):
    """ms per step of the default solver with tethers off and on, hang scene (pinned: the tethers act), timed
    interleaved (off, on, off, on, ...) in one process on one World (both plans stay compiled; switching costs
    one parameter upload, well under 0.1 % of a run); medians."""
    res_list = mode.pick([64, 128], [64, 128], [16])
    steps = mode.pick(50, 20, 3)
    out = {"res": res_list, "steps_per_run": steps, "ms_per_step_off": [], "ms_per_step_on": []}
    for res in res_list:
        w = make_world("hang", res)
        for on in (False, True):
            warm(w, tethers=on)

        def run(on, w=w):
            w.set_params(tethers=on)
            w.advance(steps)
        t = B.time_interleaved({"off": lambda: run(False), "on": lambda: run(True)},
                               runs=mode.pick(11, 7, 5), sync=B.ti_sync)
        out["ms_per_step_off"].append(t["off"].median_s * 1e3 / steps)
        out["ms_per_step_on"].append(t["on"].median_s * 1e3 / steps)
        B.log(f"tether cost hang {res}^2: off {out['ms_per_step_off'][-1]:.3f}, on {out['ms_per_step_on'][-1]:.3f} ms/step")
    out["ratio_on_over_off"] = [a / b for a, b in zip(out["ms_per_step_on"], out["ms_per_step_off"])]
    return out


def chart_tethers(tt, path):
    fig, axes = B.new_figure(2, 1, size=(5.0, 4.0))
    a, b = axes[0, 0], axes[0, 1]
    for key, style in (("off", "o--"), ("on", "o-")):
        f = tt["final"][key]
        res = [int(r) for r in f]
        a.plot(res, [max(f[str(r)]["stretch_mean_pct"] or 0.0, 1e-4) for r in res], style,
               label=f"tethers {key}")
        rest = [f[str(r)]["time_to_rest_s"] for r in res]
        b.plot(res, [tt["seconds"] * 1.05 if v is None else v for v in rest], style, label=f"tethers {key}")
        for r, v in zip(res, rest):
            if v is None:
                b.annotate("never", (r, tt["seconds"] * 1.05), fontsize=7, ha="center", va="bottom")
    a.axhline(tt["stretch_limit_pct"], color="grey", ls="--", lw=0.8)
    for ax in (a, b):
        ax.set_xscale("log", base=2)
        ax.set_xticks(res, [f"{r}²" for r in res])
        ax.set_xlabel("cloth grid (hang, default solver)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    a.set_yscale("log")
    a.set_ylabel(f"mean stretch % after {tt['seconds']:g} s")
    b.set_ylabel(f"time to rest (max speed <= {tt['rest_speed_m_s']:g} m/s), s")
    b.set_ylim(0, tt["seconds"] * 1.2)
    B.save_chart(fig, path)


def tether_targets(tt):
    t = {}
    c = tt["cost"]
    for res, r in zip(c["res"], c["ratio_on_over_off"]):
        t[f"tethers_on_{res}_le_1.25x_off"] = {"value": r, "met": r <= 1.25}
    for res, f in tt["final"]["on"].items():
        ok = f["stretch_mean_pct"] is not None and f["stretch_mean_pct"] <= STRETCH_LIMIT_PCT \
            and f["max_speed"] is not None and f["max_speed"] <= REST_SPEED
        t[f"hang_{res}_tethers_rest_unstretched"] = {"value": f["max_speed"], "met": bool(ok)}
    return t


def summary_rows(tt):
    """Markdown rows for the summary: stretch and time to rest per resolution, off / on."""
    rows = ["| hang | mean stretch % (off) | at rest from s (off) | mean stretch % (on) | at rest from s (on) |",
            "|---|---|---|---|---|"]
    for r in tt["final"]["off"]:
        off, on = tt["final"]["off"][r], tt["final"]["on"][r]

        def f(v, nd=2):
            return "never" if v is None else f"{v:.{nd}f}"
        rows.append(f"| {r}² | {f(off['stretch_mean_pct'])} | {f(off['time_to_rest_s'], 1)} | "
                    f"{f(on['stretch_mean_pct'])} | {f(on['time_to_rest_s'], 1)} |")
    return rows

