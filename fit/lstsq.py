"""`BTFFit`: the device arrays of one stack, and the per-texel least squares of the thesis (eq. 4.21-4.27) as
Taichi kernels; it also drives the robust kernels (fit.robust_trimmed, fit.robust) and the refit of texels with
clipped samples (fit.lstsq_clipped).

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
sums of one pass over the samples (sum_c T_c m_c = sum_i (T . p_i) l_i: fit.lstsq_rings sums it that way).
The probe (reconstruction, squared error per ring) runs in the same kernel while the texel's samples are still
in cache: here (_fit_thesis, "exact") by reconstructing every sample; in fit.lstsq_rings, the default path, in
closed form per ring wherever nothing can clip. The specular map (residual of the frontal sample, eq. 4.29) is
BTFFit.specular_map(), the specular stage's first step.
Singular texels (w ~ 0: black; or |n| ~ 0) get n = (0, 0, 0) -> unit normal (0, 0, 1), a = 0, and are counted.

Layout (why): samples are stored in texel blocks, P[i, jb, c, k] = a vector of 8 floats: channel c of sample k
for the eight texels j = 8 jb .. 8 jb + 7 of row i (one AVX register). The thesis fit and the stream pass update
eight texels per thread with 8-wide arithmetic in every lane (no horizontal sums, no per-texel loop overhead:
those were half of the time of the texel-major layout), and so do the clipped-sample refit and the trimmed robust
fit (fit.robust_trimmed); per-texel kernels (ls-irls, specular) read one lane with `sample()`. Per-ring errors
are a vector ndarray: its to_numpy() is ~8x faster than that of a 3-d f32 ndarray (Taichi's generic copy), same
(H, W, 8) result. Columns past W in the last block hold zeros and are not written.

Kernels take ndarrays (not fields of an instance), so they compile once per process whatever the size.
"""
import numpy as np
import taichi as ti

from . import lobe
from . import lstsq_clipped
from . import lstsq_rings
from . import loop_steer
from . import robust
from . import robust_trimmed
from .kernel_types import (A1, A1d, A1i, A2, A2R, A2i, A2v, A4, AP, CLIP_HI, CLIP_LO, EPS_W, LANES, MAX_RINGS,
                              A1v, clamp01, sample, store_clipped, store_lanes, vec3, vecP, vecR)


