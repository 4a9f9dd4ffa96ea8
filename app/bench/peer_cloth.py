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


@ti.data_oriented
class TaichiCloth:
    """Gather formulation: one thread per particle sums its 12 springs (no atomics),
    writing the next state into a second buffer (double buffering instead of atomics)."""

    def __init__(self, dim, substeps=SUBSTEPS):
        self.dim = dim
        self.substeps = substeps
        self.x = [ti.Vector.field(3, ti.f32, shape=(dim, dim)) for _ in range(2)]
        self.v = [ti.Vector.field(3, ti.f32, shape=(dim, dim)) for _ in range(2)]
        self.w = ti.field(ti.f32, shape=(dim, dim))
        self.reset()

    def reset(self):
        x, v, w = initial_state(self.dim)
        self.x[0].from_numpy(x)
        self.v[0].from_numpy(v)
        self.w.from_numpy(w)

    @ti.func
    def _spring_force(self, xi, vi, xj, vj, rest):
        xij = xi - xj
        l2 = xij.dot(xij)
        li = ti.rsqrt(l2)
        d = xij * li
        return -d * (K_SPRING * (l2 * li - rest) + K_DAMP * d.dot(vi - vj))

    @ti.kernel
    def _substep(self, xs: ti.template(), vs: ti.template(), xd: ti.template(), vd: ti.template(), dt: ti.f32):
        n = self.dim
        for i, j in ti.ndrange(n, n):
            xi = xs[i, j]
            vi = vs[i, j]
            f = ti.Vector([0.0, 0.0, 0.0])
            if 2 <= i < n - 2 and 2 <= j < n - 2:
                # interior: straight-line code, no bounds tests (most particles)
                for s in ti.static(range(len(STENCIL))):
                    a, b = ti.static(STENCIL[s])
                    f += self._spring_force(xi, vi, xs[i + a, j + b], vs[i + a, j + b],
                                            ti.static(SPACING * (a * a + b * b) ** 0.5))
            else:
                for s in ti.static(range(len(STENCIL))):
                    a, b = ti.static(STENCIL[s])
                    ni, nj = i + a, j + b
                    if 0 <= ni < n and 0 <= nj < n:
                        f += self._spring_force(xi, vi, xs[ni, nj], vs[ni, nj],
                                                ti.static(SPACING * (a * a + b * b) ** 0.5))
            wi = self.w[i, j]
            g = ti.Vector([0.0, ti.select(wi > 0.0, GRAVITY, 0.0), 0.0])  # pinned: kinematic
            v1 = vi + (f * wi + g) * dt
            vd[i, j] = v1
            xd[i, j] = xi + v1 * dt

    def frame(self, dt=1.0 / FPS):
        # Ping-pong 0 -> 1 -> 0: two compiled instances of one substep kernel (unrolling all
        # 16 substeps into one launch saves ~0.2 ms of launches but costs minutes of JIT).
        assert self.substeps % 2 == 0
        h = dt / self.substeps
        x, v = self.x, self.v
        for _ in range(self.substeps // 2):
            self._substep(x[0], v[0], x[1], v[1], h)
            self._substep(x[1], v[1], x[0], v[0], h)
        return x[0].to_numpy()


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
