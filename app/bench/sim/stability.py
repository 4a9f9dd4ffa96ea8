"""Simulator benchmark 3: stability maps under a fast drag (explicit Euler against its analytic bound, the
Verlet solvers against dt and passes)."""
import numpy as np

from clothlab.app.bench import common as B
from clothlab.app.bench.sim.worlds import PASS_KEY, configure, make_world, warm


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


def _drag(world, ids, start, t_hold):
    """Move the pinned corners sideways at up to ~6 m/s (0.5 m amplitude, 2 Hz)."""
    t = world.time
    off = np.array([0.5 * np.sin(2 * np.pi * 2.0 * t), 0.0, 0.0], np.float32)
    world.move_grab(start + off)


MAX_SPEED = 1000.0  # m/s: the drag peaks at 6.3 m/s (grab-stretched links briefly reach ~50 m/s); blow-ups go far beyond


def stable_after(world, seconds, check_every=50):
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
    from clothlab.sim.params import SimParams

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
            row.append(stable_after(w, seconds))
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
            row.append(stable_after(w, seconds))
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

