"""Warp (CPU) running the same cloth update as app/bench/peers/warp_cloth_setup.py: the peer itself.

Written the way Warp's own benchmark does it (a spring list, one thread per spring
scattering with atomic adds, then one thread per particle integrating), because that
is the peer's published formulation. Imported only when `warp-lang` is installed
(`pip install -e .[peers]`).
"""
import numpy as np
import warp as wp

from clothlab.app.bench.peers import warp_cloth_setup as pc
from clothlab.app.bench.peers.warp_cloth_setup import FPS, HALF_STENCIL, SUBSTEPS, initial_state

wp.config.quiet = True
K_SPRING = wp.constant(pc.K_SPRING)
K_DAMP = wp.constant(pc.K_DAMP)
GRAVITY = wp.constant(pc.GRAVITY)


@wp.kernel
def _springs(x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), ends: wp.array(dtype=wp.vec2i),
             rest: wp.array(dtype=float), f: wp.array(dtype=wp.vec3)):
    s = wp.tid()
    i = ends[s][0]
    j = ends[s][1]
    xij = x[i] - x[j]
    vij = v[i] - v[j]
    l = wp.length(xij)
    d = xij / l
    fs = d * (K_SPRING * (l - rest[s]) + K_DAMP * wp.dot(d, vij))
    wp.atomic_sub(f, i, fs)
    wp.atomic_add(f, j, fs)


@wp.kernel
def _integrate(x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), f: wp.array(dtype=wp.vec3),
               w: wp.array(dtype=float), dt: float):
    p = wp.tid()
    g = wp.vec3(0.0, 0.0, 0.0)
    if w[p] > 0.0:
        g = wp.vec3(0.0, GRAVITY, 0.0)
    v1 = v[p] + (f[p] * w[p] + g) * dt
    v[p] = v1
    x[p] = x[p] + v1 * dt
    f[p] = wp.vec3(0.0, 0.0, 0.0)


def springs(dim):
    """(S, 2) int32 flat ids (i * dim + j, the project's convention) and rest lengths."""
    ends, rest = [], []
    i, j = np.meshgrid(np.arange(dim), np.arange(dim), indexing="ij")
    for a, b in HALF_STENCIL:
        ok = (i + a >= 0) & (i + a < dim) & (j + b >= 0) & (j + b < dim)
        p = (i * dim + j)[ok]
        q = ((i + a) * dim + (j + b))[ok]
        ends.append(np.stack([p, q], 1))
        rest.append(np.full(len(p), 0.1 * np.hypot(a, b)))
    return np.concatenate(ends).astype(np.int32), np.concatenate(rest).astype(np.float32)


class WarpCloth:
    def __init__(self, dim, substeps=SUBSTEPS, device="cpu"):
        wp.init()
        self.dim, self.substeps, self.device = dim, substeps, device
        e, r = springs(dim)
        self.ends = wp.array(e, dtype=wp.vec2i, device=device)
        self.rest = wp.array(r, dtype=float, device=device)
        self.n_springs = len(r)
        self.reset()

    def reset(self):
        x, v, w = initial_state(self.dim)
        d = self.device
        self.x = wp.array(x.reshape(-1, 3), dtype=wp.vec3, device=d)
        self.v = wp.array(v.reshape(-1, 3), dtype=wp.vec3, device=d)
        self.w = wp.array(w.reshape(-1), dtype=float, device=d)
        self.f = wp.zeros(self.dim * self.dim, dtype=wp.vec3, device=d)

    def frame(self, dt=1.0 / FPS):
        h = dt / self.substeps
        for _ in range(self.substeps):
            wp.launch(_springs, dim=self.n_springs, inputs=[self.x, self.v, self.ends, self.rest, self.f], device=self.device)
            wp.launch(_integrate, dim=self.dim * self.dim, inputs=[self.x, self.v, self.f, self.w, h], device=self.device)
        return self.x.numpy().reshape(self.dim, self.dim, 3)