class BTFFit:
    """Device arrays for one stack (H, W, S samples); `load(stack)`, then `fit_thesis()`, `fit_trimmed()` or
    `fit_robust()`."""

    def __init__(self, H, W, S):
        self.H, self.W, self.S = H, W, S
        self.nb = -(-W // LANES)
        self.P = ti.ndarray(vecP, shape=(H, self.nb, 3, S))   # samples, texel blocks (module doc)
        self.ring_range = ti.ndarray(ti.i32, shape=MAX_RINGS + 1)  # samples of ring r: [lo[r], lo[r + 1])
        self.nxt = ti.ndarray(ti.i32, shape=S + 1)         # next sample that enters the fit (_channel_sums)
        self.ring_tot = ti.ndarray(ti.f64, shape=MAX_RINGS)   # per-ring errors summed over all texels (thesis)
        self.ring_table = None                              # fit.lstsq_rings.ring_stats, when use is ring-aligned
        self.cf_tau = 1e-4                                   # closed form where E_r >= cf_tau C_r (fit.lstsq_rings)
        self.light = ti.ndarray(vec3, shape=S)
        self.lightp = ti.ndarray(ti.f32, shape=(3, S))    # the same, planar (unit-stride loads in the fit)
        self.light4 = ti.ndarray(ti.math.vec4, shape=S)   # the same, padded to 4 (one address per sample)
        self.half = ti.ndarray(vec3, shape=S)            # h_i = normalize(l_i + v), v = view (frontal: (0, 0, 1))
        self.wuse = ti.ndarray(ti.f32, shape=S)          # 1 = sample enters the fit (--exclude-rings), else 0
        self.qscratch = None                             # fit.robust_trimmed's q_k (H, nb, S) of 8-vectors
        self.lightq = ti.ndarray(ti.f32, shape=(robust_trimmed.LQ_ROWS, S))   # l, l l^T, use (fit.robust_trimmed)
        self.ring_onehot = ti.ndarray(vecR, shape=S)     # per-ring sums stay in registers
        self.T = ti.ndarray(vec3, shape=(H, W))          # diffuse texture (fig. 4.7)
        self.n = ti.ndarray(vec3, shape=(H, W))          # fitted (unnormalised) normal; |n| carries the albedo
        self.amb = ti.ndarray(ti.f32, shape=(H, W))      # ambient a (grey, see above)
        self.spec = ti.ndarray(vec3, shape=(H, W))       # specular map L_specular (signed residual): specular_map()
        self._spec_of = None                             # (frontal sample, robust) of the last fit
        self.spec_ready = False                          # spec belongs to the last fit (specular_map() ran)
        self.singular = ti.ndarray(ti.i32, shape=(H, W))
        self.nclip = ti.ndarray(ti.i32, shape=(H, W))    # clipped samples of each texel (fit.kernel_types)
        self.unusable = ti.ndarray(ti.i32, shape=(H, W))  # 1: fewer than min_usable usable samples (or no geometry)
        self.min_usable = min(6, S)                      # a texel needs this many unclipped samples
        self.inv_intensity = ti.ndarray(vec3, shape=S)   # 1 / per-light RGB intensity, applied on load
        self.err_ring = ti.ndarray(vecR, shape=(H, W))   # squared errors per ring (no specular); numpy (H, W, 8):
        #                                                  exact and robust paths; the closed-form path sums blocks:
        self.err_blk = ti.ndarray(vecR, shape=(H, self.nb))  # per-ring errors summed over each block of 8 texels
        self.err_cblk = ti.ndarray(vecR, shape=(H, self.nb))  # the same for the texels fit.lstsq_clipped refits
        self._sums = "texels"                            # where ring_sums() reads the last fit's errors
        self.mse = ti.ndarray(ti.f32, shape=(H, W))      # per-texel MSE without specular (fig. 4.14)
        self.stream_sum = ti.ndarray(vec3, shape=(H, W))
        self.n_rings = 0
        self.steer = loop_steer.STEER                    # loop idioms of the block kernels (fit.loop_steer)

    # ---------------------------------------------------------------- host side
    def load(self, stack, use=None):
        """Copy a Stack in (samples must be grouped by ring, as both readers sort them)."""
        assert stack.images.shape[1:3] == (self.H, self.W) and stack.samples == self.S
        self.set_samples(stack.images, getattr(stack, "intensity", None))
        self.set_lights(stack.lights, stack.rings, use, view_dir=stack.view_dir())

    def set_samples(self, images, intensity=None):
        """images (S, H, W, 3) float32 -> P (the relayout runs in a kernel on the numpy array itself). Clipped
        samples (saturated, black, not finite: fit.kernel_types) are marked there; the others are divided by the
        light's intensity (default 1; (S,) one per light, or (S, 3) one RGB triple per light)."""
        assert images.shape == (self.S, self.H, self.W, 3)
        inv = np.ones((self.S, 3)) if intensity is None else 1.0 / np.asarray(intensity, np.float64)
        inv = np.broadcast_to(inv.reshape(self.S, -1), (self.S, 3))
        self.inv_intensity.from_numpy(np.ascontiguousarray(inv, dtype=np.float32))
        _relayout(np.ascontiguousarray(images, dtype=np.float32), self.inv_intensity, self.P)

    def set_lights(self, lights, rings, use=None, view_dir=(0.0, 0.0, 1.0)):
        """The light directions (S, 3), ring labels (S,), which samples enter the fit (use, default all) and
        the view direction (for the half vectors): the shared 3x3 block of the module doc and the tables the
        kernels read. `separable` is False where the used lights cannot separate normal and ambient."""
        lights = np.asarray(lights, np.float64)
        rings = np.asarray(rings)
        use = np.ones(len(lights), bool) if use is None else np.asarray(use, bool)
        h = lights + np.asarray(view_dir, np.float64)          # Blinn half vectors for the camera of this view
        h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-12)
        self.light.from_numpy(lights.astype(np.float32))
        self.lightp.from_numpy(np.ascontiguousarray(lights.T, dtype=np.float32))
        self.light4.from_numpy(np.concatenate([lights, np.zeros((len(lights), 1))], axis=1).astype(np.float32))
        self.half.from_numpy(h.astype(np.float32))
        self.wuse.from_numpy(use.astype(np.float32))
        self.lightq.from_numpy(robust_trimmed.light_table(lights, use))
        used = np.flatnonzero(use)
        nxt = np.full(len(use) + 1, len(use), np.int32)          # k -> first used sample after k; [S] -> first
        nxt[len(use)] = used[0] if len(used) else len(use)
        for a, b in zip(used[:-1], used[1:]):
            nxt[a] = b
        self.nxt.from_numpy(nxt)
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
        rr = np.full(MAX_RINGS + 1, len(rings), np.int32)
        rr[:len(lo)] = lo
        self.ring_range.from_numpy(rr)
        self.n_rings = len(labels)
        self.ring_labels = [int(x) for x in labels]
        self.ring_table = None
        if lstsq_rings.ring_aligned(use, rings):
            self.ring_table = ti.ndarray(ti.f32, shape=(MAX_RINGS, lstsq_rings.RS))
            self.ring_table.from_numpy(lstsq_rings.ring_stats(lights, rings, use))
        lu = lights[use]
        self.N = float(len(lu))
        self.lbar = lu.mean(axis=0)
        C = lu.T @ lu - self.N * np.outer(self.lbar, self.lbar)     # shared 3x3 block (see module doc)
        # fewer than 4 lights, or all on one cone: normal and ambient cannot be separated (thesis refused upstream)
        self.separable = bool(np.linalg.matrix_rank(C, tol=1e-9 * max(np.trace(C), 1e-30)) == 3)
        self.Cinv = np.linalg.inv(C) if self.separable else np.zeros((3, 3))

    def shared_args(self):
        """(N, lbar, C^-1) of the used lights (module doc), as the kernels take them."""
        return (self.N, vec3(*self.lbar.astype(np.float32)), ti.math.mat3(self.Cinv.astype(np.float32).tolist()))

    def fit_thesis(self, frontal: int, exact: bool = False):
        """eq. 4.21-4.27 and the probe. Per-ring errors in closed form (fit.lstsq_rings) where `use` is constant on
        each ring; `exact=True` (or any other mask) reconstructs every sample instead. Both give the same maps.
        The specular map is specular_map()'s (the specular stage calls it)."""
        self._spec_of, self.spec_ready, self._sums = (int(frontal), False), False, "totals"
        if self.ring_table is not None and not exact:
            lstsq_rings.fit_thesis_rings(self.P, self.lightp, self.light4, self.ring_range, self.ring_table, self.T,
                                         self.n, self.amb, self.singular, self.nclip, self.err_blk, self.mse,
                                         *self.shared_args(), 1, loop_steer.OPAQUE, float(self.cf_tau), self.n_rings,
                                         self.steer)
            lstsq_rings.sum_blocks(self.err_blk, self.ring_tot)
        else:
            _fit_thesis(self.P, self.lightp, self.nxt, self.ring_range, self.ring_tot, self.T, self.n,
                        self.amb, self.singular, self.nclip, self.err_ring, self.mse, *self.shared_args(),
                        loop_steer.OPAQUE, self.n_rings, self.steer)
        # texels with clipped samples: the same least squares over their usable samples only
        lstsq_clipped.fit_clipped_blocks(self.P, self.lightp, self.wuse, self.ring_range, self.nclip, self.T, self.n,
                                         self.amb, self.singular, self.unusable, self.err_ring, self.err_cblk,
                                         self.mse, int(self.min_usable), 1, loop_steer.OPAQUE, self.n_rings,
                                         self.steer)
        lstsq_clipped.add_clipped_errors(self.err_cblk, self.ring_tot)

    def ring_sums(self):
        """Squared errors of the last fit (thesis or robust) summed over all texels, per ring: float64 (MAX_RINGS,)."""
        if self._sums == "totals":
            return self.ring_tot.to_numpy()
        return self.err_ring.to_numpy().reshape(-1, MAX_RINGS).sum(axis=0, dtype=np.float64)

    def fit_robust(self, frontal: int, iters=10, scale=0.01, shadow_cos=0.05, tukey_c=4.685):
        """IRLS with max() restored from the thesis LS start of each texel (`ls-irls`: fit.robust)."""
        self._spec_of, self.spec_ready, self._sums = (int(frontal), True), False, "texels"
        robust.fit_robust_kernel(self.P, self.light, self.lightp, self.wuse, self.ring_onehot, self.T, self.n,
                                 self.amb, self.singular, self.unusable, self.nclip, self.err_ring, self.mse,
                                 *self.shared_args(),
                                 int(iters), float(scale), float(shadow_cos), float(tukey_c), int(self.min_usable))

    def fit_trimmed(self, frontal: int, trim=(0.3, 0.3), irls_iters=0, ambient=True, scale=0.01, shadow_cos=0.05,
                    tukey_c=robust_trimmed.TUKEY_C):
        """Rank-trimmed least squares per texel, then `irls_iters` IRLS steps with max() restored (fit.robust_trimmed);
        ambient=False holds a at 0."""
        self._spec_of, self.spec_ready, self._sums = (int(frontal), True), False, "texels"
        if self.qscratch is None:                     # q_k per block (fit.robust_trimmed), made on first use
            self.qscratch = ti.ndarray(vecP, shape=(self.H, self.nb, self.S))
        robust_trimmed.fit_trimmed_blocks(self.P, self.qscratch, self.lightq, self.ring_range, self.T, self.n,
                                          self.amb, self.singular, self.unusable, self.nclip, self.err_ring, self.mse,
                                          float(trim[0]), float(trim[1]), int(irls_iters), int(bool(ambient)),
                                          float(scale), float(shadow_cos), float(tukey_c), int(self.min_usable),
                                          loop_steer.OPAQUE, self.n_rings, robust_trimmed.MAD_STEPS, self.steer)

    def refit_with_lobe(self, kmax, ambient=True):
        """After a robust fit: the normals, then a and |n|, refitted with the specular lobe modelled, the exponent by
        least squares (fit.robust_lobe, fit.lobe, eq. L.1-L.3). -> that exponent."""
        if self._spec_of is None or not self._spec_of[1]:
            raise RuntimeError("BTFFit.refit_with_lobe: run fit_trimmed() or fit_robust() first")
        self.spec_ready = False
        if self.qscratch is None:                     # per-sample scratch of the refit (fit.robust_lobe)
            self.qscratch = ti.ndarray(vecP, shape=(self.H, self.nb, self.S))
        return lobe.refit_with_lobe(self, kmax, ambient)

    def specular_map(self):
        """eq. 4.29 for the last fit: self.spec = frontal sample - T (a + n . l_frontal), with max(n . l, 0) after the
        robust fit (it restores max()). One pass over the texels, one sample each."""
        if self._spec_of is None:
            raise RuntimeError("BTFFit.specular_map: run fit_thesis(), fit_trimmed() or fit_robust() first")
        frontal, restored = self._spec_of
        _specular_map(self.P, self.light, self.T, self.n, self.amb, self.spec, frontal, restored)
        self.spec_ready = True

    def black_texel_fraction(self, where=None):
        """Fraction of texels (of those where `where` (H, W) is True; default all) with at least one black sample
        (the ambient check: with no ambient light, shadows are black)."""
        _count_black(self.P, self.W, self.stream_sum)
        black = self.stream_sum.to_numpy()[..., 0] > 0.0
        if where is not None:
            black = black[np.asarray(where, bool)]
        return float(np.mean(black)) if black.size else 0.0

    def stream_pass(self):
        """Only reads every sample once (the bench's lower bound for the fit)."""
        _stream(self.P, self.stream_sum)


