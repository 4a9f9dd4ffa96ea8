"""A plain reference of one fixed step of algorithm 3.1, to hold the fast step kernels (sim/solver.py) to.

It is not used by `World.step`; tests/test_sim_reference.py runs both from the same state and compares them.
Each phase is a plain loop, run on one thread in the order written (`ti.loop_config(serialize=True)`), with
the thesis's formulas as they stand, in the order `World.step` applies them:

    for each substep (1, or SimParams.substeps for xpbd; dt = 1 / rate / substeps):
      1. a = g + w_i,  w_i = s (n_i . r) n_i                                           (eq. 3.5)
         x^{n+1} = x^n + (x^n - x^{n-1}) * damping^(100 dt) + a dt^2                   (eq. 3.14)
         (damping is given per 1/100 s; the implied velocity is capped at speed_limit; pinned particles,
         r_i = 0, stay put, grabbed ones go to their target, particles in holes are left out)
      for each iteration (SimParams.iterations; 1 for xpbd):
      2. every link (i, j), direction by direction in LINK_ORDER, the owners (i, j) of one direction in
         row-major order (backwards on odd iterations):
             d = (|x_j - x_i| - l_ij) (x_j - x_i) / |x_j - x_i|                        (eq. 3.3)
             x_i += r_i' d,  x_j -= r_j' d,  r' = r / (r_i + r_j + alpha~)              (eq. 3.4)
         alpha~ = compliance * m / (2 dt^2) for xpbd, else 0 (Jakobsen's rigid rods)
      3. every free particle: out of the ground plane, then out of each sphere in turn,
         x' = M + (R + tol) (x - M) / |x - M|                                          (eq. 3.7)
         with position-based Coulomb friction: the tangential motion since the last step is cancelled
         up to friction x the penetration depth, then projected once more
    4. the normals n_i = (x_u - x_i) x (x_v - x_i), normalised (eq. 3.5), for the next step's wind

Within one direction the links form disjoint chains (sim/gauss_seidel.py), so any order that walks each chain
from its start gives the same result: row-major order here, a wavefront over all chains in the fast kernels.

What it leaves out: the direct solve of the stretch chains (SimParams.direct_chains: the reference always
projects link by link), tethers, tearing, self-collision, the Jacobi and explicit solvers, and colliders
other than the ground and spheres; `reference_step` refuses parameters or colliders that need them.
"""
import dataclasses

import numpy as np
import taichi as ti

from .colliders import Plane, Sphere

LINK_ORDER = (4, 5, 6, 7, 2, 3, 1, 0)
"""Directions of sim/cloth.py (0, 1 stretch; 2, 3 shear; 4, 5 bend; 6, 7 extra ring) in the order they are
relaxed: bend (and ring), shear, then stretch, the links that must hold best last."""

vec2i, vec3, vec4 = ti.types.vector(2, ti.i32), ti.math.vec3, ti.math.vec4


@dataclasses.dataclass
class ClothState:
    """The cloth as the reference reads it: numpy copies, float32 / int32, grid (nx, ny) as in sim/cloth.py.

    x, x_prev: positions x^n and x^{n-1} (nx, ny, 3), metres. normal: unit normals at x^n (nx, ny, 3).
    inv_mass: r_i of eq. 3.4 (nx, ny). active: 1 = simulated, 0 = in a hole. grabbed: 1 = held at grab_target
    (nx, ny, 3). rest: (8, nx, ny) rest length of the link of direction d owned by (i, j); link_on: 1 = that
    link is simulated. dirs: (8, 2) grid offset of each direction.
    """
    x: np.ndarray            # (nx, ny, 3) positions x^n, metres
    x_prev: np.ndarray       # (nx, ny, 3) positions x^{n-1}
    normal: np.ndarray       # (nx, ny, 3) unit normals at x^n (the wind of the next step reads them)
    inv_mass: np.ndarray     # (nx, ny) r_i of eq. 3.4: 0.5, or 0 for a pinned or grabbed particle
    active: np.ndarray       # (nx, ny) 1 = in the simulation, 0 = in a hole
    grabbed: np.ndarray      # (nx, ny) 1 = held at grab_target
    grab_target: np.ndarray  # (nx, ny, 3)
    rest: np.ndarray         # (8, nx, ny) rest length l_ij of the link of direction d owned by (i, j)
    link_on: np.ndarray      # (8, nx, ny) 1 = that link is simulated
    dirs: np.ndarray         # (8, 2) grid offset of each direction (sim/cloth.link_offsets)

    @classmethod
    def of(cls, cloth):
        """A copy of a sim.cloth.Cloth's current state."""
        return cls(*(np.ascontiguousarray(getattr(cloth, f.name).to_numpy()) for f in dataclasses.fields(cls)))

    def copy(self):
        """A deep copy (every array copied)."""
        return ClothState(*(np.array(getattr(self, f.name)) for f in dataclasses.fields(self)))


