"""The public cloth benchmark of NVIDIA Warp (`benchmark_cloth`), rebuilt for the peer comparison.

Setup (read from Warp's examples/benchmarks/benchmark_cloth.py, re-implemented here):
a dim x dim grid in the x-z plane at y = 0, spacing 0.1 m, particle mass 0.1 kg, the two
corners of the first row (j = 0, i = 0 and i = dim-1) pinned (inverse mass 0); springs on
the 12-link stencil (stretch (+-1, 0), (0, +-1); both diagonals (+-1, +-1); bend (+-2, 0),
(0, +-2)) with k = 1000 and damping kd = 10 along the spring (f = dir (k c + kd dc/dt),
c = l - l0); gravity (0, -9.81, 0) on free particles; semi-implicit Euler
(v += a dt, x += v dt), 16 substeps per 1/60 s frame, 60 frames; each frame ends with the
positions on the host as a numpy array (what the Warp benchmark returns).

Why our own kernel rather than sim/'s explicit integrator: the simulator's explicit
Euler (eq. 3.1, 3.9-3.10) uses the thesis's scene set-up (damping factor, pins, colliders,
its own link list); the peer benchmark needs Warp's exact spring/damping model and
pins, so both peers run literally the same update here.
"""
import time

import numpy as np
import taichi as ti

SPACING = 0.1
MASS = 0.1
K_SPRING = 1000.0
K_DAMP = 10.0
GRAVITY = -9.81
FPS = 60.0
SUBSTEPS = 16
FRAMES = 60

# The 12-link stencil. Each spring appears from both ends in a gather.
STENCIL = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1), (2, 0), (-2, 0), (0, 2), (0, -2)]
# One end of each spring (for scatter formulations: numpy, Warp).
HALF_STENCIL = [(1, 0), (0, 1), (1, 1), (1, -1), (2, 0), (0, 2)]


def initial_state(dim):
    """Positions (dim, dim, 3), velocities, inverse masses (dim, dim); index [i, j] = (x, z) grid."""
    i, j = np.meshgrid(np.arange(dim), np.arange(dim), indexing="ij")
    x = np.stack([SPACING * i, np.zeros_like(i, dtype=float), SPACING * j], axis=-1).astype(np.float32)
    v = np.zeros_like(x)
    w = np.full((dim, dim), 1.0 / MASS, np.float32)
    w[0, 0] = 0.0
    w[dim - 1, 0] = 0.0
    return x, v, w


def spring_count(dim):
    return sum((dim - abs(a)) * (dim - abs(b)) for a, b in HALF_STENCIL)


LANES = 8                      # one AVX register of f32
PLAN_FRAMES = 3                # frames per mode timed by the plan (see TaichiCloth.plan)
FAR = 1.0e15                   # stand-in position of absent neighbours: finite force, masked to exactly 0
vecL = ti.types.vector(LANES, ti.f32)


