"""Per-texel least squares of the thesis (eq. 4.21-4.27) and the robust variant, as Taichi kernels.

Structure used (why one read of the data suffices): per texel the 243x6 system A x = b has rows
    t_c (l_i . n) + t_c a_c = p_ci,       x = (n, a_r, a_g, a_b)                       (eq. 4.22/4.23)
so the normal equations A^T A x = A^T b (eq. 4.25) have the blocks
    nn:  (sum_c t_c^2) L,   L = sum_i l_i l_i^T        (shared by all texels up to the scalar)
    na:  t_c^2 s,           s = sum_i l_i               (shared)
    aa:  N t_c^2                                         (diagonal)
    rhs: sum_c t_c m_c,  m_c = sum_i p_ci l_i;   t_c N T_c
Eliminating a_c (Schur complement) with t = T (the diffuse texture, the mean of the samples, fig. 4.7):
    a_c = 1 - lbar . n          (equal for all channels: the thesis ambient map is grey by construction)
    w C n = sum_c T_c m_c - N w lbar,   w = sum_c T_c^2,  C = L - N lbar lbar^T (shared 3x3)
i.e. n = C^-1 (...)/w: the exact solution of eq. 4.26 with one shared 3x3 inverse, from the 12 running
sums of one pass over the samples. The probe (reconstruction, error per ring, specular map = residual
of the frontal sample, eq. 4.29) runs in the same kernel while the texel's samples are still in cache.
Singular texels (w ~ 0: black; or |n| ~ 0) get n = (0, 0, 0) -> unit normal (0, 0, 1), a = 0, and are counted.

Layout (why): samples are stored texel-major and channel-planar, P[i, j, c, k] (each texel's 81 values of one
channel contiguous), lights planar L[:, k]. Every per-texel loop over the samples then reads unit-stride arrays
with no stores, which LLVM vectorises (8-lane vectors on an AVX host); the per-ring sums run over the whole sample
range with a ring mask per sample (per-ring loops of 1..24 samples would run mostly as scalar remainders).
The old vec3 layout P[i, j, k] (3-strided loads) ran the fit ~2x slower. Per-ring errors are a vector ndarray:
its to_numpy() is ~8x faster than that of a 3-d f32 ndarray (Taichi's generic copy), same (H, W, 8) result.

Kernels take ndarrays (not fields of an instance), so they compile once per process whatever the size.
"""
import numpy as np
import taichi as ti

MAX_RINGS = 8       # Bonn: 6 rings; generic stacks: 15-degree rings 0..90
EPS_W = 1e-8

vec3 = ti.math.vec3
vecR = ti.types.vector(MAX_RINGS, ti.f32)
A1v = ti.types.ndarray(dtype=vec3, ndim=1)
A2v = ti.types.ndarray(dtype=vec3, ndim=2)
A3v = ti.types.ndarray(dtype=vec3, ndim=3)
A1 = ti.types.ndarray(dtype=ti.f32, ndim=1)
A2 = ti.types.ndarray(dtype=ti.f32, ndim=2)
A3 = ti.types.ndarray(dtype=ti.f32, ndim=3)
A2i = ti.types.ndarray(dtype=ti.i32, ndim=2)
A1R = ti.types.ndarray(dtype=vecR, ndim=1)
A2R = ti.types.ndarray(dtype=vecR, ndim=2)
A4 = ti.types.ndarray(dtype=ti.f32, ndim=4)