@ti.func
def _collider_push(p, spheres: ti.template(), n_sph, ground, ground_y, tol):
    """p moved out of the ground (everything below ground_y is solid) and then out of each sphere (eq. 3.7),
    each with the tolerance; returns (new p, the last contact's normal, 0 if none)."""
    n_out = vec3(0.0)
    if ground == 1 and p.y < ground_y + tol:
        p.y = ground_y + tol
        n_out = vec3(0.0, 1.0, 0.0)
    for k in range(n_sph):
        m = spheres[k].xyz
        r = spheres[k].w + tol
        d = p - m
        if d.norm_sqr() < r * r:
            l = d.norm()
            n = vec3(0.0, 1.0, 0.0)
            if l > 1e-9:
                n = d / l
            p = m + r * n
            n_out = n
    return p, n_out


@ti.func
def _normal_of(x: ti.template(), i, j):
    """eq. 3.5's n_i from the next particle along u and along v (the previous one at the last row/column)."""
    nx, ny = x.shape[0], x.shape[1]
    du = vec3(1.0, 0.0, 0.0)
    dv = vec3(0.0, 0.0, -1.0)
    if nx > 1:
        ia = ti.min(i + 1, nx - 1)
        du = x[ia, j] - x[ia - 1, j]
    if ny > 1:
        ja = ti.min(j + 1, ny - 1)
        dv = x[i, ja] - x[i, ja - 1]
    n = du.cross(dv)
    out = vec3(0.0, 1.0, 0.0)
    if n.norm() > 1e-12:
        out = n / n.norm()
    return out


@ti.kernel
def _reference_step(x: ti.types.ndarray(dtype=vec3, ndim=2), x_prev: ti.types.ndarray(dtype=vec3, ndim=2),
                    normal: ti.types.ndarray(dtype=vec3, ndim=2), inv_mass: ti.types.ndarray(dtype=ti.f32, ndim=2),
                    active: ti.types.ndarray(dtype=ti.i32, ndim=2), grabbed: ti.types.ndarray(dtype=ti.i32, ndim=2),
                    grab_target: ti.types.ndarray(dtype=vec3, ndim=2), rest: ti.types.ndarray(dtype=ti.f32, ndim=3),
                    link_on: ti.types.ndarray(dtype=ti.i32, ndim=3), dirs: ti.types.ndarray(dtype=vec2i, ndim=1),
                    link_order: ti.types.ndarray(dtype=ti.i32, ndim=1), spheres: ti.types.ndarray(dtype=vec4, ndim=1),
                    n_sph: ti.i32, ground: ti.i32, ground_y: ti.f32, gravity: vec3, wind_dir: vec3, wind: ti.f32,
                    dt: ti.f32, damp: ti.f32, vmax: ti.f32, alpha_hat: ti.f32, tol: ti.f32, mu: ti.f32,
                    substeps: ti.i32, iterations: ti.i32):
    nx, ny = x.shape[0], x.shape[1]
    ti.loop_config(serialize=True)
    for _ in range(substeps):
        # 1. accelerations (eq. 3.5) and Verlet integration (eq. 3.14)
        for i, j in ti.ndrange(nx, ny):
            if active[i, j] == 1:
                v = (x[i, j] - x_prev[i, j]) * damp
                if v.norm_sqr() > (vmax * dt) ** 2:
                    v *= vmax * dt / v.norm()
                n = normal[i, j]
                a = gravity + wind * n.dot(wind_dir) * n
                x_new = x[i, j]
                if grabbed[i, j] == 1:
                    x_new = grab_target[i, j]
                elif inv_mass[i, j] != 0.0:
                    x_new = x[i, j] + v + a * dt * dt
                x_prev[i, j] = x[i, j]
                x[i, j] = x_new
        for it in range(iterations):
            # 2. distance constraints, one link at a time (eq. 3.3-3.4)
            for k in range(link_order.shape[0]):
                d = link_order[k]
                o = dirs[d]
                for q in range(nx * ny):
                    owner = q
                    if it % 2 == 1:
                        owner = nx * ny - 1 - q
                    i, j = owner // ny, owner % ny
                    if link_on[d, i, j] == 1:
                        ii, jj = i + o[0], j + o[1]
                        ri, rj = inv_mass[i, j], inv_mass[ii, jj]
                        den = ri + rj + alpha_hat
                        delta = x[ii, jj] - x[i, j]
                        l = delta.norm()
                        if den > 0.0 and l > 1e-9:
                            # d / den = (l - l_ij) / (l den) (x_j - x_i)   (eq. 3.3, over r_i + r_j + alpha~)
                            d_den = (l - rest[d, i, j]) / (l * den) * delta
                            x[i, j] = x[i, j] + ri * d_den                              # eq. 3.4
                            x[ii, jj] = x[ii, jj] - rj * d_den
            # 3. collision constraints (eq. 3.7) with friction
            for i, j in ti.ndrange(nx, ny):
                if active[i, j] == 1 and inv_mass[i, j] > 0.0:
                    p = x[i, j]
                    q, n = _collider_push(p, spheres, n_sph, ground, ground_y, tol)
                    if n.norm_sqr() > 0.0:
                        depth = (q - p).norm()
                        moved = q - x_prev[i, j]
                        tang = moved - moved.dot(n) * n
                        if mu > 0.0 and tang.norm() > 1e-12:
                            q -= tang * ti.min(1.0, mu * depth / tang.norm())
                        q2, n2 = _collider_push(q, spheres, n_sph, ground, ground_y, tol)
                        if n2.norm_sqr() > 0.0:
                            q = q2
                        x[i, j] = q
    # 4. the normals, for the next step's wind and for lighting
    ti.loop_config(serialize=True)
    for i, j in ti.ndrange(nx, ny):
        normal[i, j] = _normal_of(x, i, j)


