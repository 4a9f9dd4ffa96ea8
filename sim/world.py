"""The simulated world: one cloth, its colliders and parameters, and `step()` = algorithm 3.1.

Algorithm 3.1 updates normals, accumulates gravity + wind, relaxes the links, applies the collision
constraints and integrates. We run the same loop rotated by one phase — integrate (Verlet with the
accelerations from the normals of the last step), then relax links and collisions, then update the
normals — so that what a step hands to the renderer, the metrics and the tests satisfies the constraints.
"""
import dataclasses
import os
import time
from typing import NamedTuple

import numpy as np
import taichi as ti

from . import constraints as K
from . import gauss_seidel as GS
from . import solver as S
from . import integrators as I
from .cloth import Cloth
from .colliders import ColliderSet, Sphere, Terrain
from .params import SimParams, check_params
from .tethers import Tethers
from .unpenetrate import clear_of, push_out_start, pushes_kernel


@ti.kernel
def _scatter_grab(c: ti.template(), ids: ti.types.ndarray(dtype=ti.i32, ndim=1),
                  tgt: ti.types.ndarray(dtype=ti.f32, ndim=2), flag: ti.i32):
    ny = c.x.shape[1]
    for k in range(ids.shape[0]):
        i, j = ids[k] // ny, ids[k] % ny
        if flag >= 0:
            c.grabbed[i, j] = flag
        c.grab_target[i, j] = ti.Vector([tgt[k, 0], tgt[k, 1], tgt[k, 2]])


@ti.kernel
def _release_all(c: ti.template()):
    for i, j in c.x:
        if c.grabbed[i, j] == 1:
            c.grabbed[i, j] = 0
            c.x_prev[i, j] = c.x[i, j]   # let go at rest: a teleporting grab must not fling the cloth


@ti.kernel
def _set_plan(c: ti.template(), accel: ti.types.ndarray(dtype=ti.f32, ndim=2),
              args: ti.types.ndarray(dtype=ti.f32, ndim=1)):
    for k in range(2):
        c.accel[k] = ti.Vector([accel[k, 0], accel[k, 1], accel[k, 2]])
    for k in range(16):
        c.step_args[k] = args[k]


@ti.kernel
def _velocity_from_verlet(c: ti.template(), dt: ti.f32):
    for i, j in c.x:
        c.v[i, j] = (c.x[i, j] - c.x_prev[i, j]) / dt


@ti.kernel
def _verlet_from_velocity(c: ti.template(), dt: ti.f32):
    for i, j in c.x:
        c.x_prev[i, j] = c.x[i, j] - c.v[i, j] * dt


class StepPlan(NamedTuple):
    """What one step runs, chosen once per change of the parameters (World._make_plan).

    kind: "serial" (the whole step in one kernel launch on one thread, sim/solver.py), "parallel" (a launch per
    iteration or substep, each phase a parallel loop) or "explicit" (the explicit Euler springs, the foil).
    run: the kernel (serial, parallel) or the function (explicit); args: what it takes, the step count aside."""
    kind: str
    run: object
    args: tuple


