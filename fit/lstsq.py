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


class BTFFit:
    """Device arrays for one stack (H, W, S samples); `load(stack)`, then `fit_thesis()` or `fit_robust()`."""

    def __init__(self, H, W, S):
        self.H, self.W, self.S = H, W, S
        self.P = ti.ndarray(vec3, shape=(H, W, S))       # samples, texel-major (each texel contiguous)
        self.light = ti.ndarray(vec3, shape=S)
        self.half = ti.ndarray(vec3, shape=S)            # h_i = normalize(l_i + v), v = view (frontal: (0, 0, 1))
        self.wuse = ti.ndarray(ti.f32, shape=S)          # 1 = sample enters the fit (--exclude-rings), else 0
        self.ring_onehot = ti.ndarray(vecR, shape=S)     # per-ring sums stay in registers
        self.T = ti.ndarray(vec3, shape=(H, W))          # diffuse texture (fig. 4.7)
        self.n = ti.ndarray(vec3, shape=(H, W))          # fitted (unnormalised) normal; |n| carries the albedo
        self.amb = ti.ndarray(ti.f32, shape=(H, W))      # ambient a (grey, see above)
        self.spec = ti.ndarray(vec3, shape=(H, W))       # specular map L_specular (signed residual)
        self.singular = ti.ndarray(ti.i32, shape=(H, W))
        self.err_ring = ti.ndarray(ti.f32, shape=(H, W, MAX_RINGS))  # squared errors per ring (no specular)
        self.mse = ti.ndarray(ti.f32, shape=(H, W))      # per-texel MSE without specular (fig. 4.14)
        self.stream_sum = ti.ndarray(vec3, shape=(H, W))
        self.n_rings = 0

    # ---------------------------------------------------------------- host side
    def load(self, stack, use=None):
        """Copy a Stack in (samples must be grouped by ring, as both readers sort them)."""
        assert stack.images.shape[1:3] == (self.H, self.W) and stack.samples == self.S
        self.P.from_numpy(np.ascontiguousarray(stack.images.transpose(1, 2, 0, 3), dtype=np.float32))
        self.set_lights(stack.lights, stack.rings, use, view_dir=stack.view_dir())

    def set_lights(self, lights, rings, use=None, view_dir=(0.0, 0.0, 1.0)):
        lights = np.asarray(lights, np.float64)
        rings = np.asarray(rings)
        use = np.ones(len(lights), bool) if use is None else np.asarray(use, bool)
        h = lights + np.asarray(view_dir, np.float64)          # Blinn half vectors for the camera of this view
        h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-12)
        self.light.from_numpy(lights.astype(np.float32))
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
        self.n_rings = len(labels)
        self.ring_labels = [int(x) for x in labels]
        lu = lights[use]
        self.N = float(len(lu))
        self.lbar = lu.mean(axis=0)
        C = lu.T @ lu - self.N * np.outer(self.lbar, self.lbar)     # shared 3x3 block (see module doc)
        self.Cinv = np.linalg.inv(C)

    def shared_args(self):
        return (self.N, vec3(*self.lbar.astype(np.float32)), ti.math.mat3(self.Cinv.astype(np.float32).tolist()))

    def _run(self, frontal, robust, iters=0, scale=0.0, shadow_cos=0.0, tukey_c=4.685):
        _fit_probe(self.P, self.light, self.wuse, self.ring_onehot, self.T, self.n, self.amb, self.spec,
                   self.singular, self.err_ring, self.mse, *self.shared_args(), int(frontal), robust,
                   int(iters), float(scale), float(shadow_cos), float(tukey_c))

    def fit_thesis(self, frontal: int):
        self._run(frontal, False)

    def fit_robust(self, frontal: int, iters=10, scale=0.01, shadow_cos=0.05, tukey_c=4.685):
        self._run(frontal, True, iters, scale, shadow_cos, tukey_c)

    def stream_pass(self):
        """Only reads every sample once (the bench's lower bound for the fit)."""
        _stream(self.P, self.stream_sum)


# -------------------------------------------------------------------- kernels
@ti.kernel
def _stream(P: A3v, out: A2v):
    for i, j in ti.ndrange(P.shape[0], P.shape[1]):
        acc = vec3(0.0)
        for k in range(P.shape[2]):
            acc += P[i, j, k]
        out[i, j] = acc


