"""Simulator benchmark 5: each scene at the size it needs ("model no more than a scene needs").

Per scene and size (32², 64², 128²), with the scene's own default solver: the facet measure of the settled cloth
(how far apart the normals of neighbouring quads are: a curved cloth drawn with too few quads looks faceted) and
the CPU time of a step. The rule (`pick_size`) takes the smallest size that is smooth enough, capped by cost.
The facet measure is deterministic (the serial CPU step is), so the primary pick is the same in every run. The
cap compares each size's step with the same scene's 32² step, timed round-robin in the same run: absolute times
on a shared machine move by a factor of 3 with the load, their ratios by about 10 %; the cap still has a dead band.
"""
import time

import numpy as np

from clothlab.app.bench import common as B
from clothlab.app.bench.sim.worlds import configure, make_world

SIZES = (32, 64, 128)
FACET_LIMIT_DEG = 5.0        # smooth enough: median angle between neighbouring quad normals <= 5°
SETTLE_S = 4.0               # the fall is over; the facet measure is taken over the window after it
WINDOW_S = 1.0               # wind never settles: the median over samples spread across this window
WINDOW_SAMPLES = 9
COST_CAP = 8.0               # a size may cost <= 8x the scene's 32² step (the thesis's cloth), same run
CAP_NOISE = 0.25             # the cap's dead band: the spread of those ratios, with room to spare
REST_SPEED = 0.05            # m/s: at rest at the end of the window (the sim tests' bound)
REST_SLACK = 2.0             # a larger size may move at most this many times as fast as the smallest size does


def dihedral_angles(x, quad_alive=None):
    """Angles (rad) between the unit normals of neighbouring quads of an (nx, ny, 3) grid, as (across i, across j):
    quad (i, j) has the normal (x[i+1, j+1] − x[i, j]) × (x[i, j+1] − x[i+1, j]) (its diagonals); a pair counts
    when both quads are alive (quad_alive (nx−1, ny−1) nonzero: not in a hole, not torn) and not degenerate."""
    x = np.asarray(x, dtype=np.float64)
    n = np.cross(x[1:, 1:] - x[:-1, :-1], x[:-1, 1:] - x[1:, :-1])
    ln = np.linalg.norm(n, axis=-1)
    ok = ln > 1e-12 * max(float(np.max(ln, initial=0.0)), 1e-30)
    if quad_alive is not None:
        ok &= np.asarray(quad_alive) != 0
    n = n / np.where(ok, ln, 1.0)[..., None]
    out = []
    for a, b, m in ((n[1:], n[:-1], ok[1:] & ok[:-1]), (n[:, 1:], n[:, :-1], ok[:, 1:] & ok[:, :-1])):
        ang = np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1))   # exact at small angles
        out.append(ang[m])
    return out[0], out[1]


def facet_measure_deg(x, quad_alive=None):
    """The facet measure of one shape: the median over all pairs of neighbouring live quads of the angle between
    their normals, in degrees (0 for a flat sheet; h/R for a sphere of radius R sampled at spacing h; eq. F.1 in
    docs/theory.md)."""
    a, b = dihedral_angles(x, quad_alive)
    both = np.concatenate([a, b])
    return float(np.degrees(np.median(both))) if both.size else 0.0