class World:
    """The simulation of one scene: the static model (the cloth's links and rest lengths, the colliders) and the
    state that each step changes (positions, the previous positions, pins and grabs), in Taichi fields.

    World(scene, arch="cpu"): scene is a `clothlab.sim.scene.Scene` (`clothlab.load_scene` reads one); arch is the
    kind of backend Taichi was initialised with, "cpu" or "gpu" (the caller's `ti.init`). Attributes: cloth
    (`clothlab.sim.cloth.Cloth`: its fields x, x_prev, normal, inv_mass, active, ...), colliders, params
    (`SimParams`), time (simulated seconds), steps. Particles are named by flat ids i * ny + j.
    """

    def __init__(self, scene, arch: str = "cpu"):
        """arch: the backend Taichi was initialised with, "cpu" or "gpu" (the caller's `ti.init`); it picks
        how the work is split (one chain range per CPU thread, or one chain per GPU thread)."""
        if arch not in ("cpu", "gpu"):
            raise ValueError(f"World: arch must be 'cpu' or 'gpu', got {arch!r}")
        self.arch = arch
        cs = scene.cloth
        # every field first, then load() fills them: fields declared without a kernel launch in between are
        # allocated together (one allocation's set-up cost, not three)
        self.cloth = Cloth(cs.nx, cs.ny, cs.rest_positions(), scene.initial_positions(),
                           scene.params.bend_distance, scene.params.extra_ring, upload=False)
        self._colset = ColliderSet(scene.colliders, upload=False)
        self._tethers = Tethers(self.cloth)
        self._selfcol = None
        self._tearing = None
        self._torn = ti.field(ti.i32, shape=())        # links the serial step kernel's tearing check broke
        self._kernels = {}
        self.load(scene)

    def load(self, scene):
        """Switch to another scene with the same grid size, reusing the Taichi fields (and so the compiled
        kernels: no JIT pause). Everything else — shape, colliders, pins, mask, parameters — is replaced."""
        cs, c = scene.cloth, self.cloth
        if (cs.nx, cs.ny) != (c.nx, c.ny):
            raise ValueError(f"World.load needs a {c.nx}x{c.ny} cloth, the scene has {cs.nx}x{cs.ny}")
        self.scene = scene
        self.params: SimParams = dataclasses.replace(scene.params)
        self.colliders = list(scene.colliders)
        self._colset.upload(self.colliders, force=True)
        self.pins = scene.pin_ids()
        c.load_state(cs.rest_positions(), scene.initial_positions(), self.params.bend_distance,
                     self.params.extra_ring, mask=cs.mask, holes=cs.holes, pins=self.pins)   # one launch
        self._restart()

    # ---- run-time controls (the window's panel) ----------------------------------------------------------
    def set_params(self, **changes):
        """Change any SimParams field between steps; bend_distance / extra_ring rebuild the links."""
        new = dataclasses.replace(self.params, **changes)
        check_params(new, "World.set_params")
        relink = (new.bend_distance, new.extra_ring) != (self.params.bend_distance, self.params.extra_ring)
        self.params = new
        if relink:
            self.cloth.set_links(new.bend_distance, new.extra_ring)

    def set_wind(self, strength, direction=None):
        """Wind of `strength` m/s² along `direction` (3 numbers, normalised; None keeps the current one): each
        particle feels w = s (n·r) n (eq. 3.5). Refused (SimError) outside the ranges of SimParams."""
        d = self.params.wind_direction if direction is None else tuple(float(c) for c in direction)
        self.set_params(wind_strength=float(strength), wind_direction=d)

    def set_pins(self, ids):
        """Pin exactly these particles (flat ids i * ny + j; [] frees the cloth): they keep their positions."""
        self.pins = sorted(int(i) for i in ids)
        self.cloth.set_pins(self.pins)

    def set_mask(self, mask):
        """Hole mask: None, an (H, W) array (1 = cloth) or a PNG path. Particles in holes leave the simulation."""
        self.cloth.set_mask(mask)

    def set_holes(self, on: bool):
        """Holes of the mask on (particles in them leave the simulation) or off (the whole cloth)."""
        self.cloth.set_holes_enabled(on)

    def grab(self, ids, targets):
        """Particles `ids` (flat i*ny + j) get r = 0 and sit exactly at `targets` (n, 3) every step."""
        ids, tg = self._grab_args(ids, targets)
        _scatter_grab(self.cloth, ids, tg, 1)
        self.cloth.refresh_inv_mass()
        self.cloth.tethers_stale = True
        self._grab_ids = ids

    def move_grab(self, targets):
        """Move the grabbed particles to `targets` ((n, 3) world positions, or one for all); nothing if none
        are held. Refused (ValueError): a number of targets other than the grabbed particles'."""
        ids = getattr(self, "_grab_ids", None)
        if ids is None or ids.size == 0:
            return
        ids, tg = self._grab_args(ids, targets)
        _scatter_grab(self.cloth, ids, tg, -1)

    def release(self):
        """Let go of every grabbed particle (they move freely from the next step on)."""
        _release_all(self.cloth)
        self.cloth.refresh_inv_mass()
        self.cloth.tethers_stale = True
        self._grab_ids = None

    def _grab_args(self, ids, targets):
        ids = np.ascontiguousarray(np.asarray(ids, np.int64).ravel())
        n = self.cloth.nx * self.cloth.ny
        if ids.size and (ids.min() < 0 or ids.max() >= n):
            raise ValueError(f"grab ids must be in 0..{n - 1}")
        tg = np.asarray(targets, np.float32).reshape(-1, 3)
        if tg.shape[0] == 1 and ids.size > 1:
            tg = np.repeat(tg, ids.size, 0)
        if tg.shape[0] != ids.size:
            raise ValueError("grab needs one target per particle id")
        return ids.astype(np.int32), np.ascontiguousarray(tg)

    def reset(self):
        """Back to the scene's start: positions, tears mended, grab released; pins, mask, parameters kept.
        A free cloth (no pins) that starts inside a collider is first moved out of it as a whole, the shortest
        way (sim/unpenetrate.py)."""
        self.cloth.reset()
        self._restart()

    def _restart(self):
        """After the cloth's start state was loaded: out of the colliders (a free cloth), counters to zero."""
        tol = self.params.collision_tolerance
        if not self.pins and not clear_of(self.colliders, self.cloth.x_init_np, tol):   # (the cloth is at x_init)
            self._colset.upload(self.colliders)
            push_out_start(self.cloth, self._kernel("pushes"), tol)
        self._grab_ids = None
        self.time, self.steps, self.wall_s, self._torn_parallel, self.first_step_s = 0.0, 0, 0.0, 0, 0.0
        self._torn[None] = 0
        self._solver_state = "explicit" if self.params.solver == "explicit" else "verlet"
        self._plan_key = None

    # ---- the step (algorithm 3.1) ------------------------------------------------------------------------
    def step(self):
        """One fixed step of dt = 1/rate (algorithm 3.1): the forces (gravity and wind, eq. 3.5) and Verlet's
        prediction (eq. 3.14), then the relaxation of the distance constraints (eq. 3.3-3.4) with the colliders
        projected in every pass, then the tearing check; the particle normals for the next step's wind. Which
        kernels do it is planned once per change of the parameters (StepPlan)."""
        t0 = time.perf_counter()
        p, c = self.params, self.cloth
        self._colset.upload(self.colliders)        # no-op unless a collider was moved
        self._switch_state(p)
        nt = self._tether_slots(p)
        key = (tuple(vars(p).values()), c.extra_ring, self._colset.generation, self._colset.kinds, nt)
        if key != self._plan_key:                  # parameters changed: upload scalars, pick the kernels
            self._plan = self._make_plan(p, nt)
            self._plan_key = key
        plan = self._plan
        if plan.kind == "serial":                  # the whole step in one launch (sim/solver.py)
            plan.run(*plan.args, 1)                # (the last argument: how many steps)
        elif plan.kind == "explicit":
            plan.run(*plan.args)
        else:
            self._parallel_step(p, plan.run, *plan.args)
        if p.tear_threshold > 0 and plan.kind != "serial":      # (the serial step kernel checks inside)
            self._torn_parallel += self._tear().apply(p.tear_threshold)
        if p.solver == "explicit" or p.self_collision:
            c.update_normals()                     # for the next step's wind and for lighting
        if self.steps == 0:
            self.first_step_s = time.perf_counter() - t0   # includes the kernels' JIT compilation
        self.steps += 1
        self.time += p.dt
        self.wall_s += time.perf_counter() - t0

    @property
    def torn_links(self) -> int:
        """Stretch links torn since the start (or the last reset)."""
        return self._torn_parallel + int(self._torn[None])

    def _tether_slots(self, p):
        """Tether slots the step compiles in (0 = none): off with tearing (a torn-off piece must fall) and for
        the explicit foil; rebuilt first when pins, grabs, mask or rest shape changed."""
        if not p.tethers or p.tear_threshold > 0 or p.solver == "explicit":
            return 0
        if self.cloth.tethers_stale:
            self._tethers.rebuild()
        return self._tethers.slots

    def _make_plan(self, p, nt=0):
        """What a step with parameters p runs; the scalars go to fields once, not into every launch."""
        c = self.cloth
        wr = np.asarray(p.wind_direction, float)
        nr = np.linalg.norm(wr)
        ndir = 8 if c.extra_ring else 6
        tol = p.collision_tolerance
        nsub = p.substeps if p.solver == "xpbd" else 1
        iters = 1 if p.solver == "xpbd" else p.iterations
        dt = p.dt / nsub
        damp = p.damping ** (dt * 100.0)           # damping is per 1/100 s: same air resistance at any rate
        m = p.mass / (c.nx * c.ny)
        alpha_hat = p.compliance * m / (2.0 * dt * dt) if p.solver == "xpbd" else 0.0
        args = (dt, damp, p.wind_strength, p.speed_limit, alpha_hat, p.jacobi_omega, tol, p.friction, p.tear_threshold)
        # gravity and the unit wind direction r (eq. 3.5), and the step's scalars, live in fields (one launch)
        _set_plan(c, np.array([p.gravity, wr / nr if nr > 0 else (0.0, 0.0, 0.0)], np.float32),
                  np.array(args + (0.0,) * (16 - len(args)), np.float32))
        if p.solver == "explicit":
            return StepPlan("explicit", I.explicit_euler_step,
                            (c, self._colset, ndir, p.dt, p.damping ** (p.dt * 100.0), p.spring_k,
                             p.mass / (c.nx * c.ny), p.wind_strength, tol, p.friction))
        jac = p.solver == "jacobi"
        # small grids on the CPU: one thread is cheaper than the thread pool (never on a GPU)
        serial = c.nx * c.ny <= p.serial_max_particles and self.arch != "gpu"
        # normals in the step's last loop (tearing moves no particle, so they hold after it too); with
        # self-collision the separation pass runs after the last launch, so they follow it
        late_normals = p.self_collision
        if serial and not jac and not p.self_collision:
            return StepPlan("serial", self._kernel("serial", ndir, nt, p.tear_threshold > 0, self._colset.kinds,
                                                   p.direct_chains), (nsub, iters, int(not late_normals)))
        return StepPlan("parallel", self._kernel("iteration", ndir, jac, serial, self._parts(), nt, p.direct_chains),
                        (nsub, iters, dt, damp, int(not late_normals)))

    def _parallel_step(self, p, kern, nsub, iters, dt, damp, normals):
        """One launch per iteration (or substep), each phase a parallel loop; self-collision in between."""
        c, tol = self.cloth, p.collision_tolerance
        sc = self._self_collision() if p.self_collision else None
        for s in range(nsub):
            for it in range(iters):
                first, last = it == 0, (s == nsub - 1 and it == iters - 1)
                if first and sc is not None:
                    # a := gravity + wind (eq. 3.5); Verlet (eq. 3.14); then the spatial hash, once per step
                    I.verlet_predict(c, dt, damp, p.wind_strength, p.speed_limit)
                    sc.build(p.thickness)
                # [Verlet predict] + distance constraints (eq. 3.3-3.4) + collision constraints [+ normals]
                kern(int(first and sc is None), it % 2, int(last and normals == 1))
                if sc is not None:
                    sc.separate()
                    K.collide_only(c, self._colset, tol, p.friction)

    def _kernel(self, kind, *static):
        """The step kernels close over this world's fields (no per-launch walk over template objects,
        a measurable cost per launch); built once per world and variant, rebuilt if the colliders replaced a field."""
        key = (kind, self._colset.generation) + static
        k = self._kernels.get(key)
        if k is None:
            if kind == "serial":           # static = (ndir, tether slots, tearing on, collider kinds, direct chains)
                ndir, nt, tear, kinds, direct = static
                k = S.serial_step_kernel(self.cloth, self._colset, ndir, nt, self._torn if tear else None, kinds,
                                         direct)
            else:
                make = {"iteration": S.iteration_kernel, "pushes": pushes_kernel}[kind]
                k = make(self.cloth, self._colset, *static)
            self._kernels[key] = k
        return k

    def relax(self, iterations: int = 1):
        """Only the constraint phase (links + collisions) of the current solver, `iterations` times (tests/benchmarks)."""
        p, c = self.params, self.cloth
        ndir = 8 if c.extra_ring else 6
        self._colset.upload(self.colliders)
        for it in range(int(iterations)):
            if p.solver == "jacobi":
                K.relax_jacobi(c, ndir, p.jacobi_omega)
            else:
                GS.relax_gauss_seidel(c, ndir, 0.0, bool(p.direct_chains), it % 2)
            K.collide_only(c, self._colset, p.collision_tolerance, 0.0)

    def advance(self, n: int):
        """n fixed steps. Where nothing acts between them (the one-thread plan, whose kernel also runs the
        tearing check; no self-collision pass), the steps after the first run in one launch: the same operations
        in the same order as n calls of step(), without n launches' Python time."""
        n = int(n)
        if n <= 0:
            return
        self.step()                                # plans (and, the first time, compiles) the step
        n -= 1
        p = self.params
        if n and self._plan.kind == "serial" and not p.self_collision:
            t0 = time.perf_counter()
            self._plan.run(*self._plan.args, n)
            for _ in range(n):                     # the same float sums as n single steps
                self.time += p.dt
            self.steps += n
            self.wall_s += time.perf_counter() - t0
            return
        for _ in range(n):
            self.step()

    def _switch_state(self, p):
        want = "explicit" if p.solver == "explicit" else "verlet"
        if want != self._solver_state:
            (_velocity_from_verlet if want == "explicit" else _verlet_from_velocity)(self.cloth, p.dt)
            self._solver_state = want

    def _parts(self):
        """Disjoint ranges of chains per link direction in a parallel sweep: one per CPU thread; on a GPU
        (about) one chain each."""
        if self.arch == "gpu":
            return self.cloth.nx + self.cloth.ny
        return max(1, min(os.cpu_count() or 1, 64))

    def _self_collision(self):
        if self._selfcol is None:
            from .selfcollision import SelfCollision
            self._selfcol = SelfCollision(self.cloth)
        return self._selfcol

    def _tear(self):
        if self._tearing is None:
            from .tearing import Tearing
            self._tearing = Tearing(self.cloth)
        return self._tearing

    # ---- metrics (metrics.json of `clothlab simulate`) ---------------------------------------------------
    def constraint_error(self) -> float:
        """Sum over the simulated links of (|x_j - x_i| - l_ij)² in m² (0 = every link at its rest length)."""
        return float(K.constraint_error(self.cloth, 8 if self.cloth.extra_ring else 6))

    def positions(self):
        """The particles' positions now, as a numpy float32 array (nx, ny, 3) in metres (y up); particle
        (i, j) is row i, column j (flat id i * ny + j). A copy: changing it does not move the cloth."""
        return self.cloth.x.to_numpy()

    def metrics(self) -> dict:
        """What `clothlab simulate` writes to metrics.json: time, steps, stretch (mean and max, %), speeds,
        energy, torn links, wall time. A blown-up cloth (positions not finite) is a state, not an error: its
        values that are not finite are None (null in JSON) and `finite` is False."""
        c, p = self.cloth, self.params
        x = c.x.to_numpy()
        act = c.active.to_numpy().astype(bool)
        xa = x[act]
        finite = bool(np.isfinite(x).all())
        if p.solver == "explicit":
            sp = np.linalg.norm(c.v.to_numpy()[act], axis=-1)
        else:
            dt = p.dt / (p.substeps if p.solver == "xpbd" else 1)
            sp = np.linalg.norm(xa - c.x_prev.to_numpy()[act], axis=-1) / dt
        with np.errstate(invalid="ignore", over="ignore"):
            smean, smax = c.stretch_stats()
        out = {
            "particles": int(c.nx * c.ny),
            "active_particles": int(act.sum()),
            "links": c.link_count(),
            "steps": int(self.steps),
            "sim_time_s": float(self.time),
            "wall_s": float(self.wall_s),
            "first_step_s": float(self.first_step_s),
            # steps per wall second after the first (JIT) step: what a benchmark wants
            "steady_steps_per_s": (float((self.steps - 1) / (self.wall_s - self.first_step_s))
                                   if self.steps > 1 and self.wall_s > self.first_step_s else None),
            "rest_spacing": float(c.rest_spacing),
            "stretch_mean_pct": _num(smean),
            "stretch_max_pct": _num(smax),
            "max_speed": _num(float(sp.max()) if sp.size else 0.0),
            "finite": finite,
            "torn_links": int(self.torn_links),
            "solver": p.solver, "iterations": int(p.iterations), "substeps": int(p.substeps), "rate": float(p.rate),
        }
        for col in self.colliders:
            if isinstance(col, Sphere) and "sphere" not in out:
                d = np.linalg.norm(xa - np.asarray(col.center), axis=-1)
                out["sphere"] = {"center": [float(v) for v in col.center], "radius": float(col.radius),
                                 "min_distance": _num(float(d.min()) if d.size else float("inf"))}
            if isinstance(col, Terrain) and "terrain" not in out:
                _, above = col.surface_y(xa)
                out["terrain"] = {"below_count": int(np.sum(np.nan_to_num(above, nan=1.0) < -1e-5))}
        return out


def _num(v):
    """JSON has no NaN/inf: report non-finite values as null (metrics 'finite' says why)."""
    return float(v) if np.isfinite(v) else None