def reference_step(state: ClothState, params, colliders=()) -> ClothState:
    """One fixed step of SimParams `params` (sim/params.py) from `state` with `colliders` (sim/colliders.py
    Sphere and Plane objects); returns the new state (`state` is left as it was). Raises ValueError for what
    the reference leaves out (see the module's docstring): solver jacobi or explicit, tearing, self-collision,
    tethers on a cloth with a pinned or grabbed particle, a collider that is not a Sphere or a Plane."""
    p = params
    if p.solver not in ("gauss-seidel", "xpbd"):
        raise ValueError(f"reference_step: solver must be gauss-seidel or xpbd, got {p.solver!r}")
    if p.tear_threshold > 0 or p.self_collision:
        raise ValueError("reference_step: no tearing or self-collision (set tear_threshold = 0, self_collision off)")
    if p.tethers and bool(((state.inv_mass == 0) & (state.active == 1)).any()):
        raise ValueError("reference_step: no tethers (set tethers off for a cloth with pinned particles)")
    spheres = [c for c in colliders if isinstance(c, Sphere)]
    planes = [c for c in colliders if isinstance(c, Plane)]
    if len(spheres) + len(planes) != len(colliders) or len(planes) > 1:
        raise ValueError("reference_step: colliders must be spheres and at most one ground Plane")
    nx, ny = state.x.shape[:2]
    nsub = p.substeps if p.solver == "xpbd" else 1
    iters = 1 if p.solver == "xpbd" else p.iterations
    dt = p.dt / nsub
    damp = p.damping ** (dt * 100.0)                    # damping is per 1/100 s
    alpha_hat = p.compliance * (p.mass / (nx * ny)) / (2.0 * dt * dt) if p.solver == "xpbd" else 0.0
    r = np.asarray(p.wind_direction, np.float64)
    r = r / np.linalg.norm(r) if np.linalg.norm(r) > 0 else np.zeros(3)
    sph = np.array([list(s.center) + [s.radius] for s in spheres] or [[0.0, 0.0, 0.0, 0.0]], np.float32)
    ndir = state.dirs.shape[0]
    out = state.copy()
    _reference_step(out.x, out.x_prev, out.normal, out.inv_mass, out.active, out.grabbed, out.grab_target,
                    out.rest, out.link_on, out.dirs, np.array([d for d in LINK_ORDER if d < ndir], np.int32),
                    sph, len(spheres), int(bool(planes)), float(planes[0].y) if planes else 0.0,
                    ti.Vector([float(g) for g in p.gravity]), ti.Vector([float(v) for v in r]),
                    float(p.wind_strength), float(dt), float(damp), float(p.speed_limit), float(alpha_hat),
                    float(p.collision_tolerance), float(p.friction), int(nsub), int(iters))
    return out


def reference_steps(state: ClothState, params, colliders=(), n: int = 1) -> ClothState:
    """n fixed steps of reference_step."""
    for _ in range(int(n)):
        state = reference_step(state, params, colliders)
    return state


def constraint_error(state: ClothState) -> float:
    """Sum over the simulated links of (|x_j - x_i| - l_ij)^2, as World.constraint_error (numpy, per direction)."""
    nx, ny = state.x.shape[:2]
    err = 0.0
    for d, (a, b) in enumerate(state.dirs):
        i0, i1 = 0, nx - a                               # owners whose partner (i + a, j + b) is on the grid
        j0, j1 = max(0, -b), ny - max(0, b)
        if i1 <= i0 or j1 <= j0:
            continue
        xi = state.x[i0:i1, j0:j1].astype(np.float64)
        xj = state.x[i0 + a:i1 + a, j0 + b:j1 + b].astype(np.float64)
        on = state.link_on[d, i0:i1, j0:j1] == 1
        l = np.linalg.norm(xj - xi, axis=-1)
        err += float(np.sum((l - state.rest[d, i0:i1, j0:j1])[on] ** 2))
    return err