# -------------------------------------------------------------------- kernels
@ti.func
def _finite(x):
    """x is neither inf nor NaN (exponent bits; holds under fast math)."""
    return (ti.bit_cast(x, ti.i32) & 0x7F800000) != 0x7F800000


@ti.kernel
def _relayout(src: A4, inv_intensity: A1v, P: AP):
    """src (S, H, W, 3), the numpy stack itself -> P[i, jb, c, k][lane] (zeros past W); clipped samples stored as
    -1 - v (fit.kernel_types), the others times 1 / intensity."""
    W = src.shape[2]
    for i, jb in ti.ndrange(P.shape[0], P.shape[1]):
        for k in range(P.shape[3]):
            v0, v1, v2 = vecP(0.0), vecP(0.0), vecP(0.0)
            s = inv_intensity[k]
            for l in ti.static(range(LANES)):
                j = jb * LANES + l
                if j < W:
                    x = vec3(src[k, i, j, 0], src[k, i, j, 1], src[k, i, j, 2])
                    fin = _finite(x[0]) & _finite(x[1]) & _finite(x[2])
                    x = ti.select(fin, x, 0.0)
                    hi = (x[0] >= CLIP_HI) | (x[1] >= CLIP_HI) | (x[2] >= CLIP_HI)
                    lo = (x[0] <= CLIP_LO) & (x[1] <= CLIP_LO) & (x[2] <= CLIP_LO)
                    y = ti.select(fin & ~hi & ~lo, x * s, -1.0 - x * s)
                    v0[l], v1[l], v2[l] = y[0], y[1], y[2]
            P[i, jb, 0, k] = v0
            P[i, jb, 1, k] = v1
            P[i, jb, 2, k] = v2


