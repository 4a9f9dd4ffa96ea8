"""The cloth model (docs/theory.md chapter 3, fig. 3.4): a regular grid of particles and its links, in Taichi fields.

Particle (i, j), i along u, j along v, flat id = i*ny + j. Links are stored per *owning* particle and
direction: link d of particle (i, j) joins it to (i, j) + DIRS[d]. The 12 links of fig. 3.4 per particle
are then 6 owned directions (each link is owned by one of its two ends):

    d  offset     kind                 d  offset     kind
    0  (1, 0)     stretch              4  (k, 0)     bend, distance k
    1  (0, 1)     stretch              5  (0, k)     bend
    2  (1, 1)     shear                6  (k, k)     extra ring (fig. 3.8 right), optional
    3  (1, -1)    shear                7  (k, -k)    extra ring

Rest lengths are measured once from the rest shape (the initial grid) and kept per link.
"""
import numpy as np
import taichi as ti

from .tethers import MAX_TETHERS

NDIR = 8
STRETCH_DIRS = (0, 1)


def link_offsets(bend_distance: int, extra_ring: bool):
    """The eight link directions as grid offsets (stretch x, stretch y, two shear diagonals, then the bend
    links and the ring at distance bend_distance, fig. 3.4/3.8) and which of them are used (the ring only with
    extra_ring) -> (offsets, used)."""
    k = int(bend_distance)
    offs = [(1, 0), (0, 1), (1, 1), (1, -1), (k, 0), (0, k), (k, k), (k, -k)]
    used = [True] * 6 + [bool(extra_ring)] * 2
    return offs, used


class _Spacer:
    """Follows each big field with a small spacer field of varying size. Why: grid fields such as
    64^2 x 12 bytes are exact multiples of 4 KiB, so neighbouring fields would start at equal addresses
    modulo 4 KiB, and a load whose address matches an earlier pending store's modulo 4 KiB waits for it
    (4K aliasing). Measured here: the tear step at 64^2 ~15 % faster, drape a few %."""

    def __init__(self):
        self.fields = []

    def __call__(self, f):
        self.fields.append(ti.field(ti.f32, shape=40 + 16 * (len(self.fields) % 7)))
        return f


