"""Simulator benchmarks: peers side by side, speed vs accuracy, stability maps, scaling (issue 6, sim)."""
from app.tiinit import current_arch
import time
from pathlib import Path

import numpy as np

from app.bench import common as B
from app.bench import peer_cloth

METHODS = ("gauss-seidel", "jacobi", "xpbd")
STRETCH_LIMIT_PCT = 1.0          # the visible threshold of the defaults rule (mean stretch)


# ---------------------------------------------------------------------------------------------------------
# 1. peer comparison (Warp's benchmark_cloth)
# ---------------------------------------------------------------------------------------------------------
def _time_interleaved(cloths, frames):
    """ms per frame of each peer, frames interleaved round-robin (clothlab, numpy, warp, clothlab, ...) so a
    load spike from other processes on the shared machine hits every peer alike; median over frames."""
    for c in cloths.values():
        c.frame()                     # warm-up: JIT / module build, caches
        c.reset()
    ts = {k: [] for k in cloths}
    last = {}
    for _ in range(frames):
        for k, c in cloths.items():
            t0 = time.perf_counter()
            last[k] = c.frame()       # every peer ends a frame with host numpy positions
            ts[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) * 1e3 for k, v in ts.items()}, last


def bench_peer(mode):
    dims = mode.pick([32, 64, 128], [32, 64, 128], [8, 16])
    frames = mode.pick(peer_cloth.FRAMES, 30, 6)
    # our kernel as a user gets it (it plans its mode at the first frame: serial or parallel, whichever is faster
    # here and now), and in both fixed modes for the chart
    peers = {"clothlab": peer_cloth.TaichiCloth,
             "clothlab_serial": lambda d: peer_cloth.TaichiCloth(d, serial=True),
             "clothlab_parallel": lambda d: peer_cloth.TaichiCloth(d, serial=False),
             "numpy": peer_cloth.NumpyCloth}
    warp_note = None
    try:
        from app.bench.peer_warp import WarpCloth
        peers["warp_cpu"] = WarpCloth
    except ImportError as e:
        warp_note = f"warp-lang not importable ({e}); install with pip install -e .[peers]"
    ms = {k: [] for k in peers}
    diff, picked = [], []
    for dim in dims:
        cloths = {name: make(dim) for name, make in peers.items()}
        m, finals = _time_interleaved(cloths, frames)
        c = cloths["clothlab"]
        picked.append({"mode": "serial" if c.serial else "parallel", "plan_ms_per_frame": c.plan_ms})
        for name in ms:
            ms[name].append(m[name])
        B.log(f"peer {dim}^2: " + ", ".join(f"{k} {m[k]:.2f} ms/frame" for k in ms))
        ref = finals["clothlab"]
        diff.append({k: float(np.abs(v - ref).max()) for k, v in finals.items() if k != "clothlab"})
    out = {"dims": dims, "ms_per_frame": ms, "frames": frames, "substeps": peer_cloth.SUBSTEPS,
           "springs": [peer_cloth.spring_count(d) for d in dims],
           "setup": "Warp benchmark_cloth: spacing 0.1, mass 0.1, 2 corners pinned, 12-link stencil, k=1000, kd=10, "
                    "semi-implicit Euler, 16 substeps per 1/60 s frame; time per frame incl. positions to host; "
                    "peers interleaved frame by frame, median over frames",
           "implementation": "clothlab = app/bench/peer_cloth.py TaichiCloth: gather of 12 springs per particle, "
                             "8 particles per thread in AVX lanes nb columns apart, no atomics; it times its two "
                             "modes at the first frame (serial: one thread, one launch per frame; parallel: all "
                             "cores, one launch per substep) and keeps the faster; both modes are also timed alone",
           "clothlab_mode": picked,
           "max_abs_diff_vs_clothlab_m": diff}
    if "warp_cpu" in ms:
        out["ratio_clothlab_over_warp_cpu"] = [a / b for a, b in zip(ms["clothlab"], ms["warp_cpu"])]
    else:
        out["warp_note"] = warp_note
    out["ratio_numpy_over_clothlab"] = [a / b for a, b in zip(ms["numpy"], ms["clothlab"])]
    return out