@ti.kernel
def _stream(P: AP, out: A2v):
    W = out.shape[1]
    for i, jb in ti.ndrange(P.shape[0], P.shape[1]):
        acc = [vecP(0.0), vecP(0.0), vecP(0.0)]
        for c in ti.static(range(3)):
            s = vecP(0.0)
            for k in range(P.shape[3]):
                s += P[i, jb, c, k]
            acc[c] = s
        for l in ti.static(range(LANES)):
            j = jb * LANES + l
            if j < W:
                out[i, j] = vec3(acc[0][l], acc[1][l], acc[2][l])


@ti.kernel
def _count_black(P: AP, W: ti.i32, out: A2v):
    """out[i, j].x = number of black samples of texel (i, j) (stored as -1 - v with every channel v <= CLIP_LO)."""
    for i, jb in ti.ndrange(P.shape[0], P.shape[1]):
        cnt = vecP(0.0)
        for k in range(P.shape[3]):
            x0, x1, x2 = P[i, jb, 0, k], P[i, jb, 1, k], P[i, jb, 2, k]
            black = (x0 < 0.0) & (-1.0 - x0 <= CLIP_LO) & (-1.0 - x1 <= CLIP_LO) & (-1.0 - x2 <= CLIP_LO)
            cnt += ti.select(black, 1.0, 0.0)
        for l in ti.static(range(LANES)):
            j = jb * LANES + l
            if j < W:
                out[i, j] = vec3(cnt[l], 0.0, 0.0)


