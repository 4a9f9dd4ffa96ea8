"""Colliders handled by projection (Jakobsen; docs/theory.md eq. 3.7): a penetrating particle is moved to the
nearest surface point (+ a small tolerance). The Python objects are what the renderer reads; `ColliderSet`
packs them into Taichi fields for the kernels (re-uploaded when an object changes)."""
from dataclasses import dataclass, field

import numpy as np
import taichi as ti

from .errors import SimError

MAX_SPHERES, MAX_BOXES, MAX_CYLINDERS = 4, 16, 16
HEIGHT_TEXEL_MAX = 65535.0
"""Largest height-map texel (a 16-bit image's white): a float image's values are read on the same scale."""


@dataclass
class Sphere:
    """A solid sphere: center (x, y, z) in metres and radius in metres."""
    center: tuple
    radius: float


@dataclass
class Plane:
    """The ground: everything below height y is solid."""
    y: float = 0.0


@dataclass
class Box:
    """Axis-aligned box between corners lo and hi."""
    lo: tuple
    hi: tuple


@dataclass
class Cylinder:
    """Capped cylinder, axis y: center = centre of the base disc (x, y, z), radius and height in metres."""
    center: tuple
    radius: float
    height: float


def terrain_model(origin, size):
    """4x4 terrain-local -> world: local (x, y, z) in [0,1]^3 scaled by size (sx, height, sz), moved to origin."""
    m = np.eye(4)
    m[0, 0], m[1, 1], m[2, 2] = size
    m[:3, 3] = origin
    return m