def chart_peer(peer, path):
    fig, ax = B.new_figure()
    a = ax[0, 0]
    for name, vals in peer["ms_per_frame"].items():
        mode = name.startswith("clothlab_")           # the two modes behind "clothlab": thin, dashed
        a.plot(peer["dims"], vals, "--" if mode else "o-", lw=0.8 if mode else 1.5, label=name)
    a.set_xscale("log", base=2)
    a.set_yscale("log")
    a.set_xticks(peer["dims"], [f"{d}²" for d in peer["dims"]])
    a.set_xlabel("cloth grid")
    a.set_ylabel("ms per frame (16 substeps)")
    a.set_title("Warp benchmark_cloth set-up, CPU")
    a.grid(True, which="both", alpha=0.3)
    a.legend()
    B.save_chart(fig, path)


# ---------------------------------------------------------------------------------------------------------
# helpers around sim.World
# ---------------------------------------------------------------------------------------------------------
_WORLDS = {}


def make_world(scene, res):
    """One World per (scene, res), reused (reset + set_params) across configurations: a new World means
    new Taichi fields and so a fresh JIT of every kernel."""
    from app.scene_file import load_scene
    from sim.world import World

    key = (scene, res)
    if key not in _WORLDS:
        _WORLDS[key] = World(load_scene(scene, res=res), arch=current_arch())
    return _WORLDS[key]


def configure(world, **params):
    """The scene's own settings (= what `clothlab simulate` runs), with `params` on top; then reset."""
    base = {k: getattr(world.scene.params, k) for k in ("solver", "iterations", "substeps", "rate", "spring_k")}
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


def k_eff(k):
    """Largest in-plane eigenvalue of the 12-link stencil's stiffness (per particle), for springs of
    stiffness k at rest: omega_max^2 = k_eff / m, explicit Euler is stable for dt < 2 sqrt(m / k_eff)."""
    q = np.linspace(-np.pi, np.pi, 513)
    qx, qy = np.meshgrid(q, q, indexing="ij")
    D = np.zeros(qx.shape + (2, 2))
    for a, b in [(1, 0), (0, 1), (1, 1), (1, -1), (2, 0), (0, 2)]:
        d = np.array([a, b], float) / np.hypot(a, b)
        D += (2.0 * k * (1.0 - np.cos(qx * a + qy * b)))[..., None, None] * np.outer(d, d)
    return float(np.linalg.eigvalsh(D).max())


def explicit_bound_dt(k, m):
    return 2.0 * np.sqrt(m / k_eff(k))


# ---------------------------------------------------------------------------------------------------------
# 2. speed vs accuracy
# ---------------------------------------------------------------------------------------------------------
def _measure(world, steps, ref_x=None):
    s = timed_run(world, steps)
    m = world.metrics()
    x = world.cloth.x.to_numpy()
    rms = float(np.sqrt(np.mean(np.sum((x - ref_x) ** 2, -1)))) * 1e3 if ref_x is not None and m["finite"] else None
    rate = world.params.rate
    return {"ms_per_step": s * 1e3, "ms_per_sim_s": s * 1e3 * rate, "realtime_factor": 1.0 / (s * rate),
            "stretch_mean_pct": m["stretch_mean_pct"], "stretch_max_pct": m["stretch_max_pct"],
            "rms_dev_mm": rms, "finite": m["finite"], "max_speed": m["max_speed"], "rate": rate}, x


def bench_accuracy(mode):
    from sim.params import SimParams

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
            ref, ref_x = _measure(w, steps)
            r = {"reference": ref, "curves": {}}
            for method in METHODS:
                key = "substeps" if method == "xpbd" else "iterations"
                warm(w, solver=method)
                pts = []
                for lv in levels:
                    configure(w, solver=method, **{key: lv})
                    p, _ = _measure(w, steps, ref_x)
                    p[key] = lv
                    pts.append(p)
                    B.log(f"accuracy {scene} {res}^2 {method} {key}={lv}: {p['ms_per_sim_s']:.0f} ms/sim-s, "
                          f"stretch {p['stretch_mean_pct']}% rms {p['rms_dev_mm']} mm")
                r["curves"][method] = pts
            r["curves"]["explicit"] = [_explicit_point(w, steps, ref_x, seconds)]
            configure(w)   # the code's defaults
            p, _ = _measure(w, steps, ref_x)
            r["default"] = p
            out["results"].setdefault(scene, {})[str(res)] = r
    return out