def pick_size(facet_deg, cost_ms, held, sizes=SIZES, limit_deg=FACET_LIMIT_DEG, cap=COST_CAP, noise=CAP_NOISE,
              max_speed=None, rest_speed=REST_SPEED, rest_slack=REST_SLACK):
    """The scene-size rule. facet_deg / cost_ms: {size: value} (cost: CPU ms per step, all sizes timed in the same
    run); held: the size the scene has now; max_speed: {size: m/s at the end of the window} (None: not checked).

    1. primary (what the scene needs): the smallest size whose facet measure is <= limit_deg; if none is, the
       size with the smallest facet measure (the smoothest there is).
    2. cap (what it may cost): r = cost / cost of the smallest size. A size passes when r <= cap / (1 + noise),
       fails when r > cap × (1 + noise); in between (within the spread of r) it passes only if it is the held
       size, so a measurement inside the noise neither adopts nor drops a size.
    3. rest (what the solver can hold): a larger size must settle as well as the smallest one does: its max speed
       at the end of the window <= max(rest_speed, rest_slack x the smallest size's). A scene that never rests
       (wind) is held only to moving no faster than its smallest size.
    The pick is the largest size <= the primary one that passes 2 and 3 (the smallest size if none does).
    -> {"pick", "primary", "capped", "facet_margin", "cap_margin"} (margins of the pick, > 1 = room to spare:
    limit / facet measure (None for a flat cloth), cap / r)."""
    sizes = sorted(int(s) for s in sizes)
    f = {int(k): float(v) for k, v in facet_deg.items()}
    c = {int(k): float(v) for k, v in cost_ms.items()}
    r = {s: c[s] / c[sizes[0]] for s in sizes}
    smooth = [s for s in sizes if f[s] <= limit_deg]
    primary = smooth[0] if smooth else min(sizes, key=lambda s: (f[s], s))

    def affordable(s):
        if r[s] <= cap / (1 + noise):
            return True
        if r[s] > cap * (1 + noise):
            return False
        return s == int(held)

    def rests(s):
        if max_speed is None:
            return True
        return max_speed[s] <= max(rest_speed, rest_slack * max_speed[sizes[0]])

    if max_speed is not None:
        max_speed = {int(k): float(v) for k, v in max_speed.items()}
    ok = [s for s in sizes if s <= primary and affordable(s) and rests(s)]
    pick = max(ok) if ok else sizes[0]
    return {"pick": pick, "primary": primary, "capped": pick != primary,
            "facet_margin": round(limit_deg / f[pick], 3) if f[pick] > 0 else None, "cap_margin": round(cap / r[pick], 3)}


def scene_res_rule(sizes=SIZES):
    s0 = sizes[0]
    return (f"per scene: the smallest of {list(sizes)} whose settled cloth (its default solver, the median over "
            f"{WINDOW_SAMPLES} shapes from {SETTLE_S:g} to {SETTLE_S + WINDOW_S:g} s) has a facet measure (median "
            f"angle between the normals of neighbouring quads) <= {FACET_LIMIT_DEG:g}° (none: the smoothest), "
            f"capped by cost: the largest size up to it whose step costs <= {COST_CAP:g}x the scene's {s0}² step "
            f"(CPU time, timed round-robin in the same run); within the spread of that ratio "
            f"({CAP_NOISE * 100:g} %: {COST_CAP / (1 + CAP_NOISE):.1f}x to {COST_CAP * (1 + CAP_NOISE):.1f}x) only "
            f"the size the scene has passes; and the pick must settle as well as the {s0}² cloth: its max particle "
            f"speed at {SETTLE_S + WINDOW_S:g} s <= max({REST_SPEED:g} m/s, {REST_SLACK:g}x the {s0}² cloth's)")


def settle_and_sample(world, settle_s, window_s, samples):
    """Run the scene from its start for settle_s, then take `samples` shapes spread over window_s: the median
    of their facet measures, and the max particle speed (m/s) at the end."""
    rate = world.params.rate
    world.advance(int(round(settle_s * rate)))
    gap = max(1, int(round(window_s * rate / max(samples - 1, 1))))
    vals = []
    for k in range(samples):
        if k:
            world.advance(gap)
        vals.append(facet_measure_deg(world.cloth.x.to_numpy(), world.cloth.quad_alive.to_numpy()))
    v = world.metrics()["max_speed"]                        # None: not finite
    return float(np.median(vals)), (float("inf") if v is None else float(v))


def time_sizes(worlds, rounds, steps):
    """CPU and wall ms per step of each world, chunks run round-robin over the sizes (a load spike hits each
    alike); medians over the rounds. The serial step (<= 128²) runs on one thread, so CPU time is what the step
    costs a core; wall time also counts the waits for a core that other processes hold."""
    cpu = {s: [] for s in worlds}
    wall = {s: [] for s in worlds}
    for w in worlds.values():                   # warm: the chunk's first launch
        w.advance(1)
    B.ti_sync()
    for _ in range(max(rounds, B.MIN_RUNS)):
        for s, w in worlds.items():
            t0, c0 = time.perf_counter(), time.process_time()
            w.advance(steps)
            B.ti_sync()
            wall[s].append((time.perf_counter() - t0) / steps * 1e3)
            cpu[s].append((time.process_time() - c0) / steps * 1e3)
    return ({s: float(np.median(v)) for s, v in cpu.items()}, {s: float(np.median(v)) for s, v in wall.items()})