@ti.func
def _ls_texel(P: ti.template(), light: ti.template(), wuse: ti.template(), i, j, N, lbar, Cinv):
    """eq. 4.21-4.27 for one texel in closed form (structure above). -> (T, n, a, singular)."""
    sp = vec3(0.0)
    mr, mg, mb = vec3(0.0), vec3(0.0), vec3(0.0)
    for k in range(P.shape[2]):
        p = P[i, j, k] * wuse[k]          # branch-free: excluded samples weigh 0
        l = light[k]
        sp += p
        mr += p[0] * l
        mg += p[1] * l
        mb += p[2] * l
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
def _median_abs_residual(P: ti.template(), light: ti.template(), wuse: ti.template(), i, j, T, w, n, a, nn,
                         shadow_cos):
    """Median of |q_k - a - n.l_k| over the lit samples, by bisection on the value (no local arrays, no sort)."""
    rmax = 0.0
    cnt = 0
    for k in range(P.shape[2]):
        nl = n.dot(light[k])
        if wuse[k] > 0.0 and nl >= shadow_cos * nn:
            rmax = ti.max(rmax, ti.abs(T.dot(P[i, j, k]) / w - a - nl))
            cnt += 1
    lo, hi = 0.0, rmax
    for _ in range(12):                   # rmax / 4096: plenty for a scale estimate
        mid = 0.5 * (lo + hi)
        below = 0
        for k in range(P.shape[2]):
            nl = n.dot(light[k])
            if wuse[k] > 0.0 and nl >= shadow_cos * nn:
                if ti.abs(T.dot(P[i, j, k]) / w - a - nl) <= mid:
                    below += 1
        if 2 * below >= cnt:
            hi = mid
        else:
            lo = mid
    return hi


@ti.func
def _irls_texel(P: ti.template(), light: ti.template(), wuse: ti.template(), i, j, T, n0, a0, iters, scale,
                shadow_cos, tukey_c):
    """Robust refit of q_k = a + max(n . l_k, 0), q = T . p / |T|^2 (mean 1; the thesis LS is exactly the plain
    regression of q on (1, l)). Samples predicted in attached shadow (n . l < shadow_cos |n|) get weight 0
    (max() restored); the rest Tukey biweights with c = tukey_c sigma, sigma = 1.4826 MAD of the residuals
    (at least `scale`), which reject cast shadows (r << 0) and highlights (r >> 0). One weighted 4x4
    normal-equation solve per iteration."""
    w = T.dot(T)
    n, a = n0, a0
    sigma = scale
    for it in range(iters):
        nn = n.norm()
        if it < 3:                        # the scale settles in a few steps; later steps only reweight
            sigma = ti.max(1.4826 * _median_abs_residual(P, light, wuse, i, j, T, w, n, a, nn, shadow_cos), scale)
        c = tukey_c * sigma
        M = ti.math.mat4(0.0)
        rhs = ti.math.vec4(0.0)
        for k in range(P.shape[2]):
            l = light[k]
            nl = n.dot(l)
            if wuse[k] > 0.0 and nl >= shadow_cos * nn:
                q = T.dot(P[i, j, k]) / w
                r = (q - a - nl) / c
                if ti.abs(r) < 1.0:
                    wt = (1.0 - r * r) ** 2
                    x = ti.math.vec4(1.0, l[0], l[1], l[2])
                    M += wt * x.outer_product(x)
                    rhs += wt * q * x
        if ti.abs(M.determinant()) > 1e-10:
            sol = M.inverse() @ rhs
            a = sol[0]
            n = vec3(sol[1], sol[2], sol[3])
    return n, a


@ti.kernel
def _fit_probe(P: A3v, light: A1v, wuse: A1, onehot: A1R, Tout: A2v, nout: A2v, aout: A2, spec: A2v, singular: A2i,
               err_ring: A3, mse: A2, N: ti.f32, lbar: vec3, Cinv: ti.math.mat3, frontal: ti.i32,
               robust: ti.template(), iters: ti.i32, scale: ti.f32, shadow_cos: ti.f32, tukey_c: ti.f32):
    S = P.shape[2]
    for i, j in ti.ndrange(P.shape[0], P.shape[1]):
        T, n, a, sing = _ls_texel(P, light, wuse, i, j, N, lbar, Cinv)
        if ti.static(robust):
            if not sing:
                n, a = _irls_texel(P, light, wuse, i, j, T, n, a, iters, scale, shadow_cos, tukey_c)
        if n.norm() < 1e-6:
            sing = 1
        if sing:
            n = vec3(0.0)
            a = 0.0
        Tout[i, j] = T
        nout[i, j] = n
        aout[i, j] = a
        singular[i, j] = sing
        # probe ("Probe"): reconstruct every sample; squared error of the clipped reconstruction, summed per
        # ring through a one-hot vector so the loop stays branch-free and in registers
        acc = vecR(0.0)
        for k in range(S):
            nl = n.dot(light[k])
            if ti.static(robust):
                nl = ti.max(nl, 0.0)
            d = P[i, j, k] - ti.math.clamp(T * (a + nl), 0.0, 1.0)
            acc += d.dot(d) * onehot[k]
        for r in ti.static(range(MAX_RINGS)):
            err_ring[i, j, r] = acc[r]
        mse[i, j] = acc.sum() / (3.0 * S)
        nl0 = n.dot(light[frontal])
        if ti.static(robust):
            nl0 = ti.max(nl0, 0.0)
        spec[i, j] = P[i, j, frontal] - T * (a + nl0)     # eq. 4.29: residual of sample #1