def _explicit_point(w, steps, ref_x, seconds):
    """Explicit Euler at its largest stable dt: try fractions of the analytic bound, keep the first stable."""
    from sim.params import SimParams

    d = SimParams()
    m = d.mass / (w.cloth.nx * w.cloth.ny)
    bound = explicit_bound_dt(d.spring_k, m)
    warm(w, solver="explicit", rate=1.0 / (0.5 * bound))
    for frac in (1.0, 0.9, 0.75, 0.5, 0.25):
        rate = 1.0 / (frac * bound)
        configure(w, solver="explicit", rate=rate)
        p, _ = _measure(w, int(round(seconds * rate)), ref_x)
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


# ---------------------------------------------------------------------------------------------------------
# 3. stability map with a fast drag
# ---------------------------------------------------------------------------------------------------------
def _drag(world, ids, start, t_hold):
    """Move the pinned corners sideways at up to ~6 m/s (0.5 m amplitude, 2 Hz)."""
    t = world.time
    off = np.array([0.5 * np.sin(2 * np.pi * 2.0 * t), 0.0, 0.0], np.float32)
    world.move_grab(start + off)


MAX_SPEED = 1000.0  # m/s: the drag peaks at 6.3 m/s (grab-stretched links briefly reach ~50 m/s); blow-ups go far beyond


def _stable_after(world, seconds, check_every=50):
    """Exploded = non-finite, a particle > 10 m from the handles, or faster than MAX_SPEED (checked every
    `check_every` steps, so a blow-up ends the cell early). Soft springs that merely sag are stable."""
    ids = np.asarray(world.pins, np.int64)
    x0 = world.cloth.x.to_numpy().reshape(-1, 3)
    start = x0[ids]
    world.grab(ids, start)
    centre = start.mean(0)
    steps = int(round(seconds * world.params.rate))
    done = 0
    while done < steps:
        n = min(check_every, steps - done)
        for _ in range(n):
            _drag(world, ids, start, seconds)
            world.step()
        done += n
        x = world.cloth.x.to_numpy()
        if not np.isfinite(x).all() or np.abs(x - centre).max() > 10.0:
            return False
        v = world.metrics()["max_speed"]
        if v is None or v > MAX_SPEED:
            return False
    return True


def bench_stability(mode):
    from sim.params import SimParams

    d = SimParams()
    res = mode.pick(32, 32, 16)
    seconds = mode.pick(1.0, 0.5, 0.1)
    n_dt = mode.pick(9, 6, 3)
    w = make_world("hang", res)
    m = d.mass / (res * res)
    ks = list(np.geomspace(10.0, 1e5, mode.pick(9, 5, 3)))
    dts = list(np.geomspace(1e-4, 1e-2, n_dt))
    warm(w, solver="explicit")
    expl = []
    for k in ks:
        row = []
        for dt in dts:
            configure(w, solver="explicit", spring_k=float(k), rate=1.0 / dt)
            row.append(_stable_after(w, seconds))
        expl.append(row)
        B.log(f"stability explicit k={k:.0f}: {''.join('.' if s else 'X' for s in row)}")
    iters = mode.pick([1, 2, 4, 8, 16, 32, 64], [1, 4, 16], [1, 4])
    vdts = list(mode.pick([1 / 400, 1 / 200, 1 / 100, 1 / 60, 1 / 30, 1 / 15, 1 / 10], [1 / 100, 1 / 30, 1 / 10],
                          [1 / 100, 1 / 10]))
    vkey = PASS_KEY.get(w.scene.params.solver, "iterations")   # what the default solver repeats per step
    warm(w)
    verlet = []
    for it in iters:
        row = []
        for dt in vdts:
            configure(w, rate=1.0 / dt, **{vkey: it})
            row.append(_stable_after(w, seconds))
        verlet.append(row)
        B.log(f"stability verlet {vkey}={it}: {''.join('.' if s else 'X' for s in row)}")
    return {"scene": "hang", "res": res, "seconds": seconds, "particle_mass": m,
            "drag": "pinned corners grabbed and moved 0.5 m sin(2 pi 2 Hz t) sideways (peak 6.3 m/s)",
            "criterion": f"exploded = non-finite, a particle > 10 m from the handles or faster than {MAX_SPEED:g} m/s",
            "explicit": {"spring_k": ks, "dt": dts, "stable": expl,
                         "bound_dt": [explicit_bound_dt(k, m) for k in ks],
                         "k_eff_over_k": k_eff(1.0)},
            "verlet": {"solver": w.scene.params.solver, "pass_key": vkey, "iterations": iters, "dt": vdts,
                       "stable": verlet}}