class BTFFit:
    """Device arrays for one stack (H, W, S samples); `load(stack)`, then `fit_thesis()` or `fit_robust()`."""

    def __init__(self, H, W, S):
        self.H, self.W, self.S = H, W, S
        self.P = ti.ndarray(ti.f32, shape=(H, W, 3, S))  # samples P[i, j, c, k]: texel-major, channel-planar
        self.light = ti.ndarray(vec3, shape=S)
        self.lightp = ti.ndarray(ti.f32, shape=(3, S))    # the same, planar (unit-stride loads in the fit)
        self.half = ti.ndarray(vec3, shape=S)            # h_i = normalize(l_i + v), v = view (frontal: (0, 0, 1))
        self.wuse = ti.ndarray(ti.f32, shape=S)          # 1 = sample enters the fit (--exclude-rings), else 0
        self.ring_onehot = ti.ndarray(vecR, shape=S)     # per-ring sums stay in registers
        self.ring_mask = ti.ndarray(ti.f32, shape=(MAX_RINGS, S))   # the same, planar
        self.T = ti.ndarray(vec3, shape=(H, W))          # diffuse texture (fig. 4.7)
        self.n = ti.ndarray(vec3, shape=(H, W))          # fitted (unnormalised) normal; |n| carries the albedo
        self.amb = ti.ndarray(ti.f32, shape=(H, W))      # ambient a (grey, see above)
        self.spec = ti.ndarray(vec3, shape=(H, W))       # specular map L_specular (signed residual)
        self.singular = ti.ndarray(ti.i32, shape=(H, W))
        self.err_ring = ti.ndarray(vecR, shape=(H, W))   # squared errors per ring (no specular); numpy (H, W, 8)
        self.mse = ti.ndarray(ti.f32, shape=(H, W))      # per-texel MSE without specular (fig. 4.14)
        self.stream_sum = ti.ndarray(vec3, shape=(H, W))
        self.n_rings = 0

    # ---------------------------------------------------------------- host side
    def load(self, stack, use=None):
        """Copy a Stack in (samples must be grouped by ring, as both readers sort them)."""
        assert stack.images.shape[1:3] == (self.H, self.W) and stack.samples == self.S
        self.set_samples(stack.images)
        self.set_lights(stack.lights, stack.rings, use, view_dir=stack.view_dir())

    def set_samples(self, images):
        """images (S, H, W, 3) float32 -> P (the relayout runs in a kernel on the numpy array itself)."""
        assert images.shape == (self.S, self.H, self.W, 3)
        _relayout(np.ascontiguousarray(images, dtype=np.float32), self.P)

    def set_lights(self, lights, rings, use=None, view_dir=(0.0, 0.0, 1.0)):
        lights = np.asarray(lights, np.float64)
        rings = np.asarray(rings)
        use = np.ones(len(lights), bool) if use is None else np.asarray(use, bool)
        h = lights + np.asarray(view_dir, np.float64)          # Blinn half vectors for the camera of this view
        h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-12)
        self.light.from_numpy(lights.astype(np.float32))
        self.lightp.from_numpy(np.ascontiguousarray(lights.T, dtype=np.float32))
        self.half.from_numpy(h.astype(np.float32))
        self.wuse.from_numpy(use.astype(np.float32))
        labels, lo = np.unique(rings, return_index=True)
        order = np.argsort(lo)
        labels, lo = labels[order], lo[order]
        hi = np.append(lo[1:], len(rings))
        if len(labels) > MAX_RINGS or not np.array_equal(np.repeat(labels, hi - lo), rings):
            raise ValueError(f"samples must be grouped into at most {MAX_RINGS} rings")
        oh = np.zeros((len(rings), MAX_RINGS), np.float32)
        for r, (a, b) in enumerate(zip(lo, hi)):
            oh[a:b, r] = 1.0
        self.ring_onehot.from_numpy(oh)
        self.ring_mask.from_numpy(np.ascontiguousarray(oh.T))
        self.n_rings = len(labels)
        self.ring_labels = [int(x) for x in labels]
        lu = lights[use]
        self.N = float(len(lu))
        self.lbar = lu.mean(axis=0)
        C = lu.T @ lu - self.N * np.outer(self.lbar, self.lbar)     # shared 3x3 block (see module doc)
        self.Cinv = np.linalg.inv(C)

    def shared_args(self):
        return (self.N, vec3(*self.lbar.astype(np.float32)), ti.math.mat3(self.Cinv.astype(np.float32).tolist()))

    def fit_thesis(self, frontal: int):
        _fit_thesis(self.P, self.lightp, self.wuse, self.ring_mask, self.T, self.n, self.amb, self.spec,
                    self.singular, self.err_ring, self.mse, *self.shared_args(), int(frontal), self.n_rings)

    def fit_robust(self, frontal: int, iters=10, scale=0.01, shadow_cos=0.05, tukey_c=4.685):
        from fit.robust import fit_robust_kernel     # imports this module

        fit_robust_kernel(self.P, self.light, self.lightp, self.wuse, self.ring_onehot, self.T, self.n, self.amb,
                          self.spec, self.singular, self.err_ring, self.mse, *self.shared_args(), int(frontal),
                          int(iters), float(scale), float(shadow_cos), float(tukey_c))

    def stream_pass(self):
        """Only reads every sample once (the bench's lower bound for the fit)."""
        _stream(self.P, self.stream_sum)


