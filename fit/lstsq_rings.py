"""The thesis fit (eq. 4.21-4.27) with its probe errors per ring in closed form: the fast path of `BTFFit.fit_thesis`.

Why: the probe (reconstruct every sample, squared error of the clipped reconstruction per ring) used to cost more than
the fit itself. Per ring r of lights l_k, with q_k = a + n . l_k and T the diffuse texture (the mean of the samples),
    E_r = sum_k sum_c (p_ck - T_c q_k)^2 = C_r - 2 (a A_r + n . B_r) + w Q_r,
    A_r = sum_k tp_k,  B_r = sum_k tp_k l_k,  C_r = sum_k |p_k|^2,   tp_k = T . p_k,  w = |T|^2,
    Q_r = sum_k q_k^2 = a^2 N_r + 2 a n . sigma_r + n^T L_r n       (sigma_r = sum_k l_k, L_r = sum_k l_k l_k^T)
exactly, as long as no reconstruction clips, i.e. 0 <= T_c q_k <= 1 for every light of the ring. The rhs of the
normal equations is sum over the used rings of B_r (module doc of fit.lstsq), so one pass over the samples gives the
fit and every ring's error. Whether a ring can clip is decided per lane without visiting its lights: they lie in the
ellipsoid c_r + {d : d^T B^-1 d <= 1} (host: `ring_stats`), so n . l_k lies in n . c_r +- sqrt(n^T B n). On the
synthetic materials that bound is as tight as checking every light (tests), and a block of eight texels falls back
to the exact per-sample reconstruction for a ring only where some lane may clip: mostly the 75-degree ring.
Digits: E_r is the difference of terms of the size of C_r, so in float32 it keeps about -log10(eps C_r / E_r)
digits; a lane also falls back where E_r < tau C_r (BTFFit.cf_tau = 1e-4: ring totals then agree with the exact
kernel to ~2e-5 on the synthetic materials; a noise-free Lambert stack, E_r ~ 1e-6 C_r, takes the exact path).
The fit itself (T first, then sum_k (T . p_k) l_k) is closer to a float64 solve than fit.lstsq's (tests).

Requires `use` constant on each ring (`--exclude-rings` is); other masks take the exact kernel in fit.lstsq.

Code-generation notes (Taichi 1.7 scalarises the 8-wide vectors and leaves them to LLVM's SLP vectoriser):
- Loops over samples step with fit.loop_steer.next_index, and the per-ring closed form runs in its one-trip loop
  (once_bound / once_next): fit.loop_steer says why; `clothlab bench fit --only loops` times both against plain
  loops (docs/performance.md).
- Per-ring errors are summed per block (err_blk) and reduced by `sum_blocks`, not stored per texel: each scalar
  store costs ~8 instructions (Taichi reloads the ndarray's pointer after every store), and f64 `+=` on a shared
  total compiles to compare-and-swap loops.
"""
import numpy as np
import taichi as ti

from .loop_steer import next_index, once_bound, once_next
from .kernel_types import (A1d, A1i, A1v4, A2, A2R, A2i, A2v, AP, EPS_W, LANES, MAX_RINGS, clamp01, store_clipped,
                              store_lanes, vec3, vecP, vecR)

RS = 20        # per ring: N_r, sigma (3), L_r (6: xx yy zz xy xz yz), centre c (3), ellipsoid B (6), used (0/1)
A2f = ti.types.ndarray(dtype=ti.f32, ndim=2)


def ring_aligned(use, rings):
    """True when every ring is used whole or not at all (the closed form needs it)."""
    use, rings = np.asarray(use, bool), np.asarray(rings)
    return all(len(set(use[rings == lab].tolist())) == 1 for lab in np.unique(rings))


def ring_stats(lights, rings, use):
    """(MAX_RINGS, RS) float32 table of the shared per-ring constants (module doc), rings in sample order."""
    lights = np.asarray(lights, np.float64)
    rings = np.asarray(rings)
    use = np.asarray(use, bool)
    _, lo = np.unique(rings, return_index=True)
    lo = np.sort(lo)
    hi = np.append(lo[1:], len(rings))
    out = np.zeros((MAX_RINGS, RS), np.float32)
    for r, (a, b) in enumerate(zip(lo, hi)):
        Lr = lights[a:b]
        sig = Lr.sum(axis=0)
        M = Lr.T @ Lr
        c = sig / len(Lr)
        d = Lr - c
        # the smallest ellipsoid of the shape of the lights' own spread that holds all of them
        D = d.T @ d / len(Lr) + 1e-12 * np.eye(3)
        alpha = float(np.max(np.einsum("ki,ij,kj->k", d, np.linalg.inv(D), d)))
        B = alpha * D * (1.0 + 1e-6)
        out[r] = [len(Lr), *sig, M[0, 0], M[1, 1], M[2, 2], M[0, 1], M[0, 2], M[1, 2], *c,
                  B[0, 0], B[1, 1], B[2, 2], B[0, 1], B[0, 2], B[1, 2], float(use[a])]
    return out


