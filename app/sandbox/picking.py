"""Mouse picking: the cloth particle under a pixel, by a ray through that pixel.

A parallel kernel tests the ray against every drawn cloth triangle (Moeller–Trumbore, two-sided) and keeps
the nearest distance with a 32-bit atomic_min of its bits (positive f32 distances order like their bit
patterns), a second one the lowest triangle id whose distance (the same arithmetic, so the same bits) is that
one: no race, and no 64-bit atomics (many Vulkan and Metal devices have none). A tiny serial kernel decodes
the winner into the hit point and the nearest corner of its quad.
"""
import numpy as np
import taichi as ti

NO_HIT = np.iinfo(np.int32).max
SWEEP_T, SWEEP_ID = 0, 1


@ti.data_oriented
class Picker:
    def __init__(self):
        self.best_t = ti.field(ti.i32, shape=())              # nearest hit distance, f32 bits (NO_HIT: none)
        self.best_id = ti.field(ti.i32, shape=())             # its triangle (quad·2 + k)
        self.result = ti.Vector.field(4, ti.f32, shape=())   # hit point xyz, t
        self.result_id = ti.field(ti.i32, shape=())           # flat particle id i*ny + j

    @ti.func
    def _tri(self, o, d, a, b, c):
        """Moeller–Trumbore: distance along d and barycentrics (u, v) of the hit, t < 0 if none."""
        e1 = b - a
        e2 = c - a
        p = d.cross(e2)
        det = e1.dot(p)
        t = -1.0
        u = 0.0
        v = 0.0
        if ti.abs(det) > 1e-12:
            inv = 1.0 / det
            s = o - a
            u = s.dot(p) * inv
            q = s.cross(e1)
            v = d.dot(q) * inv
            if u >= -1e-6 and v >= -1e-6 and u + v <= 1.0 + 1e-6:   # edges and vertices count as hits
                t = e2.dot(q) * inv
        return t, u, v

    @ti.kernel
    def _hit_all(self, x: ti.template(), quad_alive: ti.template(), o: ti.types.vector(3, ti.f32),
                 d: ti.types.vector(3, ti.f32), sweep: ti.template()):
        """sweep SWEEP_T: the nearest distance; SWEEP_ID (after it): the lowest triangle id at that distance."""
        if ti.static(sweep == SWEEP_T):
            self.best_t[None] = NO_HIT
        else:
            self.best_id[None] = NO_HIT
        for i, j in quad_alive:
            if quad_alive[i, j] == 1:
                ny1 = quad_alive.shape[1]
                for k in ti.static(range(2)):
                    # the quad's two triangles: (00, 10, 11) and (00, 11, 01)
                    a = x[i, j]
                    b = x[i + 1, j] if k == 0 else x[i + 1, j + 1]
                    c = x[i + 1, j + 1] if k == 0 else x[i, j + 1]
                    t, _u, _v = self._tri(o, d, a, b, c)
                    if t > 1e-6:
                        tb = ti.bit_cast(ti.f32(t), ti.i32)
                        if ti.static(sweep == SWEEP_T):
                            ti.atomic_min(self.best_t[None], tb)
                        elif tb == self.best_t[None]:
                            ti.atomic_min(self.best_id[None], (i * ny1 + j) * 2 + k)

    @ti.kernel
    def _resolve(self, x: ti.template(), o: ti.types.vector(3, ti.f32), d: ti.types.vector(3, ti.f32),
                 ny1: ti.i32):
        # decode, don't re-intersect: a ray through an edge or vertex could round differently a second time
        t = ti.bit_cast(self.best_t[None], ti.f32)
        q = self.best_id[None] // 2
        i = q // ny1
        j = q % ny1
        ny = ny1 + 1
        hit = o + t * d
        # the particle nearest the hit is one of the quad's four corners
        pid = i * ny + j
        best = (x[i, j] - hit).norm_sqr()
        for c in ti.static(range(1, 4)):
            di, dj = c // 2, c % 2
            dd = (x[i + di, j + dj] - hit).norm_sqr()
            if dd < best:
                best = dd
                pid = (i + di) * ny + (j + dj)
        self.result[None] = ti.Vector([hit[0], hit[1], hit[2], t])
        self.result_id[None] = pid

    def pick(self, cloth, origin, direction):
        """Nearest cloth hit along the ray: (particle_id, hit_point np.array(3), t) or None."""
        o = ti.Vector([float(c) for c in origin])
        d = np.asarray(direction, dtype=np.float64)
        d = ti.Vector([float(c) for c in d / np.linalg.norm(d)])
        self._hit_all(cloth.x, cloth.quad_alive, o, d, SWEEP_T)
        if int(self.best_t[None]) == NO_HIT:
            return None
        self._hit_all(cloth.x, cloth.quad_alive, o, d, SWEEP_ID)
        self._resolve(cloth.x, o, d, cloth.quad_alive.shape[1])
        r = self.result[None]
        return int(self.result_id[None]), np.array([r[0], r[1], r[2]], dtype=np.float64), float(r[3])


def ray_plane(origin, direction, point, normal):
    """Intersection of a ray with the plane through `point` with `normal`; None if parallel/behind."""
    o = np.asarray(origin, float)
    d = np.asarray(direction, float)
    n = np.asarray(normal, float)
    den = float(d @ n)
    if abs(den) < 1e-9:
        return None
    t = float((np.asarray(point, float) - o) @ n) / den
    if t <= 0:
        return None
    return o + t * d


def side_ids(pid, nx, ny, active=None):
    """The handle side for a Shift-grab: the grid edge nearest (in grid steps) to particle `pid`."""
    i, j = divmod(int(pid), ny)
    dists = {"i0": i, "i1": nx - 1 - i, "j0": j, "j1": ny - 1 - j}
    edge = min(dists, key=dists.get)
    grid = np.arange(nx * ny, dtype=np.int32).reshape(nx, ny)
    ids = {"i0": grid[0, :], "i1": grid[-1, :], "j0": grid[:, 0], "j1": grid[:, -1]}[edge].copy()
    if active is not None:
        ids = ids[np.asarray(active).reshape(-1)[ids] == 1]
    return ids