@dataclass
class Terrain:
    """Height-map terrain: heights (H, W) float32 in [0, 1]; model maps terrain-local -> world
    (local x along columns, z along rows with row 0 at z = 0, y = height value); source: the file the heights
    came from ("" when given as an array)."""
    heights: np.ndarray
    model: np.ndarray = field(default_factory=lambda: np.eye(4))
    source: str = ""

    def __post_init__(self):
        self.heights = np.ascontiguousarray(np.asarray(self.heights, np.float32))
        self.model = np.asarray(self.model, np.float64)

    @property
    def model_inv(self):
        """World -> terrain-local: the inverse of model (4x4 float64)."""
        return np.linalg.inv(self.model)

    @classmethod
    def from_png(cls, path, origin=(0, 0, 0), size=(1, 1, 1)):
        """An image's first channel as heights: 8-bit values / 255, 16-bit (or any value above 255) / 65535.
        Texels must be finite and in 0..HEIGHT_TEXEL_MAX (a float image's NaN, inf or 1e38 is refused:
        SimError naming the file)."""
        from PIL import Image
        img = Image.open(path)
        a = np.asarray(img)
        if a.ndim == 3:
            a = a[..., 0]
        if a.ndim != 2 or a.size == 0:
            raise SimError(f"height map {path}: not a 2-D image")
        af = a.astype(np.float64)
        bad = ~np.isfinite(af) | (af < 0) | (af > HEIGHT_TEXEL_MAX)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise SimError(f"height map {path}: texels must be finite and in 0..{HEIGHT_TEXEL_MAX:g}, "
                           f"got {float(af[r, c]):g} at row {r}, column {c} ({int(bad.sum())} such texels)")
        scale = 65535.0 if a.dtype == np.uint16 or af.max() > 255 else 255.0
        return cls(a.astype(np.float32) / scale, terrain_model(origin, size), str(path))

    def _local_height(self, lx, lz):
        """Bilinear lookup (pixel accurate) of the height value at local (x, z) in [0, 1]; NaN outside."""
        h, w = self.heights.shape
        lx, lz = np.asarray(lx, np.float64), np.asarray(lz, np.float64)
        inside = (lx >= 0) & (lx <= 1) & (lz >= 0) & (lz <= 1)
        fx = np.clip(lx, 0, 1) * (w - 1)
        fz = np.clip(lz, 0, 1) * (h - 1)
        x0 = np.clip(np.floor(fx).astype(int), 0, max(w - 2, 0))
        z0 = np.clip(np.floor(fz).astype(int), 0, max(h - 2, 0))
        x1, z1 = np.minimum(x0 + 1, w - 1), np.minimum(z0 + 1, h - 1)
        tx, tz = fx - x0, fz - z0
        hm = self.heights
        v = (hm[z0, x0] * (1 - tx) + hm[z0, x1] * tx) * (1 - tz) + (hm[z1, x0] * (1 - tx) + hm[z1, x1] * tx) * tz
        return np.where(inside, v, np.nan)

    def surface_y(self, points):
        """World y of the terrain surface straight 'below' each world point (local-y direction); NaN off the map."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        mi = self.model_inv
        loc = p @ mi[:3, :3].T + mi[:3, 3]
        hv = self._local_height(loc[:, 0], loc[:, 2])
        surf = np.stack([loc[:, 0], hv, loc[:, 2]], 1) @ self.model[:3, :3].T + self.model[:3, 3]
        return surf[:, 1], loc[:, 1] - hv

    def height_at(self, x, z):
        """World height of the terrain at world (x, z) for an axis-aligned model (camera following); NaN off the map."""
        y, _ = self.surface_y(np.stack(np.broadcast_arrays(np.asarray(x, float), 0.0, np.asarray(z, float)), -1))
        return y if np.ndim(x) or np.ndim(z) else float(y[0])


@ti.data_oriented
class ColliderSet:
    """Taichi-side copy of a list of colliders (at most one ground plane and one terrain)."""

    @staticmethod
    def flat(kinds):
        """Whether a set of these kinds (ColliderSet.kinds) is only a ground and spheres: project_flat's case."""
        return kinds[1] == 0 and kinds[2] == 0 and kinds[4] == 0

    def __init__(self, colliders, upload: bool = True):
        self.sph = ti.Vector.field(4, ti.f32, shape=MAX_SPHERES)          # centre, radius
        self.box_lo = ti.Vector.field(3, ti.f32, shape=MAX_BOXES)
        self.box_hi = ti.Vector.field(3, ti.f32, shape=MAX_BOXES)
        self.cyl = ti.Vector.field(4, ti.f32, shape=MAX_CYLINDERS)        # base centre, radius
        self.cyl_h = ti.field(ti.f32, shape=MAX_CYLINDERS)
        self.count = ti.field(ti.i32, shape=5)    # spheres, boxes, cylinders, ground?, terrain?
        self.ground_y = ti.field(ti.f32, shape=())
        terr = [c for c in colliders if isinstance(c, Terrain)]
        hshape = terr[0].heights.shape if terr else (2, 2)
        self.heights = ti.field(ti.f32, shape=hshape)
        self.model = ti.Matrix.field(4, 4, ti.f32, shape=())
        self.model_inv = ti.Matrix.field(4, 4, ti.f32, shape=())
        self._sig = None
        self.kinds = (0, 0, 0, 0, 0)   # how many spheres, boxes, cylinders, grounds, terrains were uploaded
        self.generation = 0       # bumped when a field is replaced (kernels that captured the old one rebuild)
        if upload:                # (World uploads when it loads a scene, after declaring its other fields)
            self.upload(colliders)

    @staticmethod
    def _signature(colliders):
        """Copies of every collider's numbers (checked each step: a moved sphere is re-uploaded)."""
        out = []
        for c in colliders:
            if isinstance(c, Terrain):
                out.append(("T", id(c.heights), np.asarray(c.model, np.float64).tobytes()))
            else:   # one level of copying: a list centre mutated in place must still differ
                out.append((type(c),) + tuple(tuple(v) if isinstance(v, (list, tuple, np.ndarray)) else v
                                               for v in vars(c).values()))
        return tuple(out)

    def upload(self, colliders, force=False):
        """Copy a list of colliders into the fields (skipped when they are unchanged, unless force). Refused
        (SimError): more than MAX_SPHERES spheres, MAX_BOXES boxes, MAX_CYLINDERS cylinders, one ground or one
        terrain."""
        sig = self._signature(colliders)
        if sig == self._sig and not force:
            return
        from .errors import SimError
        sph = [c for c in colliders if isinstance(c, Sphere)]
        boxes = [c for c in colliders if isinstance(c, Box)]
        cyls = [c for c in colliders if isinstance(c, Cylinder)]
        planes = [c for c in colliders if isinstance(c, Plane)]
        terr = [c for c in colliders if isinstance(c, Terrain)]
        if len(sph) > MAX_SPHERES or len(boxes) > MAX_BOXES or len(cyls) > MAX_CYLINDERS or len(planes) > 1 or len(terr) > 1:
            raise SimError(f"too many colliders (at most {MAX_SPHERES} spheres, {MAX_BOXES} boxes, "
                            f"{MAX_CYLINDERS} cylinders, one ground, one terrain)")
        # one table, one launch: spheres (centre, radius), boxes (lo, hi), cylinders (base centre, radius,
        # height), then the ground height and the terrain's model and inverse (4 x 4 each)
        sp = np.zeros((MAX_SPHERES, 4), np.float32)
        for k, s in enumerate(sph):
            sp[k, :3], sp[k, 3] = s.center, s.radius
        bx = np.zeros((MAX_BOXES, 6), np.float32)
        for k, b in enumerate(boxes):
            bx[k, :3], bx[k, 3:] = np.minimum(b.lo, b.hi), np.maximum(b.lo, b.hi)
        cy = np.zeros((MAX_CYLINDERS, 5), np.float32)
        for k, c in enumerate(cyls):
            cy[k, :3], cy[k, 3], cy[k, 4] = c.center, c.radius, c.height
        models = np.stack([np.eye(4), np.eye(4)]).astype(np.float32)
        if terr:
            t = terr[0]
            if t.heights.shape != self.heights.shape:
                self.heights = ti.field(ti.f32, shape=t.heights.shape)   # new shape: kernels recompile once
                self.generation += 1                                      # (World rebuilds its step kernels)
            self.heights.from_numpy(t.heights)
            models = np.stack([t.model, np.linalg.inv(t.model)]).astype(np.float32)
        count = np.array([len(sph), len(boxes), len(cyls), len(planes), len(terr)], np.int32)
        self.kinds = tuple(int(k) for k in count)      # (the step kernels compile for the kinds present)
        self._load(sp, bx, cy, np.ascontiguousarray(models), count, planes[0].y if planes else 0.0)
        self._sig = sig

    @ti.kernel
    def _load(self, sp: ti.types.ndarray(dtype=ti.f32, ndim=2), bx: ti.types.ndarray(dtype=ti.f32, ndim=2),
              cy: ti.types.ndarray(dtype=ti.f32, ndim=2), models: ti.types.ndarray(dtype=ti.f32, ndim=3),
              count: ti.types.ndarray(dtype=ti.i32, ndim=1), ground_y: ti.f32):
        self.ground_y[None] = ground_y
        for k in range(5):
            self.count[k] = count[k]
        for k in self.sph:
            self.sph[k] = ti.Vector([sp[k, 0], sp[k, 1], sp[k, 2], sp[k, 3]])
        for k in self.box_lo:
            self.box_lo[k] = ti.Vector([bx[k, 0], bx[k, 1], bx[k, 2]])
            self.box_hi[k] = ti.Vector([bx[k, 3], bx[k, 4], bx[k, 5]])
        for k in self.cyl:
            self.cyl[k] = ti.Vector([cy[k, 0], cy[k, 1], cy[k, 2], cy[k, 3]])
            self.cyl_h[k] = cy[k, 4]
        for r, c in ti.ndrange(4, 4):
            self.model[None][r, c] = models[0, r, c]
            self.model_inv[None][r, c] = models[1, r, c]

    @ti.func
    def terrain_height(self, lx, lz):
        """Bilinear height value at local (x, z) in [0,1] (the terrain lookup of docs/theory.md eq. 3.7); -inf off the map."""
        h = -1e30
        if 0.0 <= lx <= 1.0 and 0.0 <= lz <= 1.0:
            H, W = self.heights.shape[0], self.heights.shape[1]
            fx = lx * (W - 1)
            fz = lz * (H - 1)
            x0 = ti.min(ti.cast(ti.floor(fx), ti.i32), ti.max(W - 2, 0))
            z0 = ti.min(ti.cast(ti.floor(fz), ti.i32), ti.max(H - 2, 0))
            x1 = ti.min(x0 + 1, W - 1)
            z1 = ti.min(z0 + 1, H - 1)
            tx = fx - x0
            tz = fz - z0
            a = self.heights[z0, x0] * (1 - tx) + self.heights[z0, x1] * tx
            b = self.heights[z1, x0] * (1 - tx) + self.heights[z1, x1] * tx
            h = a * (1 - tz) + b * tz
        return h

    @ti.func
    def project(self, p, tol):
        """Move p out of every collider; returns (new p, contact normal or 0)."""
        n_out = ti.Vector([0.0, 0.0, 0.0])
        # ground plane
        if self.count[3] > 0:
            gy = self.ground_y[None] + tol
            if p.y < gy:
                p.y = gy
                n_out = ti.Vector([0.0, 1.0, 0.0])
        # spheres, eq. 3.7: x' = M + r (x - M)/|x - M|, with the tolerance added to r
        for k in range(self.count[0]):
            s = self.sph[k]
            m = ti.Vector([s[0], s[1], s[2]])
            r = s[3] + tol
            d = p - m
            if d.norm_sqr() < r * r:           # (no square root for the particles outside)
                l = d.norm()
                n = ti.Vector([0.0, 1.0, 0.0])
                if l > 1e-9:
                    n = d / l
                p = m + r * n
                n_out = n
        # axis-aligned boxes: out through the nearest face
        for k in range(self.count[1]):
            lo = self.box_lo[k] - tol
            hi = self.box_hi[k] + tol
            if lo.x < p.x < hi.x and lo.y < p.y < hi.y and lo.z < p.z < hi.z:
                best = p.x - lo.x
                axis, to = 0, lo.x
                sgn = -1.0
                for a in ti.static(range(3)):
                    if p[a] - lo[a] < best:
                        best, axis, to, sgn = p[a] - lo[a], a, lo[a], -1.0
                    if hi[a] - p[a] < best:
                        best, axis, to, sgn = hi[a] - p[a], a, hi[a], 1.0
                n = ti.Vector([0.0, 0.0, 0.0])
                for a in ti.static(range(3)):
                    if a == axis:
                        p[a] = to
                        n[a] = sgn
                n_out = n
        # capped cylinders (axis y): out through the side or a cap, whichever is nearer
        for k in range(self.count[2]):
            c = self.cyl[k]
            r = c[3] + tol
            y0 = c[1] - tol
            y1 = c[1] + self.cyl_h[k] + tol
            dx, dz = p.x - c[0], p.z - c[2]
            rho = ti.sqrt(dx * dx + dz * dz)
            if rho < r and y0 < p.y < y1:
                side, top, bot = r - rho, y1 - p.y, p.y - y0
                if side <= top and side <= bot:
                    ux, uz = 1.0, 0.0
                    if rho > 1e-9:
                        ux, uz = dx / rho, dz / rho
                    p.x, p.z = c[0] + r * ux, c[2] + r * uz
                    n_out = ti.Vector([ux, 0.0, uz])
                elif top <= bot:
                    p.y = y1
                    n_out = ti.Vector([0.0, 1.0, 0.0])
                else:
                    p.y = y0
                    n_out = ti.Vector([0.0, -1.0, 0.0])
        # terrain: to terrain space, look the height up, lift, back to world (docs/theory.md eq. 3.7)
        if self.count[4] > 0:
            mi = self.model_inv[None]
            q = mi @ ti.Vector([p.x, p.y, p.z, 1.0])
            h = self.terrain_height(q[0], q[2])
            mm = self.model[None]
            sy = ti.Vector([mm[0, 1], mm[1, 1], mm[2, 1]]).norm()
            tl = tol / ti.max(sy, 1e-9)     # the tolerance in local height units
            if q[1] < h + tl:
                q[1] = h + tl
                w = mm @ q
                p = ti.Vector([w[0], w[1], w[2]])
                n_out = ti.Vector([mm[0, 1], mm[1, 1], mm[2, 1]]) / ti.max(sy, 1e-9)
        return p, n_out

    @ti.func
    def project_flat(self, p, tol, ground: ti.template(), n_sph: ti.template()):
        """project() for a set of only the ground (if `ground`) and the first n_sph spheres (both compile-time),
        without branches: each collider's move is computed for every particle and kept by a select, in
        project's order and with its arithmetic (as vector code a sphere contact may round its last bit
        differently). A loop over a row of particles that calls it runs 8 particles at a time (sim/solver.py)."""
        n_out = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(ground):
            gy = self.ground_y[None] + tol
            below = p.y < gy
            p.y = ti.select(below, gy, p.y)
            n_out = ti.select(below, ti.Vector([0.0, 1.0, 0.0]), n_out)
        for k in ti.static(range(n_sph)):       # eq. 3.7, as in project
            s = self.sph[k]
            m = ti.Vector([s[0], s[1], s[2]])
            r = s[3] + tol
            d = p - m
            inside = d.norm_sqr() < r * r
            l = d.norm()
            n = ti.select(l > 1e-9, d / ti.max(l, 1e-9), ti.Vector([0.0, 1.0, 0.0]))
            p = ti.select(inside, m + r * n, p)
            n_out = ti.select(inside, n, n_out)
        return p, n_out
