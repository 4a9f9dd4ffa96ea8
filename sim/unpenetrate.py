"""A free cloth that starts inside a collider is moved out of it as a whole before the first step.

Projecting each particle to its nearest surface point (sim/colliders.py) is right for a particle that has
just crossed the surface, but a sheet that starts deep inside (a drape placed through the sphere) would be
torn apart into the surface: the links pull the particles back in, the projection pushes them out, and the
cloth never settles. So at the start the whole cloth is translated, rigidly, along one direction u until no
particle is inside a collider any more, the shortest of these ways:

    candidates u: sum_i p_i / |sum_i p_i| and the six axis directions, p_i = q_i - x_i (the push of each
                  penetrating particle to its nearest surface point q_i, tolerance included)
    along each:   x <- x + s u,  s = max_i p_i . u (at least a quarter of the largest push), until clear
    taken:        the candidate with the smallest total distance (none within 10 m: the cloth stays put)

For a sheet through a sphere the in-plane pushes cancel and the summed direction points out through the
nearer side. Pinned cloths are left as they are (their pins fix where they hang).
"""
import numpy as np
import taichi as ti

from .colliders import Box, Cylinder, Plane, Sphere, Terrain

MAX_ROUNDS = 64
CLEAR_MARGIN = 1e-4      # metres beyond the tolerance: what float32 rounding in the kernel cannot cross


def pushes_kernel(c, cs):
    """Kernel(tol, shift, out): out[i, j] := nearest-surface push of every active particle of the cloth moved
    by `shift` (0 outside every collider; the cloth itself is not moved). It closes over the fields of c and
    cs (World rebuilds it when a collider replaced a field)."""
    @ti.kernel
    def pushes(tol: ti.f32, shift: ti.types.vector(3, ti.f32), out: ti.types.ndarray(dtype=ti.f32, ndim=3)):
        for i, j in c.x:
            d = ti.Vector([0.0, 0.0, 0.0])
            if c.active[i, j] == 1:
                p = c.x[i, j] + shift
                q, n = cs.project(p, tol)
                if n.norm_sqr() > 0.0:
                    d = q - p
            for k in ti.static(range(3)):
                out[i, j, k] = d[k]
    return pushes


@ti.kernel
def _translate(c: ti.template(), t: ti.types.vector(3, ti.f32)):
    for i, j in c.x:
        c.x[i, j] += t
        c.x_prev[i, j] = c.x[i, j]      # moved, not thrown: the cloth starts at rest


def _push_at(cloth, pushes, tol, shift):
    out = np.empty((cloth.nx, cloth.ny, 3), np.float32)
    pushes(float(tol), ti.Vector([float(v) for v in shift]), out)
    return out.reshape(-1, 3).astype(np.float64)


def _clear_along(cloth, pushes, tol, u, cap):
    """Distance s along u that takes the cloth out of every collider, or None past `cap` metres."""
    total = 0.0
    for _ in range(MAX_ROUNDS):
        push = _push_at(cloth, pushes, tol, total * u)
        size = np.linalg.norm(push, axis=1)
        inside = size > 1e-7
        if not inside.any():
            return total
        total += max(float((push[inside] @ u).max()), 0.25 * float(size.max())) + 1e-6
        if total > cap:
            return None
    return None


def clear_of(colliders, x, tol: float, margin: float = CLEAR_MARGIN) -> bool:
    """True if every point x (n, 3) lies outside every collider by more than tol + margin (the test of
    sim/colliders.py's projection, in float64 with a margin): then no push is needed and the pushes kernel is
    never built. False means "maybe inside": the kernel decides."""
    x = np.asarray(x, np.float64).reshape(-1, 3)
    r = tol + margin
    for c in colliders:
        if isinstance(c, Plane):
            inside = x[:, 1] < c.y + r
        elif isinstance(c, Sphere):
            inside = np.linalg.norm(x - np.asarray(c.center, np.float64), axis=1) < c.radius + r
        elif isinstance(c, Box):
            lo = np.minimum(c.lo, c.hi) - r
            hi = np.maximum(c.lo, c.hi) + r
            inside = np.all((x > lo) & (x < hi), axis=1)
        elif isinstance(c, Cylinder):
            rho = np.hypot(x[:, 0] - c.center[0], x[:, 2] - c.center[2])
            inside = (rho < c.radius + r) & (x[:, 1] > c.center[1] - r) & (x[:, 1] < c.center[1] + c.height + r)
        elif isinstance(c, Terrain):
            _, gap = c.surface_y(x)                    # local height above the surface (NaN off the map)
            sy = np.linalg.norm(np.asarray(c.model, np.float64)[:3, 1])
            inside = gap < r / max(sy, 1e-9)           # (NaN compares False: off the map is outside)
        else:
            return False
        if np.any(inside):
            return False
    return True


def push_out_start(cloth, pushes, tol: float, cap: float = 10.0) -> np.ndarray:
    """Translate the cloth out of every collider (see the module doc); `pushes` = pushes_kernel(cloth, colliders).
    Tries the summed push direction and the six axis directions and takes the shortest translation that clears
    every collider within `cap` metres; if none does, the cloth stays where it is. Returns the translation (3,)."""
    push = _push_at(cloth, pushes, tol, np.zeros(3))
    inside = np.linalg.norm(push, axis=1) > 1e-7
    if not inside.any():
        return np.zeros(3)
    dirs = [d for d in np.vstack([np.eye(3), -np.eye(3)])]
    sv = push[inside].sum(0)
    if np.linalg.norm(sv) > 1e-12:
        dirs.insert(0, sv / np.linalg.norm(sv))
    best = None
    for u in dirs:
        s = _clear_along(cloth, pushes, tol, u, cap if best is None else min(cap, best[0]))
        if s is not None and (best is None or s < best[0]):
            best = (s, u)
    t = np.zeros(3) if best is None else best[0] * best[1]
    if best is not None:
        _translate(cloth, ti.Vector([float(v) for v in t]))     # a translation: the normals hold
    return t