@ti.data_oriented
class TaichiCloth:
    """Gather formulation, eight particles per thread in SIMD lanes, no atomics, double-buffered state.

    Layout (why): a field element is a vector of LANES floats of one component; lane l of block
    (i, jb) is particle (i, l * nb + jb), so lanes are nb columns apart. The neighbour (i + a, j + b)
    of every lane is then the same lane of block (i + a, jb + b): one aligned vector load per spring
    end and no shuffles, and LLVM's SLP pass turns each spring into 8-wide AVX arithmetic. Blocks
    jb + b outside 0..nb-1 are ghost blocks holding the lane-shifted copy of the far edge (written
    after each substep); rows outside the grid, columns past dim and lanes past the grid edge hold
    FAR stand-ins and are masked. Each spring is evaluated from both ends (12 per particle): the
    gather needs no scatter, so no atomics and no colouring.
    """

    def __init__(self, dim, substeps=SUBSTEPS, serial=None):
        self.dim = dim
        self.substeps = substeps
        self.serial = None if serial is None else bool(serial)     # None: plan() picks at the first frame
        self.plan_ms = None
        self.nb = nb = max(2, -(-dim // LANES))           # >= 2: ghost blocks reach two columns
        shape, offset = (2, 3, dim + 4, nb + 4), (0, 0, -2, -2)
        self.X = ti.Vector.field(LANES, ti.f32, shape=shape, offset=offset)   # [buffer, xyz, i, jb][lane]
        self.V = ti.Vector.field(LANES, ti.f32, shape=shape, offset=offset)
        self.W = ti.Vector.field(LANES, ti.f32, shape=(dim, nb))             # inverse masses
        self.out = ti.Vector.field(3, ti.f32, shape=(dim, dim))
        self.cur = 0
        self.reset()

    def _to_lanes(self, a, fill):
        """(dim, dim, ...) grid array -> (..., dim, nb, LANES) lane layout (absent columns = fill)."""
        n, nb = self.dim, self.nb
        pad = np.full((n, nb * LANES) + a.shape[2:], fill, np.float32)
        pad[:, :n] = a
        pad = pad.reshape(n, LANES, nb, *a.shape[2:])          # column l * nb + jb
        return np.ascontiguousarray(np.moveaxis(pad, (0, 2, 1), (-3, -2, -1)))

    def reset(self):
        x, v, w = initial_state(self.dim)
        n, nb = self.dim, self.nb
        X = np.full((2, 3, n + 4, nb + 4, LANES), FAR, np.float32)
        X[0, :, 2:n + 2, 2:nb + 2] = self._to_lanes(x, FAR)
        V = np.zeros_like(X)
        V[0, :, 2:n + 2, 2:nb + 2] = self._to_lanes(v, 0.0)
        self.X.from_numpy(X)
        self.V.from_numpy(V)
        self.W.from_numpy(self._to_lanes(w, 0.0))
        self.cur = 0
        self._ghosts(0)

    @ti.func
    def _ghost_blocks(self, d, i, jb):
        """Ghost copies of block jb near an edge: column j - nb of lane l is lane l - 1 (and j + nb is l + 1)."""
        nb = self.nb
        for c in ti.static(range(3)):
            x, v = self.X[d, c, i, jb], self.V[d, c, i, jb]
            if jb >= nb - 2:
                xs, vs = vecL(FAR), vecL(0.0)
                for l in ti.static(range(1, LANES)):
                    xs[l], vs[l] = x[l - 1], v[l - 1]
                self.X[d, c, i, jb - nb], self.V[d, c, i, jb - nb] = xs, vs
            if jb < 2:
                xs, vs = vecL(FAR), vecL(0.0)
                for l in ti.static(range(LANES - 1)):
                    xs[l], vs[l] = x[l + 1], v[l + 1]
                self.X[d, c, i, jb + nb], self.V[d, c, i, jb + nb] = xs, vs

    @ti.kernel
    def _ghosts(self, d: ti.i32):
        for i, k in ti.ndrange(self.dim, 4):
            self._ghost_blocks(d, i, ti.select(k < 2, k, self.nb - 4 + k))

    @ti.func
    def _block(self, s, i, jb, dt):
        """One substep of the LANES particles of block (i, jb): read buffer s, write buffer 1 - s."""
        n, nb = self.dim, self.nb
        d = 1 - s
        col0 = vecL([l for l in range(LANES)]) * nb             # column of lane l in block 0
        x0, x1, x2 = self.X[s, 0, i, jb], self.X[s, 1, i, jb], self.X[s, 2, i, jb]
        v0, v1, v2 = self.V[s, 0, i, jb], self.V[s, 1, i, jb], self.V[s, 2, i, jb]
        f0, f1, f2 = vecL(0.0), vecL(0.0), vecL(0.0)
        for q in ti.static(range(len(STENCIL))):
            a, b = ti.static(STENCIL[q])
            rest = ti.static(SPACING * (a * a + b * b) ** 0.5)
            ia, jn = i + a, jb + b
            col = col0 + (jb + b)
            ok = (col >= 0) & (col < n) & (0 <= ia < n)            # per lane: the neighbour exists
            d0 = x0 - self.X[s, 0, ia, jn]
            d1 = x1 - self.X[s, 1, ia, jn]
            d2 = x2 - self.X[s, 2, ia, jn]
            l2 = d0 * d0 + d1 * d1 + d2 * d2
            inv2 = 1.0 / l2
            li = ti.sqrt(l2) * inv2
            dv = d0 * (v0 - self.V[s, 0, ia, jn]) + d1 * (v1 - self.V[s, 1, ia, jn]) \
                + d2 * (v2 - self.V[s, 2, ia, jn])
            # f = -u (k (l - l0) + kd u.dv) with u = x / l, as -x (k (1 - l0 / l) + kd x.dv / l^2):
            # one square root and one division per spring
            # (select, not a product with 0/1: two stand-ins at one place give 0 * inf)
            mag = ti.select(ok, K_SPRING * (1.0 - rest * li) + K_DAMP * inv2 * dv, 0.0)
            f0 -= d0 * mag
            f1 -= d1 * mag
            f2 -= d2 * mag
        w = self.W[i, jb]
        u0 = v0 + f0 * w * dt                                # semi-implicit Euler; pinned: w = 0, no gravity
        u1 = v1 + (f1 * w + ti.select(w > 0.0, GRAVITY, 0.0)) * dt
        u2 = v2 + f2 * w * dt
        # stores last and in one block: a store between the loads could alias them and stop the vectoriser
        self.X[d, 0, i, jb] = x0 + u0 * dt
        self.X[d, 1, i, jb] = x1 + u1 * dt
        self.X[d, 2, i, jb] = x2 + u2 * dt
        self.V[d, 0, i, jb] = u0
        self.V[d, 1, i, jb] = u1
        self.V[d, 2, i, jb] = u2

    @ti.kernel
    def _substep(self, s: ti.i32, dt: ti.f32):
        for i, jb in ti.ndrange(self.dim, self.nb):             # parallel over blocks
            self._block(s, i, jb, dt)
        for i, k in ti.ndrange(self.dim, 4):                     # second task of the same launch
            self._ghost_blocks(1 - s, i, ti.select(k < 2, k, self.nb - 4 + k))

    @ti.kernel
    def _frame_serial(self, s0: ti.i32, dt: ti.f32, substeps: ti.i32):
        # small grids: one thread, all substeps in one launch (no thread-pool wake-ups per substep)
        ti.loop_config(serialize=True)
        for k in range(substeps):
            s = (s0 + k) % 2
            for i, jb in ti.ndrange(self.dim, self.nb):
                self._block(s, i, jb, dt)
            for i, q in ti.ndrange(self.dim, 4):
                self._ghost_blocks(1 - s, i, ti.select(q < 2, q, self.nb - 4 + q))

    @ti.kernel
    def _gather_out(self, s: ti.i32):
        for i, jb in ti.ndrange(self.dim, self.nb):
            for l in ti.static(range(LANES)):
                j = l * self.nb + jb
                if j < self.dim:
                    self.out[i, j] = ti.Vector([self.X[s, 0, i, jb][l], self.X[s, 1, i, jb][l], self.X[s, 2, i, jb][l]])

    def plan(self, dt=1.0 / FPS):
        """Pick the faster mode on this machine, now: serial (one thread, all substeps in one launch) or parallel
        (all cores, one launch per substep, each waking the thread pool). Which wins depends on the grid size and
        on how free the other cores are, so it is measured (like an FFT plan): after a warm-up frame of each
        (JIT), PLAN_FRAMES frames of each, interleaved; then back to the initial state."""
        ms = {True: [], False: []}
        for rep in range(PLAN_FRAMES + 1):
            for mode in (True, False):
                self.serial = mode
                t0 = time.perf_counter()
                self.frame(dt)
                if rep:
                    ms[mode].append(1e3 * (time.perf_counter() - t0))
        self.plan_ms = {"serial": float(np.median(ms[True])), "parallel": float(np.median(ms[False]))}
        self.serial = self.plan_ms["serial"] <= self.plan_ms["parallel"]
        self.reset()

    def frame(self, dt=1.0 / FPS):
        if self.serial is None:
            self.plan(dt)
        h = dt / self.substeps
        if self.serial:
            self._frame_serial(self.cur, h, self.substeps)
            self.cur = (self.cur + self.substeps) % 2
        else:
            for _ in range(self.substeps):
                self._substep(self.cur, h)
                self.cur = 1 - self.cur
        self._gather_out(self.cur)
        return self.out.to_numpy()


class NumpyCloth:
    """The vectorised numpy a user would write: per spring direction, array slices of the grid
    (no Python loop over particles), forces scattered with in-place slice adds."""

    def __init__(self, dim, substeps=SUBSTEPS):
        self.dim = dim
        self.substeps = substeps
        self.reset()

    def reset(self):
        self.x, self.v, self.w = initial_state(self.dim)
        self.g = np.where(self.w[..., None] > 0, np.array([0.0, GRAVITY, 0.0], np.float32), 0).astype(np.float32)

    @staticmethod
    def _sl(a, b, n):
        """Slices (A, B) with B = A shifted by (a, b) on an n x n grid."""
        def one(o):
            return (slice(0, n - o), slice(o, n)) if o >= 0 else (slice(-o, n), slice(0, n + o))
        (ai, bi), (aj, bj) = one(a), one(b)
        return (ai, aj), (bi, bj)

    def _substep(self, dt):
        x, v, n = self.x, self.v, self.dim
        f = np.zeros_like(x)
        for a, b in HALF_STENCIL:
            A, B = self._sl(a, b, n)
            rest = SPACING * np.hypot(a, b)
            xij = x[A] - x[B]
            vij = v[A] - v[B]
            l = np.sqrt(np.einsum("...k,...k->...", xij, xij))
            d = xij / l[..., None]
            fs = d * (K_SPRING * (l - rest) + K_DAMP * np.einsum("...k,...k->...", d, vij))[..., None]
            f[A] -= fs
            f[B] += fs
        v += (f * self.w[..., None] + self.g) * dt
        x += v * dt

    def frame(self, dt=1.0 / FPS):
        for _ in range(self.substeps):
            self._substep(dt / self.substeps)
        return self.x.copy()