# -------------------------------------------------------------------- kernels
@ti.kernel
def _relayout(src: A4, P: A4):
    """src (S, H, W, 3), the numpy stack itself -> P[i, j, c, k]."""
    for i, j in ti.ndrange(P.shape[0], P.shape[1]):
        for k in range(P.shape[3]):
            for c in ti.static(range(3)):
                P[i, j, c, k] = src[k, i, j, c]


@ti.kernel
def _stream(P: A4, out: A2v):
    for i, j in ti.ndrange(P.shape[0], P.shape[1]):
        acc = vec3(0.0)
        for c in ti.static(range(3)):
            s = 0.0
            for k in range(P.shape[3]):
                s += P[i, j, c, k]
            acc[c] = s
        out[i, j] = acc


@ti.func
def sample(P: ti.template(), i, j, k):
    """Sample k of texel (i, j) as an RGB vector."""
    return vec3(P[i, j, 0, k], P[i, j, 1, k], P[i, j, 2, k])


@ti.func
def _ls_texel(P: ti.template(), L: ti.template(), wuse: ti.template(), i, j, N, lbar, Cinv):
    """eq. 4.21-4.27 for one texel in closed form (structure above). -> (T, n, a, singular)."""
    sp = vec3(0.0)
    mr, mg, mb = vec3(0.0), vec3(0.0), vec3(0.0)
    for k in range(P.shape[3]):
        wk = wuse[k]                      # branch-free: excluded samples weigh 0
        pr, pg, pb = P[i, j, 0, k] * wk, P[i, j, 1, k] * wk, P[i, j, 2, k] * wk
        l = vec3(L[0, k], L[1, k], L[2, k])
        sp += vec3(pr, pg, pb)
        mr += pr * l
        mg += pg * l
        mb += pb * l
    T = sp / N
    w = T.dot(T)
    n = vec3(0.0)
    a = 0.0
    sing = 0
    if w > EPS_W:
        rhs = T[0] * mr + T[1] * mg + T[2] * mb - N * w * lbar
        n = Cinv @ rhs / w
        a = 1.0 - lbar.dot(n)
    else:
        sing = 1
    return T, n, a, sing


@ti.func
def clamp01(x):
    """clamp(x, 0, 1) as compare-selects: one min and one max instruction each (ti.math.clamp adds NaN fix-ups)."""
    y = ti.select(x < 1.0, x, 1.0)
    return ti.select(y > 0.0, y, 0.0)


@ti.func
def guard_singular(n, a, sing):
    """|n| ~ 0 is singular too; singular texels get n = 0, a = 0."""
    if n.norm() < 1e-6:
        sing = 1
    if sing:
        n = vec3(0.0)
        a = 0.0
    return n, a, sing


@ti.kernel
def _fit_thesis(P: A4, L: A2, wuse: A1, mask: A2, Tout: A2v, nout: A2v, aout: A2, spec: A2v, singular: A2i,
                err_ring: A2R, mse: A2, N: ti.f32, lbar: vec3, Cinv: ti.math.mat3, frontal: ti.i32,
                n_rings: ti.template()):
    S = P.shape[3]
    for i, j in ti.ndrange(P.shape[0], P.shape[1]):
        T, n, a, sing = _ls_texel(P, L, wuse, i, j, N, lbar, Cinv)
        n, a, sing = guard_singular(n, a, sing)
        Tout[i, j] = T
        nout[i, j] = n
        aout[i, j] = a
        singular[i, j] = sing
        # probe ("Probe"): reconstruct every sample; squared error of the clipped reconstruction, summed per
        # ring through the ring masks (one vectorised loop over all samples, n_rings accumulators)
        acc = ti.Vector([0.0] * n_rings)
        for k in range(S):
            q = a + n[0] * L[0, k] + n[1] * L[1, k] + n[2] * L[2, k]
            dr = P[i, j, 0, k] - clamp01(T[0] * q)
            dg = P[i, j, 1, k] - clamp01(T[1] * q)
            db = P[i, j, 2, k] - clamp01(T[2] * q)
            e = dr * dr + dg * dg + db * db
            for r in ti.static(range(n_rings)):
                acc[r] += e * mask[r, k]
        er = vecR(0.0)
        for r in ti.static(range(n_rings)):
            er[r] = acc[r]
        err_ring[i, j] = er
        mse[i, j] = er.sum() / (3.0 * S)
        q0 = a + n[0] * L[0, frontal] + n[1] * L[1, frontal] + n[2] * L[2, frontal]
        spec[i, j] = sample(P, i, j, frontal) - T * q0     # eq. 4.29: residual of sample #1