def bench_resolution(mode):
    """Per scene, each size: the facet measure of the settled cloth and the cost of its step (scene defaults),
    then the rule's pick. Quick/tiny modes measure small grids only and make no pick."""
    from clothlab.app.scene.scene_file import load_scene

    scenes = mode.pick(["drape", "hang", "wind", "terrain", "tear"], ["drape", "hang"], ["hang"])
    sizes = mode.pick(list(SIZES), [16, 32], [8, 16])
    settle, window = mode.pick((SETTLE_S, WINDOW_S), (0.5, 0.2), (0.05, 0.02))
    samples = mode.pick(WINDOW_SAMPLES, 3, 2)
    out = {"sizes": sizes, "settle_s": settle, "window_s": window, "samples": samples,
           "facet_limit_deg": FACET_LIMIT_DEG, "cost_cap": COST_CAP, "cap_noise": CAP_NOISE,
           "timing": "CPU ms per step (process time), median of round-robin chunks", "scenes": {}}
    for scene in scenes:
        worlds, facet, speed = {}, {}, {}
        for s in sizes:
            w = worlds[s] = make_world(scene, s)
            configure(w)                         # the scene's own defaults, from its start
            facet[s], speed[s] = settle_and_sample(w, settle, window, samples)
        cpu, wall = time_sizes(worlds, mode.pick(7, 5, 5), mode.pick(20, 10, 2))
        sc = load_scene(scene)
        rate = sc.params.rate
        rt = {s: 1000.0 / (cpu[s] * rate) for s in sizes}
        rec = {"facet_deg": facet, "max_speed": speed, "cpu_ms_per_step": cpu, "wall_ms_per_step": wall, "realtime_cpu": rt,
               "rate": rate, "held": sc.cloth.nx}
        if mode.name == "full":
            rec.update(pick_size(facet, cpu, sc.cloth.nx, sizes, max_speed=speed))
        out["scenes"][scene] = rec
        B.log(f"resolution {scene}: " + ", ".join(f"{s}² {facet[s]:.2f}° {speed[s]:.3f} m/s {cpu[s]:.2f} ms" for s in sizes)
              + (f" -> {rec['pick']}²" if "pick" in rec else ""))
    return out


def scene_res_record(reso):
    """The scene-size part of the sim defaults record (assets/defaults.json): the rule, the pick and the
    measurements it was made from (values only)."""
    sc = reso["scenes"]
    r2 = lambda d, n: {str(k): round(float(v), n) for k, v in d.items()}
    return {"scene_res_rule": scene_res_rule(reso["sizes"]),
            "scene_res": {k: v["pick"] for k, v in sc.items()},
            "scene_res_primary": {k: v["primary"] for k, v in sc.items()},
            "scene_res_held": {k: v["held"] for k, v in sc.items()},
            "scene_res_facet_deg": {k: r2(v["facet_deg"], 3) for k, v in sc.items()},
            "scene_res_ms_per_step": {k: r2(v["cpu_ms_per_step"], 3) for k, v in sc.items()},
            "scene_res_max_speed": {k: r2(v["max_speed"], 4) for k, v in sc.items()},
            "scene_res_rate": {k: v["rate"] for k, v in sc.items()},
            "scene_res_margin": {k: {"facet": v["facet_margin"], "cap": v["cap_margin"]} for k, v in sc.items()}}


def pick_from_record(rec):
    """What the rule gives from a recorded scene-size record: {scene: size}."""
    return {k: pick_size(f, rec["scene_res_ms_per_step"][k], rec["scene_res_held"][k], sizes=[int(s) for s in f],
                         max_speed=rec["scene_res_max_speed"][k])["pick"]
            for k, f in rec["scene_res_facet_deg"].items()}