@ti.kernel
def _specular_map(P: AP, light: A1v, T: A2v, n: A2v, a: A2, spec: A2v, frontal: ti.i32, robust: ti.template()):
    for i, j in T:
        nl = n[i, j].dot(light[frontal])
        if ti.static(robust):
            nl = ti.max(nl, 0.0)
        spec[i, j] = sample(P, i, j, frontal) - T[i, j] * (a[i, j] + nl)      # eq. 4.29


@ti.func
def _channel_sums(P: ti.template(), L: ti.template(), nxt: ti.template(), i, jb, c: ti.template()):
    """(sum_k p_ck, sum_k p_ck l_k) over the samples that enter the fit, for the eight texels of block (i, jb),
    channel c (pass 1 of _fit_thesis). nxt[k] = the next such sample after k (nxt[S] = the first), so excluded
    rings cost nothing."""
    sc, mc0, mc1, mc2, bad = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
    k = nxt[P.shape[3]]                        # the first sample that enters the fit
    while k < P.shape[3]:
        pc = P[i, jb, c, k]
        sc += pc
        mc0 += pc * L[0, k]
        mc1 += pc * L[1, k]
        mc2 += pc * L[2, k]
        if ti.static(c == 0):
            bad += ti.select(pc < 0.0, 1.0, 0.0)   # clipped (fit.kernel_types): fit.lstsq_clipped redoes the texel
        k = nxt[k]
    return sc, mc0, mc1, mc2, bad