@ti.data_oriented
class Cloth:
    """Static model + state of one cloth. `x_rest` (nx, ny, 3) numpy: the rest shape (rest lengths come from it);
    `x_init` the start positions (rest shape + optional jitter); both in world metres."""

    def __init__(self, nx: int, ny: int, x_rest: np.ndarray, x_init: np.ndarray = None,
                 bend_distance: int = 2, extra_ring: bool = False, upload: bool = True):
        self.nx, self.ny = int(nx), int(ny)   # python ints: usable as loop bounds inside kernels
        shape = (self.nx, self.ny)
        self.x_rest_np = np.asarray(x_rest, np.float32).reshape(self.nx, self.ny, 3)
        self.x_init_np = self.x_rest_np.copy() if x_init is None else np.asarray(x_init, np.float32).reshape(self.nx, self.ny, 3)
        sp = self._spacers = _Spacer()
        # vectors are stored SOA (all x, then all y, then all z): only so do LLVM's vector loops run over the
        # grid (sim/gauss_seidel.py "Vector loops"); to_numpy / from_numpy see the same (nx, ny, 3) arrays
        self.x = sp(ti.Vector.field(3, ti.f32, shape=shape, layout=ti.Layout.SOA))
        self.x_prev = sp(ti.Vector.field(3, ti.f32, shape=shape, layout=ti.Layout.SOA))
        self.v = sp(ti.Vector.field(3, ti.f32, shape=shape, layout=ti.Layout.SOA))       # explicit Euler only (Verlet has no velocity)
        self.x_rest = sp(ti.Vector.field(3, ti.f32, shape=shape, layout=ti.Layout.SOA))
        # column-major copy of the positions, for the sweeps of the column directions (sim/gauss_seidel.sweep)
        self.xT = sp(ti.Vector.field(3, ti.f32, shape=(self.ny, self.nx), layout=ti.Layout.SOA))
        self.wT = sp(ti.field(ti.f32, shape=(self.ny, self.nx)))
        self.onT = sp(ti.field(ti.i32, shape=(6, self.ny, self.nx)))     # links d = 1, 5, 2, 3, 6, 7
        self.restT = sp(ti.field(ti.f32, shape=(6, self.ny, self.nx)))
        self.normal = sp(ti.Vector.field(3, ti.f32, shape=shape, layout=ti.Layout.SOA))
        self.inv_mass = sp(ti.field(ti.f32, shape=shape))         # sensitivity r_i of eq. 3.4 (0 = pinned/grabbed)
        self.pinned = sp(ti.field(ti.i32, shape=shape))
        self.grabbed = sp(ti.field(ti.i32, shape=shape))
        self.grab_target = sp(ti.Vector.field(3, ti.f32, shape=shape, layout=ti.Layout.SOA))
        self.active = sp(ti.field(ti.i32, shape=shape))            # 0 = in a hole: left the simulation
        self.quad_alive = sp(ti.field(ti.i32, shape=(max(self.nx - 1, 1), max(self.ny - 1, 1))))
        self.delta = sp(ti.Vector.field(3, ti.f32, shape=shape, layout=ti.Layout.SOA))    # Jacobi / self-collision gather buffer
        self.rest = sp(ti.field(ti.f32, shape=(NDIR,) + shape))     # l_ij per owned link
        self.link_on = sp(ti.field(ti.i32, shape=(NDIR,) + shape))  # 1 = link is simulated now
        self.torn = sp(ti.field(ti.i32, shape=(NDIR,) + shape))    # 1 = broken for good (tearing)
        self.just_torn = sp(ti.field(ti.i32, shape=(2,) + shape))   # stretch links that broke this step
        # scratch of the direct chain solve, indexed [link k, chain m] for rows and columns alike, so that the
        # wavefront's inner loop over chains m reads it contiguously in both directions
        chains = (max(self.nx, self.ny),) * 2
        self.ch_cp = sp(ti.field(ti.f32, shape=chains))
        self.ch_dp = sp(ti.field(ti.f32, shape=chains))
        self.ch_n = sp(ti.Vector.field(3, ti.f32, shape=chains, layout=ti.Layout.SOA))
        self.tether_id = sp(ti.field(ti.i32, shape=(MAX_TETHERS,) + shape))    # anchor of each tether (sim/tethers.py)
        self.tether_len = sp(ti.field(ti.f32, shape=(MAX_TETHERS,) + shape))   # its rest distance L
        self.tether_ax = sp(ti.Vector.field(3, ti.f32, shape=(MAX_TETHERS,) + shape, layout=ti.Layout.SOA))  # its anchor's position
        self.tether_ok = sp(ti.field(ti.i32, shape=(MAX_TETHERS,) + shape))    # 1: it holds with the others (eq. T.2)
        self.rest_spacing_f = ti.field(ti.f32, shape=())
        self.accel = ti.Vector.field(3, ti.f32, shape=2)        # [gravity, unit wind direction r] (eq. 3.5)
        self.step_args = ti.field(ti.f32, shape=16)             # per-step scalars of the solver kernels
        self.dirs = ti.Vector.field(2, ti.i32, shape=NDIR)
        self.dir_used = ti.field(ti.i32, shape=NDIR)
        self.hole_mask = None      # f32 field (W, H) [col, row-from-bottom] while a mask is in effect, else None
        self._mask_field = None
        self.holes_enabled = True
        self._mask_np = None       # (H, W) float32 image rows top-down, 1 = cloth
        self._pins_np = np.zeros(shape, np.int32)
        self.tethers_stale = True  # pins, grabs, mask or rest shape changed: World rebuilds the tethers
        self.bend_distance, self.extra_ring = int(bend_distance), bool(extra_ring)
        if upload:                 # (World loads the state itself, once its other fields exist: see load_state)
            self.load_state(self.x_rest_np, self.x_init_np, bend_distance, extra_ring)

    # ---- set-up -------------------------------------------------------------------------------------
    def load_state(self, x_rest, x_init, bend_distance: int, extra_ring: bool, mask=None, holes: bool = True,
                   pins=()):
        """The whole cloth at once: rest shape (rest lengths), start positions, links (bend distance k, extra
        ring), hole mask, pins; at rest, nothing torn or grabbed. One kernel launch (`_load`): what the
        separate set-up calls below do one field at a time. (Fields declared before a process's next kernel
        launch are allocated together; a launch between declarations makes another allocation, each with its
        own set-up cost, hence `Cloth(..., upload=False)` for an owner that declares more fields first.)"""
        self.x_rest_np = np.asarray(x_rest, np.float32).reshape(self.nx, self.ny, 3)
        self.x_init_np = np.asarray(x_init, np.float32).reshape(self.nx, self.ny, 3)
        self.rest_spacing = self._measure_spacing()
        self.bend_distance, self.extra_ring = int(bend_distance), bool(extra_ring)
        self.holes_enabled = bool(holes)
        self._set_mask_np(mask)
        self._pins_np = self._pin_array(pins)
        self._upload_state()

    def _upload_state(self):
        offs, used = link_offsets(self.bend_distance, self.extra_ring)
        links = np.concatenate([np.array(offs, np.int32), np.array(used, np.int32)[:, None]], 1)
        state = np.ascontiguousarray(np.stack([self._active_np(), self._pins_np]).astype(np.int32))
        self._load(np.ascontiguousarray(self.x_rest_np), np.ascontiguousarray(self.x_init_np), state, links,
                   self.rest_spacing)
        self.tethers_stale = True

    @ti.kernel
    def _load(self, x_rest: ti.types.ndarray(dtype=ti.f32, ndim=3), x_init: ti.types.ndarray(dtype=ti.f32, ndim=3),
              state: ti.types.ndarray(dtype=ti.i32, ndim=3), links: ti.types.ndarray(dtype=ti.i32, ndim=2),
              spacing: ti.f32):
        """state[0] active, state[1] pinned; links[d] = (offset i, offset j, used)."""
        self.rest_spacing_f[None] = spacing
        for d in self.dirs:
            self.dirs[d] = ti.Vector([links[d, 0], links[d, 1]])
            self.dir_used[d] = links[d, 2]
        for i, j in self.x:
            self.x_rest[i, j] = ti.Vector([x_rest[i, j, 0], x_rest[i, j, 1], x_rest[i, j, 2]])
            xi = ti.Vector([x_init[i, j, 0], x_init[i, j, 1], x_init[i, j, 2]])
            self.x[i, j] = xi
            self.x_prev[i, j] = xi
            self.v[i, j] = ti.Vector([0.0, 0.0, 0.0])
            self.delta[i, j] = ti.Vector([0.0, 0.0, 0.0])
            self.grabbed[i, j] = 0
            self.active[i, j] = state[0, i, j]
            self.pinned[i, j] = state[1, i, j]
        for d, i, j in self.torn:
            self.torn[d, i, j] = 0
        for d, i, j in self.just_torn:
            self.just_torn[d, i, j] = 0
        self._measure_rest_loop()
        self._inv_mass_loop()
        self._refresh_links_loops()
        self._normals_loop()

    def set_rest_shape(self, x_rest):
        """Measure the rest lengths from another shape (nx, ny, 3) — e.g. a degenerate one in the fuzz tests."""
        self.x_rest_np = np.asarray(x_rest, np.float32).reshape(self.nx, self.ny, 3)
        self.x_rest.from_numpy(self.x_rest_np)
        self.rest_spacing = self._measure_spacing()
        self.rest_spacing_f[None] = self.rest_spacing
        self.tethers_stale = True
        self.set_links(self.bend_distance, self.extra_ring)

    def _measure_spacing(self) -> float:
        xr = self.x_rest_np
        d = []
        if self.nx > 1:
            d.append(np.linalg.norm(xr[1:, :] - xr[:-1, :], axis=-1).ravel())
        if self.ny > 1:
            d.append(np.linalg.norm(xr[:, 1:] - xr[:, :-1], axis=-1).ravel())
        return float(np.mean(np.concatenate(d))) if d else 0.0

    def set_links(self, bend_distance: int, extra_ring: bool):
        """(Re)build the neighbour pattern: bend distance k and the optional extra ring (fig. 3.4, 3.8).
        Rest lengths come from the rest shape, so a rebuild mid-simulation keeps the cloth's dimensions."""
        self.bend_distance, self.extra_ring = int(bend_distance), bool(extra_ring)
        offs, used = link_offsets(bend_distance, extra_ring)
        self.dirs.from_numpy(np.array(offs, np.int32))
        self.dir_used.from_numpy(np.array(used, np.int32))
        self._measure_rest()
        self.refresh_links()

    @ti.kernel
    def _measure_rest(self):
        self._measure_rest_loop()

    @ti.func
    def _measure_rest_loop(self):
        for d, i, j in self.rest:
            o = self.dirs[d]
            ii, jj = i + o[0], j + o[1]
            self.rest[d, i, j] = -1.0   # -1: no such link (off the grid or ring unused)
            if self.dir_used[d] == 1 and 0 <= ii < self.x.shape[0] and 0 <= jj < self.x.shape[1]:
                self.rest[d, i, j] = (self.x_rest[ii, jj] - self.x_rest[i, j]).norm()
            if d >= 4 and self.rest[d, i, j] >= 0.0:
                self.torn[d, i, j] = 0   # a rebuilt bend/ring link starts whole

    @ti.kernel
    def refresh_links(self):
        """link_on = exists and not torn and both ends in the simulation; quad_alive for the renderer."""
        self._refresh_links_loops()

    @ti.func
    def _refresh_links_loops(self):
        for d, i, j in self.rest:
            o = self.dirs[d]
            on = 0
            if self.rest[d, i, j] >= 0.0 and self.torn[d, i, j] == 0:
                if self.active[i, j] == 1 and self.active[i + o[0], j + o[1]] == 1:
                    on = 1
                    # a bend/ring link must not bridge a hole: every particle on its grid line is needed
                    k = ti.max(ti.abs(o[0]), ti.abs(o[1]))
                    for m in range(1, k):
                        if self.active[i + m * (o[0] // k), j + m * (o[1] // k)] == 0:
                            on = 0
            self.link_on[d, i, j] = on
        for i, j in self.quad_alive:
            self.quad_alive[i, j] = self.quad_ok(i, j)

    @ti.func
    def quad_ok(self, i, j):
        """1 when grid quad (i, j)..(i + 1, j + 1) is drawn: its four particles simulated and its four stretch
        edges and two shear diagonals untorn, else 0 (also past the last row or column); a ti.func."""
        ok = 0
        if i + 1 < self.x.shape[0] and j + 1 < self.x.shape[1]:
            ok = self.active[i, j] * self.active[i + 1, j] * self.active[i, j + 1] * self.active[i + 1, j + 1]
            # its 4 stretch edges and 2 shear diagonals must be whole
            if self.torn[0, i, j] + self.torn[0, i, j + 1] + self.torn[1, i, j] + self.torn[1, i + 1, j] \
                    + self.torn[2, i, j] + self.torn[3, i, j + 1] > 0:
                ok = 0
        return ok

    def reset(self):
        """Back to the start positions; tears mended; pins and hole mask kept; grab released."""
        self._upload_state()      # the same rest shape, links, mask and pins: one launch

    # ---- pins, grabs, holes ----------------------------------------------------------------------------
    def _pin_array(self, ids):
        p = np.zeros(self.nx * self.ny, np.int32)
        ids = np.asarray(list(ids), np.int64).ravel()
        if ids.size and (ids.min() < 0 or ids.max() >= self.nx * self.ny):
            raise ValueError(f"pin ids must be in 0..{self.nx * self.ny - 1}")
        p[ids] = 1
        return p.reshape(self.nx, self.ny)

    def set_pins(self, ids):
        """Pin exactly these particles (flat ids i * ny + j); ids outside the grid are refused (SimError)."""
        self._pins_np = self._pin_array(ids)
        self.pinned.from_numpy(self._pins_np)
        self.refresh_inv_mass()
        self.tethers_stale = True

    @ti.kernel
    def refresh_inv_mass(self):
        """inv_mass from the pins and grabs: 0.5 per free particle (eq. 3.4), 0 for a pinned or grabbed one."""
        self._inv_mass_loop()

    @ti.func
    def _inv_mass_loop(self):
        for i, j in self.inv_mass:
            r = 0.5   # equal masses: r = 0.5 (eq. 3.4)
            if self.pinned[i, j] == 1 or self.grabbed[i, j] == 1:
                r = 0.0
            self.inv_mass[i, j] = r

    def set_mask(self, mask):
        """mask: None (no holes), an (H, W) array in [0, 1] (image rows top-down, 1 = cloth), or a PNG path."""
        self._set_mask_np(mask)
        self._apply_mask()
        self.refresh_links()
        self.tethers_stale = True

    def _set_mask_np(self, mask):
        if mask is not None and not isinstance(mask, np.ndarray):
            from PIL import Image
            img = np.asarray(Image.open(mask).convert("L"), np.float32) / 255.0
            mask = img
        if mask is None:
            self._mask_np = None
        else:
            m = np.asarray(mask, np.float32)
            if m.ndim != 2 or m.shape[0] < 1 or m.shape[1] < 1:
                raise ValueError("hole mask must be a 2-D image")
            self._mask_np = np.clip(m, 0.0, 1.0)
            h, w = m.shape
            if self._mask_field is None or self._mask_field.shape != (w, h):
                self._mask_field = ti.field(ti.f32, shape=(w, h))
            # field is [col, row-from-bottom] (OpenGL uv, see docs/ARCHITECTURE.md)
            self._mask_field.from_numpy(np.ascontiguousarray(self._mask_np[::-1].T))
        on = self._mask_np is not None and self.holes_enabled
        self.hole_mask = self._mask_field if on else None     # what the renderer alpha-tests

    def set_holes_enabled(self, on: bool):
        """Put the hole mask in effect (True) or simulate every particle (False); the links are rebuilt."""
        self.holes_enabled = bool(on)
        self._apply_mask()
        self.refresh_links()
        self.tethers_stale = True

    def _apply_mask(self):
        on = self._mask_np is not None and self.holes_enabled
        self.hole_mask = self._mask_field if on else None     # what the renderer alpha-tests
        self.active.from_numpy(self._active_np())

    def _active_np(self):
        """1 = in the simulation: every particle, or those the hole mask (while in effect) keeps."""
        act = np.ones((self.nx, self.ny), np.int32)
        if self._mask_np is not None and self.holes_enabled:
            h, w = self._mask_np.shape
            u = np.arange(self.nx) / max(self.nx - 1, 1)
            v = np.arange(self.ny) / max(self.ny - 1, 1)
            cols = np.rint(u * (w - 1)).astype(int)
            rows = np.rint((1.0 - v) * (h - 1)).astype(int)   # v up, image rows down
            act = (self._mask_np[rows[None, :], cols[:, None]] >= 0.5).astype(np.int32)
        return act

    # ---- per-step helpers ------------------------------------------------------------------------------
    @ti.func
    def normal_at(self, i, j):
        """n_i = (x_j - x_i) x (x_k - x_i), j = next along u, k = next along v (eq. 3.5; one-sided at the edges).
        At the last row/column the difference is taken backwards, x_i - x_(i-1): as the difference between the
        clamped pair (ia, ia - 1), without a branch, so that LLVM's vector loop runs over the grid."""
        du = ti.Vector([1.0, 0.0, 0.0])
        dv = ti.Vector([0.0, 0.0, -1.0])
        if ti.static(self.nx > 1):
            ia = ti.min(i + 1, self.nx - 1)
            du = self.x[ia, j] - self.x[ia - 1, j]
        if ti.static(self.ny > 1):
            ja = ti.min(j + 1, self.ny - 1)
            dv = self.x[i, ja] - self.x[i, ja - 1]
        n = du.cross(dv)
        ln = n.norm()
        return ti.select(ln > 1e-12, n / ln, ti.Vector([0.0, 1.0, 0.0]))

    @ti.kernel
    def update_normals(self):
        """normal[i, j] = normal_at(i, j) for every particle: the unit grid normal of eq. 3.5 ((0, 1, 0) where it
        is degenerate)."""
        self._normals_loop()

    @ti.func
    def _normals_loop(self):
        for i, j in self.x:
            self.normal[i, j] = self.normal_at(i, j)

    def link_count(self) -> int:
        """Number of links simulated now (all directions, torn and masked ones left out)."""
        return int(self.link_on.to_numpy().sum())

    def stretch_stats(self):
        """(mean %, max %) of |l/l0 - 1| over the simulated stretch links with l0 > 0."""
        x = self.x.to_numpy()
        on = self.link_on.to_numpy()
        rest = self.rest.to_numpy()
        vals = []
        for d, (di, dj) in ((0, (1, 0)), (1, (0, 1))):
            a = x[: self.nx - di, : self.ny - dj]
            b = x[di:, dj:]
            l = np.linalg.norm(b - a, axis=-1)
            l0 = rest[d, : self.nx - di, : self.ny - dj]
            m = (on[d, : self.nx - di, : self.ny - dj] == 1) & (l0 > 1e-9)
            vals.append(np.abs(l[m] / l0[m] - 1.0) * 100.0)
        v = np.concatenate(vals) if vals else np.zeros(0)
        if v.size == 0:
            return 0.0, 0.0
        return float(np.mean(v)), float(np.max(v))
