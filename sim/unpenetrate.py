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

MAX_ROUNDS = 64


def pushes_kernel(c, cs):
    """Kernel(tol): c.delta := nearest-surface push of every active particle (0 outside every collider). It
    closes over the fields of c and cs (World rebuilds it when a collider replaced a field)."""
    @ti.kernel
    def pushes(tol: ti.f32):
        for i, j in c.x:
            c.delta[i, j] = ti.Vector([0.0, 0.0, 0.0])
            if c.active[i, j] == 1:
                q, n = cs.project(c.x[i, j], tol)
                if n.norm_sqr() > 0.0:
                    c.delta[i, j] = q - c.x[i, j]
    return pushes


def _clear_along(cloth, pushes, tol, x0, u, cap):
    """Distance s along u that takes the cloth (start x0) out of every collider, or None past `cap` metres."""
    total = 0.0
    for _ in range(MAX_ROUNDS):
        cloth.x.from_numpy((x0 + total * u).astype(np.float32))
        pushes(float(tol))
        push = cloth.delta.to_numpy().reshape(-1, 3).astype(np.float64)
        size = np.linalg.norm(push, axis=1)
        inside = size > 1e-7
        if not inside.any():
            return total
        total += max(float((push[inside] @ u).max()), 0.25 * float(size.max())) + 1e-6
        if total > cap:
            return None
    return None


def push_out_start(cloth, pushes, tol: float, cap: float = 10.0) -> np.ndarray:
    """Translate the cloth out of every collider (see the module doc); `pushes` = pushes_kernel(cloth, colliders).
    Tries the summed push direction and the six axis directions and takes the shortest translation that clears
    every collider within `cap` metres; if none does, the cloth stays where it is. Returns the translation (3,)."""
    x0 = cloth.x.to_numpy().astype(np.float64)
    pushes(float(tol))
    push = cloth.delta.to_numpy().reshape(-1, 3).astype(np.float64)
    inside = np.linalg.norm(push, axis=1) > 1e-7
    if not inside.any():
        return np.zeros(3)
    dirs = [d for d in np.vstack([np.eye(3), -np.eye(3)])]
    sv = push[inside].sum(0)
    if np.linalg.norm(sv) > 1e-12:
        dirs.insert(0, sv / np.linalg.norm(sv))
    best = None
    for u in dirs:
        s = _clear_along(cloth, pushes, tol, x0, u, cap if best is None else min(cap, best[0]))
        if s is not None and (best is None or s < best[0]):
            best = (s, u)
    t = np.zeros(3) if best is None else best[0] * best[1]
    cloth.x.from_numpy((x0 + t).astype(np.float32))
    cloth.x_prev.copy_from(cloth.x)     # moved, not thrown: the cloth starts at rest
    cloth.delta.fill(0.0)
    cloth.update_normals()
    return t