@ti.kernel
def _fit_thesis(P: AP, L: A2, nxt: A1i, ring_range: A1i, ring_tot: A1d, Tout: A2v, nout: A2v, aout: A2,
                singular: A2i, nclip: A2i, err_ring: A2R, mse: A2, N: ti.f32, lbar: vec3, Cinv: ti.math.mat3,
                mask: ti.i32, n_rings: ti.template(), steer: ti.template()):
    """fit.kernel_types.ls_texel + guard_singular + the probe for the eight texels of a block at once (each line
    below is 8-wide: lane l is texel 8 jb + l)."""
    S = P.shape[3]
    W = Tout.shape[1]
    for r in range(MAX_RINGS):
        ring_tot[r] = 0.0
    for i, jb in ti.ndrange(P.shape[0], P.shape[1]):
        # pass 1: the 12 running sums (module doc), eq. 4.25; one loop per channel (each channel's samples are
        # read once), four 8-wide accumulators each, which LLVM's SLP pass keeps in vector registers.
        # `k = nxt[k]` (the next sample that enters the fit) has no trip count LLVM could compute, so the loop
        # vectoriser leaves it to SLP across the lanes, as fit.loop_steer.next_index does for the other loops.
        s0, m00, m01, m02, bad = _channel_sums(P, L, nxt, i, jb, 0)
        s1, m10, m11, m12, _ = _channel_sums(P, L, nxt, i, jb, 1)
        s2, m20, m21, m22, _ = _channel_sums(P, L, nxt, i, jb, 2)
        # closed-form solve (eq. 4.26), lane by lane
        t0, t1, t2 = s0 / N, s1 / N, s2 / N
        w = t0 * t0 + t1 * t1 + t2 * t2
        ok = w > EPS_W
        wi = 1.0 / ti.select(ok, w, 1.0)
        r0 = t0 * m00 + t1 * m10 + t2 * m20 - N * w * lbar[0]
        r1 = t0 * m01 + t1 * m11 + t2 * m21 - N * w * lbar[1]
        r2 = t0 * m02 + t1 * m12 + t2 * m22 - N * w * lbar[2]
        n0 = (Cinv[0, 0] * r0 + Cinv[0, 1] * r1 + Cinv[0, 2] * r2) * wi
        n1 = (Cinv[1, 0] * r0 + Cinv[1, 1] * r1 + Cinv[1, 2] * r2) * wi
        n2 = (Cinv[2, 0] * r0 + Cinv[2, 1] * r1 + Cinv[2, 2] * r2) * wi
        ok = ok & (n0 * n0 + n1 * n1 + n2 * n2 >= 1e-12)           # guard_singular: |n| ~ 0 is singular too
        n0, n1, n2 = ti.select(ok, n0, 0.0), ti.select(ok, n1, 0.0), ti.select(ok, n2, 0.0)
        a = ti.select(ok, 1.0 - (lbar[0] * n0 + lbar[1] * n1 + lbar[2] * n2), 0.0)
        # probe ("Probe"): reconstruct every sample; squared error of the clipped reconstruction per ring
        # (rings are contiguous sample ranges; every sample counts, also the ones excluded from the fit)
        er = [vecP(0.0) for _ in ti.static(range(MAX_RINGS))]
        for r in ti.static(range(n_rings)):
            acc = vecP(0.0)
            k = ring_range[r]
            while k < ring_range[r + 1]:              # stepped by fit.loop_steer.next_index: no trip count
                q = a + n0 * L[0, k] + n1 * L[1, k] + n2 * L[2, k]
                d0 = P[i, jb, 0, k] - clamp01(t0 * q)
                d1 = P[i, jb, 1, k] - clamp01(t1 * q)
                d2 = P[i, jb, 2, k] - clamp01(t2 * q)
                acc += d0 * d0 + d1 * d1 + d2 * d2
                k = loop_steer.next_index(k, mask, steer)
            er[r] = ti.select(bad > 0.0, 0.0, acc)      # texels with clipped samples: fit.lstsq_clipped
        store_lanes(Tout, nout, aout, singular, i, jb, t0, t1, t2, n0, n1, n2, a, ok)
        store_clipped(nclip, i, jb, bad)
        for l in ti.static(range(LANES)):
            j = jb * LANES + l
            if j < W:
                e = vecR(0.0)
                for r in ti.static(range(MAX_RINGS)):
                    e[r] = er[r][l]
                err_ring[i, j] = e
                mse[i, j] = e.sum() / (3.0 * S)
        for r in ti.static(range(n_rings)):           # per-ring totals: f64 atomic adds (compare-and-swap loops)
            ring_tot[r] += ti.cast(er[r].sum(), ti.f64)