def _plot_cells(a, dts, ys, stable):
    """One marker per grid cell: o = stable, x = exploded (rows = ys, columns = dts)."""
    S = np.array(stable, bool)
    for i, y in enumerate(ys):
        for j, dt in enumerate(dts):
            a.plot(dt, y, "o" if S[i, j] else "x", color="C2" if S[i, j] else "C3", ms=6)


def chart_stability(st, path):
    fig, axes = B.new_figure(2, 1, size=(5.4, 4.2))
    e = st["explicit"]
    a = axes[0, 0]
    _plot_cells(a, e["dt"], e["spring_k"], e["stable"])
    a.plot(e["bound_dt"], e["spring_k"], "k-", label="analytic bound dt = 2 sqrt(m / k_eff)")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("dt (s)")
    a.set_ylabel("spring k (N/m per link)")
    a.set_title(f"explicit Euler, hang {st['res']}², fast drag (o stable, x exploded)")
    a.legend(fontsize=7)
    v = st["verlet"]
    a = axes[0, 1]
    _plot_cells(a, v["dt"], v["iterations"], v["stable"])
    a.set_xscale("log")
    a.set_yscale("log", base=2)
    a.set_xlabel("dt (s)")
    a.set_ylabel(f"{v['solver']} {v.get('pass_key', 'iterations')}")
    a.set_title(f"Verlet + constraints (default: {v['solver']}), same drag")
    B.save_chart(fig, path)


# ---------------------------------------------------------------------------------------------------------
# 4. scaling
# ---------------------------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------------------------
# 5. cloth resolution per scene
# ---------------------------------------------------------------------------------------------------------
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
        # (choose_defaults then takes one size for all scenes). Shape error cannot choose: the folds of
        # drape/wind/terrain/tear bifurcate, so no coarser mesh comes within RES_LIMIT of the finest (dev shows it).
        rate = load_scene(scene).params.rate
        fast = [r for r in res_list if 1000.0 / (cost[r] * rate) >= REALTIME_NEED]
        chosen = max(fast) if fast else res_list[0]
        out["scenes"][scene] = {"rms_dev_vs_finest_m": dev, "default_ms_per_step": cost, "cloth_size_m": size,
                                "chosen": chosen, "current": load_scene(scene).cloth.nx}
        B.log(f"resolution {scene}: " + ", ".join(f"{r}² {dev[r] * 1e3:.1f} mm" for r in res_list) + f" -> {chosen}²")
    return out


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
                p, _ = _measure(w, steps)
                p[key] = lv
                pts.append(p)
                B.log(f"settled drape {res}^2 {method} {key}={lv}: stretch {p['stretch_mean_pct']}% "
                      f"max speed {p['max_speed']} m/s, {p['ms_per_sim_s']:.0f} ms/sim-s")
                if p["finite"] and p["stretch_mean_pct"] is not None and p["stretch_mean_pct"] <= STRETCH_LIMIT_PCT:
                    break
            curves[method] = pts
        out["results"]["drape"][str(res)] = {"curves": curves}
    return out


