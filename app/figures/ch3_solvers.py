"""Chapter 3's argument in figures: how the constraint solvers converge with passes per step, what more
iterations do to a drape, and why constraints rather than springs (explicit Euler against Verlet).

Not figures of the thesis (keys 3.A-3.C): the simulator's ideas it argues, measured on the running simulator.
Each recipe returns its numbers in Figure.data; the charts are drawn from those numbers.
"""
import numpy as np

from clothlab.app.figures.common import Figure

PASSES = (1, 2, 4, 8, 16)
# curve -> (legend, SimParams): the thesis's link-by-link Gauss-Seidel, the code's default with each row and
# column of stretch links solved at once, Jacobi, and XPBD (which repeats the whole step in substeps)
SOLVERS = {"gauss-seidel": ("Gauss-Seidel, links in turn (the thesis)", dict(solver="gauss-seidel",
                                                                             direct_chains=False)),
           "gauss-seidel-chains": ("Gauss-Seidel, rows solved directly", dict(solver="gauss-seidel",
                                                                               direct_chains=True)),
           "jacobi": ("Jacobi, averaged", dict(solver="jacobi", direct_chains=False)),
           "xpbd": ("XPBD substeps", dict(solver="xpbd", direct_chains=True))}


def settled_stretch(world, seconds, samples=5):
    """Reset, advance `seconds`, and average the mean link stretch (%) over `samples` readings spread over the
    last fifth of that time (a hanging cloth still sways a little)."""
    world.reset()
    steps = max(samples, int(round(seconds * world.params.rate)))
    world.advance(steps - steps // 5)
    per = max(1, (steps // 5) // samples)
    vals = []
    for _ in range(samples):
        world.advance(per)
        vals.append(world.metrics()["stretch_mean_pct"])
    return float(np.mean(vals)) if all(v is not None for v in vals) else None


def fig_3_solvers(fm, passes=PASSES, seconds=1.5):
    """Mean stretch of the hanging cloth after it settles, against the passes per step of each solver."""
    from clothlab.app.bench.sim.worlds import PASS_KEY

    world = fm.sandbox("hang", tethers=False).world
    stretch = {}
    for curve, (_, params) in SOLVERS.items():
        stretch[curve] = []
        for p in passes:
            world.set_params(tethers=False, **params, **{PASS_KEY[params["solver"]]: int(p)})
            stretch[curve].append(settled_stretch(world, seconds))
    world.set_params(direct_chains=world.scene.params.direct_chains)

    def draw(fig, a):
        for curve, (name, params) in SOLVERS.items():
            a.loglog(passes, stretch[curve], "o-", label=f"{name} ({PASS_KEY[params['solver']]})")
        a.set_xticks(passes, [str(p) for p in passes])
        a.set_xlabel("passes per step (iterations; XPBD: substeps of one iteration)")
        a.set_ylabel("mean link stretch %")
        a.set_title(f"hanging cloth {world.cloth.nx}², tethers off, after {seconds:g} s", fontsize=9)
        a.legend(fontsize=7)

    chart = fm.chart("fig3_solvers.png", draw)
    return Figure("3.A", "Solvers: stretch against passes per step",
                  "The hanging cloth (top corners held, tethers off) settled under gravity, its mean link stretch "
                  "l/l₀ − 1 against the passes per step of each solver: Gauss-Seidel projects the links one after "
                  "the other (eq. 3.3-3.4), each seeing its neighbours' corrections — as the thesis does, and as "
                  "the code does by default with each row and column of stretch links solved at once, which "
                  "leaves far less stretch per pass; Jacobi computes every link's correction from the same "
                  "positions and averages them, so it needs more passes for the same stretch; XPBD repeats the "
                  "whole Verlet step (eq. 3.14) in substeps of one iteration each (rows solved at once). More "
                  "passes per step make the links stiffer (less stretch); `iterations` acts on Gauss-Seidel and "
                  "Jacobi only, `substeps` on XPBD only.", [("mean stretch vs passes", chart)],
                  data={"passes": list(passes), "stretch_mean_pct": stretch})


def fig_3_iterations(fm, counts=(1, 4, 16), seconds=2.0):
    """The drape with 1, 4 and 16 Gauss-Seidel iterations per step, tethers off; the stretch in each label."""
    panels, stretch = [], []
    for it in counts:
        sb = fm.settled_drape(seconds=seconds, solver="gauss-seidel", iterations=it, tethers=False,
                              direct_chains=False)
        s = sb.world.metrics()["stretch_mean_pct"]
        stretch.append(s)
        label = f"{it} iteration{'s' if it > 1 else ''}: stretch {s:.1f} %"
        panels.append((label, fm.shot(sb, f"fig3_iter_{it:02d}.png", label, time_of_day=15.0, light="all")))
    return Figure("3.B", "Iterations per step: the stretch of the drape",
                  "The cloth dropped over the sphere and settled with 1, 4 and 16 Gauss-Seidel relaxation passes "
                  "(eq. 3.3-3.4, links projected one after the other as in the thesis) per step, tethers off (they "
                  "would hide the effect): with one pass the links give under the cloth's weight and the cloth "
                  "drapes larger and rounder; each further pass brings every link closer to its rest length. The mean link stretch "
                  "l/l₀ − 1 is written into each picture.", panels,
                  data={"iterations": list(counts), "stretch_mean_pct": stretch})


def fig_3_stability(fm, seconds=None, n_k=None, n_dt=None):
    """Largest stable time step of explicit Euler springs against the spring stiffness, beside the linear
    bound, under the bench's fast drag; Verlet with Jakobsen constraints on the same drag at every step tried."""
    from clothlab.app.bench.sim.stability import explicit_bound_dt, k_eff, stable_after
    from clothlab.app.bench.sim.worlds import configure

    seconds = seconds or (0.3 if fm.quick else 1.0)
    ks = list(np.geomspace(10.0, 1e5, n_k or (5 if fm.quick else 9)))
    dts = list(np.geomspace(1e-4, 1e-2, n_dt or (7 if fm.quick else 13)))
    vdts = [1 / 400, 1 / 100, 1 / 30, 1 / 10]
    world = fm.sandbox("hang").world
    m = world.params.mass / (world.cloth.nx * world.cloth.ny)
    best = []
    for k in ks:                       # from the largest dt down: blow-ups end early, one stable run per k
        found = None
        for dt in reversed(dts):
            configure(world, solver="explicit", spring_k=float(k), rate=1.0 / dt)
            if stable_after(world, seconds):
                found = float(dt)
                break
        best.append(found)
        fm.log(f"figures: explicit Euler k={k:.0f} N/m: largest stable dt {found}")
    verlet = []
    for dt in vdts:
        configure(world, solver="gauss-seidel", iterations=1, rate=1.0 / dt)
        verlet.append(bool(stable_after(world, seconds)))
    configure(world)                   # the scene's own settings again
    bound = [explicit_bound_dt(k, m) for k in ks]

    def draw(fig, a):
        kk = [k for k, b in zip(ks, best) if b is not None]
        a.loglog(kk, [b for b in best if b is not None], "o", color="C3",
                 label="explicit Euler springs: largest stable Δt measured")
        none = [k for k, b in zip(ks, best) if b is None]
        if none:
            a.plot(none, [dts[0]] * len(none), "v", color="C3", label=f"explicit: unstable even at Δt = {dts[0]:g} s")
        a.loglog(ks, bound, "k-", label="bound Δt = 2 √(m / k_eff)")
        ok = [dt for dt, s in zip(vdts, verlet) if s]
        if ok:
            a.axhline(max(ok), color="C2", ls="--",
                      label=f"Verlet + Jakobsen (1 pass): stable at every Δt tried up to {max(ok):.2g} s")
        a.set_xlabel("spring stiffness k (N/m per link)")
        a.set_ylabel("time step Δt (s)")
        a.set_title(f"hanging cloth {world.cloth.nx}², corners dragged at up to 6.3 m/s, {seconds:g} s", fontsize=9)
        a.set_ylim(top=1.0)
        a.legend(fontsize=7, loc="lower left")

    chart = fm.chart("fig3_stability.png", draw)
    return Figure("3.C", "Explicit Euler springs against Verlet with constraints",
                  "The hanging cloth's top corners dragged sideways at up to 6.3 m/s. Springs (eq. 3.1) integrated "
                  "with explicit Euler (eq. 3.9-3.10) blow up (non-finite, flung more than 10 m or faster than "
                  "1000 m/s) above a largest time step that falls as 1/√k, following the linear bound "
                  "Δt = 2 √(m / k_eff) (eq. 3.9-3.10, k_eff the stencil's largest eigenvalue): stiff cloth needs tiny "
                  "steps. Verlet (eq. 3.14) with rigid Jakobsen links (eq. 3.2-3.4), whose stiffness is unbounded, "
                  "stays stable at every step tried, up to 1/10 s — why the thesis chose constraints.",
                  [("largest stable Δt vs stiffness", chart)],
                  data={"spring_k": ks, "dt_tried": dts, "max_stable_dt": best, "bound_dt": bound,
                        "particle_mass": m, "k_eff_over_k": k_eff(1.0), "verlet_dt": vdts, "verlet_stable": verlet})


FIGURES = (fig_3_solvers, fig_3_iterations, fig_3_stability)