@ti.func
def _quad(R: ti.template(), r, o, n0, n1, n2):
    """n^T M n for the symmetric 3x3 M stored at R[r, o:o+6] as xx yy zz xy xz yz (8-wide n)."""
    return (R[r, o] * n0 * n0 + R[r, o + 1] * n1 * n1 + R[r, o + 2] * n2 * n2
            + 2.0 * (R[r, o + 3] * n0 * n1 + R[r, o + 4] * n0 * n2 + R[r, o + 5] * n1 * n2))


@ti.kernel
def fit_thesis_rings(P: AP, L: A2, L4: A1v4, ring_range: A1i, R: A2f, Tout: A2v, nout: A2v, aout: A2, singular: A2i,
                     nclip: A2i, err_blk: A2R, mse: A2, N: ti.f32, lbar: vec3, Cinv: ti.math.mat3, one: ti.i32,
                     mask: ti.i32, tau: ti.f32, n_rings: ti.template(), steer: ti.template()):
    """The maps of fit.lstsq._fit_thesis, for the eight texels of a block at once (lane l = texel 8 jb + l); the
    errors per ring summed over each block (err_blk[i, jb][r]) instead of per texel."""
    S = P.shape[3]
    W = Tout.shape[1]
    for i, jb in ti.ndrange(P.shape[0], P.shape[1]):
        # pass 0: T = mean of the samples that enter the fit (fig. 4.7), and C_r; channel by channel in memory
        # order (this pass waits on memory, so the squares cost nothing here)
        RC = [vecP(0.0) for _ in ti.static(range(n_rings))]
        tt = [vecP(0.0) for _ in ti.static(range(3))]
        bad = vecP(0.0)                     # clipped samples (fit.kernel_types): fit.lstsq_clipped redoes the lane
        for c in ti.static(range(3)):
            g = vecP(0.0)
            for r in ti.static(range(n_rings)):
                s, pp = vecP(0.0), vecP(0.0)
                k = ring_range[r]
                while k < ring_range[r + 1]:
                    pc = P[i, jb, c, k]
                    s += pc
                    pp += pc * pc
                    if ti.static(c == 0):
                        bad += ti.select(pc < 0.0, 1.0, 0.0)
                    k = next_index(k, mask, steer)
                g = g + R[r, 19] * s
                RC[r] = RC[r] + pp
            tt[c] = g / N
        t0, t1, t2 = tt[0], tt[1], tt[2]
        # pass 1 (the block is in L1 now): per ring A_r, B_r; the rhs of eq. 4.26 from the used rings
        RA = [vecP(0.0) for _ in ti.static(range(n_rings))]
        RB0 = [vecP(0.0) for _ in ti.static(range(n_rings))]
        RB1 = [vecP(0.0) for _ in ti.static(range(n_rings))]
        RB2 = [vecP(0.0) for _ in ti.static(range(n_rings))]
        h0, h1, h2 = vecP(0.0), vecP(0.0), vecP(0.0)
        for r in ti.static(range(n_rings)):
            sa, sb0, sb1, sb2 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
            k = ring_range[r]
            while k < ring_range[r + 1]:
                tp = t0 * P[i, jb, 0, k] + t1 * P[i, jb, 1, k] + t2 * P[i, jb, 2, k]
                lk = L4[k]
                sa += tp
                sb0 += tp * lk[0]
                sb1 += tp * lk[1]
                sb2 += tp * lk[2]
                k = next_index(k, mask, steer)
            RA[r], RB0[r], RB1[r], RB2[r] = sa, sb0, sb1, sb2
            u = R[r, 19]
            h0 = h0 + u * sb0
            h1 = h1 + u * sb1
            h2 = h2 + u * sb2
        # closed-form solve (eq. 4.26) and guard_singular, lane by lane (as fit.lstsq._fit_thesis)
        w = t0 * t0 + t1 * t1 + t2 * t2
        ok = w > EPS_W
        wi = 1.0 / ti.select(ok, w, 1.0)
        r0 = h0 - N * w * lbar[0]
        r1 = h1 - N * w * lbar[1]
        r2 = h2 - N * w * lbar[2]
        n0 = (Cinv[0, 0] * r0 + Cinv[0, 1] * r1 + Cinv[0, 2] * r2) * wi
        n1 = (Cinv[1, 0] * r0 + Cinv[1, 1] * r1 + Cinv[1, 2] * r2) * wi
        n2 = (Cinv[2, 0] * r0 + Cinv[2, 1] * r1 + Cinv[2, 2] * r2) * wi
        ok = ok & (n0 * n0 + n1 * n1 + n2 * n2 >= 1e-12)
        n0, n1, n2 = ti.select(ok, n0, 0.0), ti.select(ok, n1, 0.0), ti.select(ok, n2, 0.0)
        a = ti.select(ok, 1.0 - (lbar[0] * n0 + lbar[1] * n1 + lbar[2] * n2), 0.0)
        tm = ti.max(ti.max(t0, t1), t2)
        # probe: error per ring, closed form where no lane can clip, else the exact reconstruction of the ring
        er = [vecP(0.0) for _ in ti.static(range(MAX_RINGS))]
        fine = [vecP(0.0) for _ in ti.static(range(MAX_RINGS))]
        for r in ti.static(range(n_rings)):
            ec = vecP(0.0)
            fr = vecP(0.0)
            it = 0
            while it < once_bound(one, steer):    # one trip (fit.loop_steer)
                Q = (a * a * R[r, 0] + 2.0 * a * (n0 * R[r, 1] + n1 * R[r, 2] + n2 * R[r, 3])
                     + _quad(R, r, 4, n0, n1, n2))
                e = RC[r] - 2.0 * (a * RA[r] + n0 * RB0[r] + n1 * RB1[r] + n2 * RB2[r]) + w * Q
                qc = a + n0 * R[r, 10] + n1 * R[r, 11] + n2 * R[r, 12]
                rad2 = _quad(R, r, 13, n0, n1, n2)           # max_k (n . (l_k - c))^2 <= n^T B n
                v = 1.0 - tm * qc
                no_clip = (qc >= 0.0) & (qc * qc >= rad2) & (v >= 0.0) & (v * v >= tm * tm * rad2)
                ec = ti.max(e, 0.0)                          # rounding can take an exact fit a hair below 0
                fr = ti.select(no_clip & (e >= tau * RC[r]), 1.0, 0.0)   # and enough digits (module doc)
                fr = ti.select(bad > 0.0, 1.0, fr)       # lanes fit.lstsq_clipped redoes need no exact pass here
                it = once_next(it, mask, steer)
            er[r] = ec
            fine[r] = fr
        # the exact reconstruction of the rings where some lane may clip (after all closed forms: ~5 % faster)
        for r in ti.static(range(n_rings)):
            ec = er[r]
            if fine[r].min() < 0.5:
                acc = vecP(0.0)
                k = ring_range[r]
                while k < ring_range[r + 1]:
                    q = a + n0 * L[0, k] + n1 * L[1, k] + n2 * L[2, k]
                    d0 = P[i, jb, 0, k] - clamp01(t0 * q)
                    d1 = P[i, jb, 1, k] - clamp01(t1 * q)
                    d2 = P[i, jb, 2, k] - clamp01(t2 * q)
                    acc += d0 * d0 + d1 * d1 + d2 * d2
                    k = next_index(k, mask, steer)
                ec = acc
            er[r] = ti.select(bad > 0.0, 0.0, ec)
        # per-ring sums of the block, not per texel: only their totals are used, and every scalar store costs
        # ~8 instructions here (Taichi reloads the ndarray's pointer after each store); the totals: _sum_blocks
        esum = vecP(0.0)
        eb = vecR(0.0)
        for r in ti.static(range(n_rings)):
            esum += er[r]
            eb[r] = er[r].sum()
        err_blk[i, jb] = eb
        store_lanes(Tout, nout, aout, singular, i, jb, t0, t1, t2, n0, n1, n2, a, ok)
        store_clipped(nclip, i, jb, bad)
        for l in ti.static(range(LANES)):
            j = jb * LANES + l
            if j < W:
                mse[i, j] = esum[l] / (3.0 * S)


@ti.kernel
def sum_blocks(err_blk: A2R, ring_tot: A1d):
    """ring_tot[r] = sum of err_blk over all blocks, in f64 (one thread over the blocks: cheap, and no atomics)."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        acc = [ti.f64(0.0) for _ in ti.static(range(MAX_RINGS))]
        for i in range(err_blk.shape[0]):
            for jb in range(err_blk.shape[1]):
                e = err_blk[i, jb]
                for r in ti.static(range(MAX_RINGS)):
                    acc[r] += ti.cast(e[r], ti.f64)
        for r in ti.static(range(MAX_RINGS)):
            ring_tot[r] = acc[r]