# ---------------------------------------------------------------------------------------------------------
# defaults rule and targets
# ---------------------------------------------------------------------------------------------------------
PASS_KEY = {"gauss-seidel": "iterations", "jacobi": "iterations", "xpbd": "substeps"}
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
    if reso:
        # One size for every scene, so the sandbox behaves alike when the user switches scenes: the largest
        # that every scene affords.
        common = min(v["chosen"] for v in reso["scenes"].values())
        rec["scene_res"] = {k: common for k in reso["scenes"]}
        rec["scene_res_rule"] = (f"one size for all scenes: the largest of {reso['res']} at which every scene's default solver runs >= "
                                 f"{REALTIME_NEED:g}x real time ({1000.0 / (REALTIME_NEED * 100.0):g} ms a step) in two "
                                 f"consecutive full runs; while two runs disagree the size stays as it is (this "
                                 f"machine's run-to-run spread, up to ~40 %, is wider than the margin). Shape error "
                                 f"cannot choose: folds bifurcate, so no coarser mesh comes within RMS "
                                 f"{RES_LIMIT * 100:g} % of the cloth size of the {reso['res'][-1]}² shape; see "
                                 f"rms_dev_vs_finest_m")
    return rec


MAX_RUNS = 6                 # scene-size history kept in defaults.json


def two_run_clause(rec, reso, previous, current, label):
    """The scene-size rule's last clause, applied by the bench itself: this run's pick (rec["scene_res"]) joins
    the history `scene_res_by_run` of the previous record (DIR/defaults.json of an earlier run into the same
    folder, else assets/defaults.json); the size changes only when the last two picks agree, else it stays at
    `current` (the scenes' [cloth] res now). Returns the record with scene_res, scene_res_this_run and the
    history (the last MAX_RUNS runs) filled in."""
    this = dict(rec["scene_res"])
    runs = dict((previous or {}).get("scene_res_by_run", {}))
    ms = dict((previous or {}).get("scene_res_measured_ms_per_step", {}))
    runs[label] = this
    ms[label] = {k: {r: round(float(v), 2) for r, v in sc["default_ms_per_step"].items()}
                 for k, sc in reso["scenes"].items()}
    keep = list(runs)[-MAX_RUNS:]
    picks = [runs[k] for k in keep]
    agree = len(picks) >= 2 and picks[-1] == picks[-2]
    rec["scene_res_this_run"] = this
    rec["scene_res"] = this if agree else {k: current.get(k, v) for k, v in this.items()}
    rec["scene_res_by_run"] = {k: runs[k] for k in keep}
    rec["scene_res_measured_ms_per_step"] = {k: ms[k] for k in keep if k in ms}
    return rec


def previous_sim_record(out_dir):
    """The sim record the two-run clause compares with: DIR/defaults.json if an earlier run wrote one, else
    the committed assets/defaults.json."""
    from app.config import ASSETS

    for path in (Path(out_dir) / "defaults.json", ASSETS / "defaults.json"):
        rec = B.read_defaults(path).get("sim")
        if rec and "scene_res_by_run" in rec:
            return rec
    return None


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


def run(mode, out_dir):
    out = {"machine": B.machine_info(), "mode": mode.name}
    out["peer"] = bench_peer(mode)
    chart_peer(out["peer"], out_dir / "sim_peer.png")
    out["speed_accuracy"] = bench_accuracy(mode)
    charts = ["sim_peer.png"] + chart_accuracy(out["speed_accuracy"], out_dir)
    out["stability"] = bench_stability(mode)
    chart_stability(out["stability"], out_dir / "sim_stability.png")
    out["scaling"] = bench_scaling(mode)
    chart_scaling(out["scaling"], out_dir / "sim_scaling.png")
    out["resolution"] = bench_resolution(mode)
    out["charts"] = charts + ["sim_stability.png", "sim_scaling.png"]
    out["targets"] = targets(out["speed_accuracy"], out["peer"])
    out["settled"] = bench_settled(mode)
    out["defaults"] = choose_defaults(out["settled"], out["resolution"])
    if mode.name == "full":                   # only full runs take part in the scene-size history
        from app.scene_file import load_scene

        current = {k: load_scene(k).cloth.nx for k in out["resolution"]["scenes"]}
        label = f"{Path(out_dir).name} (bench sim, {out['machine']['date']})"
        two_run_clause(out["defaults"], out["resolution"], previous_sim_record(out_dir), current, label)
    out["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "sim.json", out)
    B.merge_defaults(out_dir, "sim", out["defaults"])
    return out
