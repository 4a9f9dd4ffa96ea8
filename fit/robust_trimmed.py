"""`--method trimmed` and `--method trimmed-irls` (= `robust`): a robust per-texel fit that does not lean on the
least-squares start.

Per texel, with q_k = T . p_k / |T|^2 over the used, unclipped samples (T their mean; q has mean 1 and the model
is q_k = a + max(n . l_k, 0), fit.robust):
  1. rank trimming: drop the darkest `trim_lo` and the brightest `trim_hi` fraction of the q_k (cast and attached
     shadows are the darkest, highlights the brightest, whatever the normal), fewer where that would keep fewer
     than KEEP_SPARE samples beyond the unknowns (texels with few usable samples): the thresholds are found by
     searching the value, counting the samples below / above seven cuts per pass (ROUNDS passes, each narrowing
     the interval 8x, no sort);
     the floor start instead (`trimmed-irls` with the ambient fitted, on texels with no black sample whose plain
     least squares leaves an RMS residual above FLOOR_RES: their shadows show the ambient): the floor f is the q
     with FLOOR_FRAC of the samples below it, the texel's shadow level, q_ref the one with FLOOR_REF above it;
     a shadow level is a cluster (at least FLOOR_MIN of the samples within FLOOR_EPS (q_ref - f) of f), else the
     texel keeps the rank start (with f as its low threshold);
     the start keeps the samples above f + FLOOR_TAU (q_ref - f) less the brightest `trim_hi` of those, however
     many of the samples are shadowed (a groove bottom of a knit: up to ~80 % of its lights in cast or attached
     shadow, more than any rank trimming drops), at least 3 + KEEP_SPARE of them (else the rank-trimmed start);
  2. least squares of q on (1, l) over the rest (ambient held at 0: on l alone; the floor start: on q - f, a = f);
  3. `irls_iters` IRLS steps from there: max() restored (samples predicted in attached shadow measure the
     ambient, q_k = a), Tukey biweights with c = tukey_c sigma (TUKEY_C), sigma = 1.4826 x the median |residual|
     of the lit samples (the same search, the first MAD_STEPS steps: every one by default; at least `scale`),
     which take back the lit samples the trimming dropped and keep out the shadowed and highlight ones. After the
     floor start a sample predicted lit but nearer the shadow level than the lit prediction (q_k - a <
     VIS_SPLIT n . l_k, eq. R.1 of docs/theory.md) counts as shadowed: a cast shadow measures the ambient, not
     the normal. Each step solves the weighted 4x4 normal equations of q on (1, l).
The start does not depend on the thesis LS, which highlights and shadows can pull far off (docs/fitting.md).
Texels with fewer than `min_usable` usable samples are marked unusable (n = 0, singular).

Layout (why it is fast): fit.lstsq's texel blocks. One thread fits the eight texels of a block (i, jb) at once,
every line below 8-wide (lane l = texel 8 jb + l). The second pass writes q_k of the eight texels into a scratch
array Q[i, jb, k] (an 8-vector per sample, S x 32 bytes per block, which stays in L1 while the block is fitted),
and every later pass reads it back: one load a sample instead of three loads and four multiply-adds (a per-texel
local array indexed by k, the alternative, spills to the stack and runs scalar). Loops over samples step with
fit.loop_steer.next_index (LLVM then vectorises across the lanes, not over k; fit.loop_steer says why).
The per-sample light products come from one table (`light_table`): l, the six entries of l l^T, and the use flag.
"""
import numpy as np
import taichi as ti

from .loop_steer import next_index
from .kernel_types import (A1i, A2, A2R, A2i, A2v, AP, CLIP_LO, EPS_W, LANES, MAX_RINGS, clamp01, decode, vec3, vecP,
                           vecR)

ARITY = 8                  # each search round cuts its interval into 8 (7 counts per pass over the samples)
ROUNDS = 4                 # trimming thresholds: resolution (max q - min q) / 8^4 = / 4096
ROUNDS_HIGH = 2            # the floor start's high threshold: (max q - min q) / 8^2 = / 64 (a trimming, not a fit)
ARITY_MAD = 8              # the scale's search: 7 counts per pass
ROUNDS_MAD_FIRST = 3       # IRLS scale, first step: median |residual| to 1/8^3 = 1/512 of the largest
ROUNDS_MAD = 2             # later steps: to 1/64 of the bracket, MAD_BRACKET x the last median (1/8 of it)
MAD_BRACKET = 8.0
MAD_STEPS = 5              # IRLS steps that re-estimate the scale (later ones only reweight)
TUKEY_C = 2.0              # trimmed-irls: Tukey's c in units of sigma (tight: a groove texel's shadows and penumbrae
                           # sit a few sigma below its lit samples; 4.685, the Gaussian-efficiency choice, admits them)
FLOOR_FRAC = 0.05          # trimmed-irls, ambient fitted: the floor is the q of this fraction of the darkest samples
FLOOR_REF = 0.1            # ... the bright reference q_ref the q with this fraction of the samples above it
FLOOR_TAU = 0.1            # ... and the start keeps the samples above floor + FLOOR_TAU (q_ref - floor)
FLOOR_EPS = 0.05           # ... and at least FLOOR_MIN of the samples lie within FLOOR_EPS (q_ref - floor) of it
FLOOR_MIN = 0.1
FLOOR_RES = 0.02           # ... where the least squares over every sample leaves an RMS residual above this
VIS_SPLIT = 0.5            # ambient fitted: a sample predicted lit is taken as shadowed where q - a < VIS_SPLIT n . l
FLAT_Q = 1e-4              # max q - min q below this (q has mean 1): a constant texel, singular
DET_MIN = 1e-10            # |det M| of the 4x4 normal equations below this: no solution (the step is skipped)
LQ_ROWS = 10               # light_table rows: l0 l1 l2, l0l0 l0l1 l0l2 l1l1 l1l2 l2l2, use
KEEP_SPARE = 2.0           # the trimming keeps at least this many samples more than unknowns (3, 4 with a)
AQ = ti.types.ndarray(dtype=vecP, ndim=3)     # Q[i, jb, k]: q_k of the block's eight texels (scratch)


def light_table(lights, use):
    """(LQ_ROWS, S) float32: per sample k the light l_k, the entries of l_k l_k^T and the use flag (0/1)."""
    L = np.asarray(lights, np.float64)
    u = np.asarray(use, np.float64)
    rows = [L[:, 0], L[:, 1], L[:, 2], L[:, 0] * L[:, 0], L[:, 0] * L[:, 1], L[:, 0] * L[:, 2],
            L[:, 1] * L[:, 1], L[:, 1] * L[:, 2], L[:, 2] * L[:, 2], u]
    return np.ascontiguousarray(np.stack(rows), dtype=np.float32)


@ti.func
def _q(P: ti.template(), LQ: ti.template(), i, jb, k, t0, t1, t2, wi):
    """q_k = T . p_k / |T|^2 for the eight lanes, -1 where sample k does not count (clipped or not used)."""
    x0, x1, x2 = P[i, jb, 0, k], P[i, jb, 1, k], P[i, jb, 2, k]
    return ti.select((x0 >= 0.0) & (LQ[9, k] > 0.0), (t0 * x0 + t1 * x1 + t2 * x2) * wi, -1.0)


@ti.func
def _nl(LQ: ti.template(), k, n0, n1, n2):
    return n0 * LQ[0, k] + n1 * LQ[1, k] + n2 * LQ[2, k]


@ti.func
def _safe_inv(x):
    return 1.0 / ti.select(x != 0.0, x, 1.0)


@ti.func
def _solve4(m00, m01, m02, m03, m11, m12, m13, m22, m23, m33, b0, b1, b2, b3, ambient):
    """The symmetric 4x4 system M (a, n) = b lane by lane (Gaussian elimination; M is a weighted sum of x x^T,
    x = (1, l)); ambient = 0 pins a at 0. -> (ok: |det M| > DET_MIN, a, n0, n1, n2)."""
    if ambient == 0:
        m00, m01, m02, m03, b0 = vecP(1.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
    i0 = _safe_inv(m00)
    f1, f2, f3 = m01 * i0, m02 * i0, m03 * i0
    a11, a12, a13 = m11 - f1 * m01, m12 - f1 * m02, m13 - f1 * m03
    a22, a23, a33 = m22 - f2 * m02, m23 - f2 * m03, m33 - f3 * m03
    c1, c2, c3 = b1 - f1 * b0, b2 - f2 * b0, b3 - f3 * b0
    i1 = _safe_inv(a11)
    g2, g3 = a12 * i1, a13 * i1
    e22, e23, e33 = a22 - g2 * a12, a23 - g2 * a13, a33 - g3 * a13
    d2, d3 = c2 - g2 * c1, c3 - g3 * c1
    i2 = _safe_inv(e22)
    h3 = e23 * i2
    p3 = e33 - h3 * e23
    z3 = d3 - h3 * d2
    x3 = z3 * _safe_inv(p3)
    x2 = (d2 - e23 * x3) * i2
    x1 = (c1 - a12 * x2 - a13 * x3) * i1
    x0 = (b0 - m01 * x1 - m02 * x2 - m03 * x3) * i0
    ok = ti.abs(m00 * a11 * e22 * p3) > DET_MIN
    return ok, x0, x1, x2, x3


@ti.func
def _lit(v, nl, a, thr, vis):
    """Sample counts (v >= 0), is predicted lit (n . l >= thr) and, with vis = 1, is nearer the lit prediction a + n . l
    than the texel's shadow level a (eq. R.1 of docs/theory.md)."""
    return (v >= 0.0) & (nl >= thr) & ((vis == 0.0) | (v - a > VIS_SPLIT * nl))


@ti.func
def _mad(Q: ti.template(), LQ: ti.template(), i, jb, a, n0, n1, n2, thr, vis, top, bracketed, mask,
         steer: ti.template()):
    """Median of |q_k - a - n . l_k| over the lit samples (_lit), 8-wide, by bisection on the value: each round
    keeps the eighth of [lo, hi] where the count crosses half. The interval is [0, largest residual] (one pass more,
    ROUNDS_MAD_FIRST rounds), or with `bracketed` [0, top] (a later IRLS step: MAD_BRACKET x the last median,
    ROUNDS_MAD rounds; a median above top comes out as top, and the next step widens again); the lit samples are
    then counted in the first round."""
    S = Q.shape[2]
    rmax, cnt = vecP(0.0), vecP(0.0)
    k = ti.select(bracketed != 0, S, 0)                # bracketed: no pass for the largest residual
    while k < S:
        v = Q[i, jb, k]
        nl = _nl(LQ, k, n0, n1, n2)
        lit = _lit(v, nl, a, thr, vis)
        rmax = ti.max(rmax, ti.select(lit, ti.abs(v - a - nl), 0.0))
        cnt += ti.select(lit, 1.0, 0.0)
        k = next_index(k, mask, steer)
    rmax = ti.select(bracketed != 0, top, rmax)
    lo, hi = vecP(0.0), rmax
    for rnd in range(ti.select(bracketed != 0, ROUNDS_MAD, ROUNDS_MAD_FIRST)):
        d = (hi - lo) * (1.0 / ARITY_MAD)
        cut = [lo + (c + 1) * d for c in ti.static(range(ARITY_MAD - 1))]
        e = [vecP(0.0) for _ in ti.static(range(ARITY_MAD - 1))]
        nlit = vecP(0.0)
        k = 0
        while k < S:
            v = Q[i, jb, k]
            nl = _nl(LQ, k, n0, n1, n2)
            res = ti.select(_lit(v, nl, a, thr, vis), ti.abs(v - a - nl), 1e30)
            nlit += ti.select(res < 1e29, 1.0, 0.0)
            for c in ti.static(range(ARITY_MAD - 1)):
                e[c] += ti.select(res <= cut[c], 1.0, 0.0)
            k = next_index(k, mask, steer)
        if rnd == 0 and bracketed != 0:
            cnt = nlit
        m = vecP(0.0)                                   # cuts below the median: 2 count < cnt there
        for c in ti.static(range(ARITY_MAD - 1)):
            m += ti.select(2.0 * e[c] >= cnt, 0.0, 1.0)
        lo, hi = lo + m * d, ti.select(m < ARITY_MAD - 1, lo + (m + 1.0) * d, hi)
    return 0.5 * (lo + hi)                              # the middle of the last cell


@ti.func
def _high_threshold(Q: ti.template(), i, jb, lo, hi, keep_lo, cluster_hi, trim_hi, mask, steer: ti.template()):
    """The floor start's high threshold, 8-wide: the first of the search's cuts of [lo, hi] with at most
    m = min(floor(trim_hi n), n - 3 - KEEP_SPARE) samples above it, n the samples above keep_lo (counted in the
    first of the ROUNDS_HIGH passes of ARITY - 1 counts, with the samples at most cluster_hi). -> (threshold, n,
    samples at most cluster_hi)."""
    S = Q.shape[2]
    n_above, m_hi, n_floor = vecP(0.0), vecP(0.0), vecP(0.0)
    for rnd in range(ROUNDS_HIGH):
        d = (hi - lo) * (1.0 / ARITY)
        cut = [lo + (c + 1) * d for c in ti.static(range(ARITY - 1))]
        na = [vecP(0.0) for _ in ti.static(range(ARITY - 1))]
        nk, nf = vecP(0.0), vecP(0.0)
        k = 0
        while k < S:
            v = Q[i, jb, k]
            nk += ti.select(v > keep_lo, 1.0, 0.0)
            nf += ti.select((v >= 0.0) & (v <= cluster_hi), 1.0, 0.0)
            for c in ti.static(range(ARITY - 1)):
                na[c] += ti.select(v > cut[c], 1.0, 0.0)
            k = next_index(k, mask, steer)
        if rnd == 0:
            n_above, n_floor = nk, nf
            m_hi = ti.min(ti.floor(trim_hi * n_above), ti.max(n_above - (3.0 + KEEP_SPARE), 0.0))
        mh = vecP(0.0)
        for c in ti.static(range(ARITY - 1)):
            mh += ti.select(na[c] <= m_hi, 0.0, 1.0)
        lo, hi = lo + mh * d, ti.select(mh < ARITY - 1, lo + (mh + 1.0) * d, hi)
    return hi, n_above, n_floor


@ti.func
def _range_ls(Q: ti.template(), LQ: ti.template(), i, jb, lo, hi, sub, pin, ambient, mask, steer: ti.template()):
    """Least squares of q - sub on (1, l) over the samples with lo <= q_k <= hi, 8-wide; lanes with pin hold the
    ambient row at 0 (so a = sub there). -> (ok, a, n0, n1, n2, mean squared residual), the residual from the
    normal equations' identity sum r^2 = sum y^2 - x . b."""
    S = Q.shape[2]
    m00, m01, m02, m03 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
    m11, m12, m13, m22, m23, m33 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
    b0, b1, b2, b3 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
    yy = vecP(0.0)
    k = 0
    while k < S:
        v = Q[i, jb, k]
        wt = ti.select((v >= lo) & (v <= hi) & (v >= 0.0), 1.0, 0.0)
        l0, l1, l2 = LQ[0, k], LQ[1, k], LQ[2, k]
        wv = wt * (v - sub)
        yy += wv * (v - sub)
        m00 += wt
        m01 += wt * l0
        m02 += wt * l1
        m03 += wt * l2
        m11 += wt * LQ[3, k]
        m12 += wt * LQ[4, k]
        m13 += wt * LQ[5, k]
        m22 += wt * LQ[6, k]
        m23 += wt * LQ[7, k]
        m33 += wt * LQ[8, k]
        b0 += wv
        b1 += wv * l0
        b2 += wv * l1
        b3 += wv * l2
        k = next_index(k, mask, steer)
    cnt = m00
    m00, m01, m02, m03 = ti.select(pin, 1.0, m00), ti.select(pin, 0.0, m01), ti.select(pin, 0.0, m02), \
        ti.select(pin, 0.0, m03)
    b0 = ti.select(pin, 0.0, b0)
    ok, a, n0, n1, n2 = _solve4(m00, m01, m02, m03, m11, m12, m13, m22, m23, m33, b0, b1, b2, b3, ambient)
    mse = ti.max(yy - (a * b0 + n0 * b1 + n1 * b2 + n2 * b3), 0.0) * _safe_inv(cnt)
    return ok, a + sub, n0, n1, n2, mse


@ti.kernel
def fit_trimmed_blocks(P: AP, Q: AQ, LQ: A2, ring_range: A1i, Tout: A2v, nout: A2v, aout: A2, singular: A2i,
                       unusable: A2i, nclip: A2i, err_ring: A2R, mse: A2, trim_lo: ti.f32, trim_hi: ti.f32,
                       irls_iters: ti.i32, ambient: ti.i32, scale: ti.f32, shadow_cos: ti.f32, tukey_c: ti.f32,
                       min_usable: ti.i32, mask: ti.i32, n_rings: ti.template(), mad_steps: ti.i32,
                       steer: ti.template()):
    """Steps 1-3 of the module doc and the probe (squared error per ring of the reconstruction with max()
    restored, every sample, the clipped ones as measured) for the eight texels of a block at once."""
    S = P.shape[3]
    W = Tout.shape[1]
    for i, jb in ti.ndrange(P.shape[0], P.shape[1]):
        # pass 0: usable samples, clipped ones, T = mean of the usable used samples
        nu, nc, s0, s1, s2 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
        nblack = vecP(0.0)
        k = 0
        while k < S:
            x0, x1, x2 = P[i, jb, 0, k], P[i, jb, 1, k], P[i, jb, 2, k]
            fine = x0 >= 0.0
            u = ti.select(fine, LQ[9, k], 0.0)
            nc += ti.select(fine, 0.0, 1.0)
            nblack += ti.select(~fine & (-1.0 - x0 <= CLIP_LO) & (-1.0 - x1 <= CLIP_LO) & (-1.0 - x2 <= CLIP_LO),
                                LQ[9, k], 0.0)
            nu += u
            s0 += u * x0
            s1 += u * x1
            s2 += u * x2
            k = next_index(k, mask, steer)
        enough = nu >= ti.cast(min_usable, ti.f32)
        ni = _safe_inv(nu)
        t0, t1, t2 = ti.select(enough, s0 * ni, 0.0), ti.select(enough, s1 * ni, 0.0), ti.select(enough, s2 * ni, 0.0)
        w = t0 * t0 + t1 * t1 + t2 * t2
        valid = enough & (w > EPS_W)
        wi = 1.0 / ti.select(valid, w, 1.0)
        # pass 1: the range of q
        qmin, qmax = vecP(1e30), vecP(-1e30)
        k = 0
        while k < S:
            v = _q(P, LQ, i, jb, k, t0, t1, t2, wi)
            Q[i, jb, k] = v
            qmin = ti.min(qmin, ti.select(v >= 0.0, v, 1e30))
            qmax = ti.max(qmax, v)
            k = next_index(k, mask, steer)
        # 1. thresholds: at most m_lo samples below t_lo, at most m_hi above t_hi
        # ... but keep at least KEEP_SPARE more samples than unknowns: with few usable samples (a texel lit by 6 of
        # 50 lights) a fixed fraction would leave too few to determine n (and a), or none to spare.
        # The floor start (trimmed-irls with the ambient fitted, texels without black samples, whose shadows then
        # show the ambient): the floor f has at most FLOOR_FRAC of the samples below it, the bright reference q_ref
        # at most FLOOR_REF of them above it
        # ... and only where the least squares over every sample does not already explain the texel (RMS residual
        # above FLOOR_RES): without shadows the floor is the dimmest lit sample, not the ambient
        floor_mode = (nblack == 0.0) & (ambient != 0) & (irls_iters > 0)
        if ambient != 0 and irls_iters > 0:
            okl, al, p0, p1, p2, msel = _range_ls(Q, LQ, i, jb, vecP(0.0), vecP(1e30), vecP(0.0), vecP(0.0) > 1.0, 1,
                                                  mask, steer)
            floor_mode &= ~okl | (msel > FLOOR_RES * FLOOR_RES)
        m_lo, m_hi = ti.floor(trim_lo * nu), ti.floor(trim_hi * nu)
        spare = ti.max(nu - (3.0 + ti.cast(ambient != 0, ti.f32) + KEEP_SPARE), 0.0)
        excess = ti.max(m_lo + m_hi - spare, 0.0)
        m_lo = ti.max(m_lo - ti.ceil(0.5 * excess), 0.0)
        m_hi = ti.min(m_hi, spare - m_lo)
        m_lo = ti.select(floor_mode, ti.floor(FLOOR_FRAC * nu), m_lo)
        m_hi = ti.select(floor_mode, ti.floor(FLOOR_REF * nu), m_hi)        # the floor start: t_hi is q_ref
        lo0, hi0 = qmin, qmax + 1e-6
        lo1, hi1 = qmin - 1e-6, qmax
        for _ in range(ROUNDS):
            d0, d1 = (hi0 - lo0) * (1.0 / ARITY), (hi1 - lo1) * (1.0 / ARITY)
            cut0 = [lo0 + (c + 1) * d0 for c in ti.static(range(ARITY - 1))]
            cut1 = [lo1 + (c + 1) * d1 for c in ti.static(range(ARITY - 1))]
            nb = [vecP(0.0) for _ in ti.static(range(ARITY - 1))]
            na = [vecP(0.0) for _ in ti.static(range(ARITY - 1))]
            k = 0
            while k < S:
                v = Q[i, jb, k]
                vb = ti.select(v >= 0.0, v, 1e30)            # samples that do not count are never below
                for c in ti.static(range(ARITY - 1)):
                    nb[c] += ti.select(vb < cut0[c], 1.0, 0.0)
                    na[c] += ti.select(v > cut1[c], 1.0, 0.0)
                k = next_index(k, mask, steer)
            # the low threshold: the last cut with at most m_lo below; the high one: the first with at most m_hi
            # above
            ml, mh = vecP(0.0), vecP(0.0)
            for c in ti.static(range(ARITY - 1)):
                ml += ti.select(nb[c] <= m_lo, 1.0, 0.0)
                mh += ti.select(na[c] <= m_hi, 0.0, 1.0)
            lo0, hi0 = lo0 + ml * d0, ti.select(ml < ARITY - 1, lo0 + (ml + 1.0) * d0, hi0)
            lo1, hi1 = lo1 + mh * d1, ti.select(mh < ARITY - 1, lo1 + (mh + 1.0) * d1, hi1)
        lo2 = hi1                                                            # q_ref on the floor lanes
        # the floor start keeps the samples above f + FLOOR_TAU (q_ref - f), clearly above the texel's shadow level
        # whatever their share, less the brightest trim_hi of those (at least 3 + KEEP_SPARE kept; else the texel
        # takes the rank start [f, q_ref]); a is held at the floor (shadows measure it)
        keep_lo = ti.select(floor_mode, lo0 + FLOOR_TAU * (lo2 - lo0), lo0)
        keep_hi = hi1
        if ambient != 0 and irls_iters > 0:
            hi_f, n_above, n_floor = _high_threshold(Q, i, jb, qmin - 1e-6, qmax, keep_lo,
                                                     lo0 + FLOOR_EPS * (lo2 - lo0), trim_hi, mask, steer)
            # a shadow level is a cluster: at least FLOOR_MIN of the samples within FLOOR_EPS (q_ref - f) of f (the
            # dimmest lit samples of an unshadowed texel spread out)
            floor_mode &= (n_above >= 3.0 + KEEP_SPARE) & (n_floor >= FLOOR_MIN * nu)
            keep_hi = ti.select(floor_mode, hi_f, hi1)
            keep_lo = ti.select(floor_mode, keep_lo + 1e-6, lo0)     # strictly above
        floor = ti.select(floor_mode, lo0, 0.0)
        # 2. least squares of q (less the floor, ambient held there) on (1, l) over the kept samples
        ok, a, n0, n1, n2, mse0 = _range_ls(Q, LQ, i, jb, keep_lo, keep_hi, floor, floor_mode, ambient, mask,
                                            steer)
        live = valid & ok & (qmax - qmin > FLAT_Q)       # samples that do not vary carry no normal: singular
        a, n0, n1, n2 = ti.select(live, a, 0.0), ti.select(live, n0, 0.0), ti.select(live, n1, 0.0), \
            ti.select(live, n2, 0.0)
        # 3. IRLS with max() restored
        sigma = vecP(scale)
        med = vecP(0.0)
        amb = ti.cast(ambient != 0, ti.f32)
        vis = ti.select(floor_mode, 1.0, 0.0)         # shadow level a: the lit / shadowed split of eq. R.1
        for it in range(irls_iters):
            thr = shadow_cos * ti.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            if it < mad_steps:
                med = _mad(Q, LQ, i, jb, a, n0, n1, n2, thr, vis, ti.max(MAD_BRACKET * med, scale), ti.min(it, 1),
                           mask, steer)
                sigma = ti.max(1.4826 * med, scale)
            ci = 1.0 / (tukey_c * sigma)
            m00, m01, m02, m03 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
            m11, m12, m13, m22, m23, m33 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
            b0, b1, b2, b3 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
            k = 0
            while k < S:
                v = Q[i, jb, k]
                l0, l1, l2 = LQ[0, k], LQ[1, k], LQ[2, k]
                nl = n0 * l0 + n1 * l1 + n2 * l2
                lit = _lit(v, nl, a, thr, vis)
                # in attached shadow, or (eq. R.1) predicted lit but nearer the shadow level: q = a (with the ambient)
                shad = (v >= 0.0) & ~lit & ((nl < -thr) | (nl >= thr))
                r = ti.select(lit, v - a - nl, v - a) * ci
                tk = (1.0 - r * r) * (1.0 - r * r)
                near = ti.abs(r) < 1.0
                wl = ti.select(lit & near, tk, 0.0)
                wt = wl + ti.select(shad & near, tk, 0.0) * amb
                m00 += wt
                m01 += wl * l0
                m02 += wl * l1
                m03 += wl * l2
                m11 += wl * LQ[3, k]
                m12 += wl * LQ[4, k]
                m13 += wl * LQ[5, k]
                m22 += wl * LQ[6, k]
                m23 += wl * LQ[7, k]
                m33 += wl * LQ[8, k]
                b0 += wt * v
                wv = wl * v
                b1 += wv * l0
                b2 += wv * l1
                b3 += wv * l2
                k = next_index(k, mask, steer)
            ok2, a2, p0, p1, p2 = _solve4(m00, m01, m02, m03, m11, m12, m13, m22, m23, m33, b0, b1, b2, b3, ambient)
            take = ok2 & live
            a, n0, n1, n2 = ti.select(take, a2, a), ti.select(take, p0, n0), ti.select(take, p1, n1), \
                ti.select(take, p2, n2)
        fitted = live & (n0 * n0 + n1 * n1 + n2 * n2 >= 1e-12)       # |n| >= 1e-6
        a, n0, n1, n2 = ti.select(fitted, a, 0.0), ti.select(fitted, n0, 0.0), ti.select(fitted, n1, 0.0), \
            ti.select(fitted, n2, 0.0)
        # probe: every sample, the clipped ones as measured, max() restored
        er = [vecP(0.0) for _ in ti.static(range(MAX_RINGS))]
        for r in ti.static(range(n_rings)):
            acc = vecP(0.0)
            k = ring_range[r]
            while k < ring_range[r + 1]:
                qq = a + ti.max(_nl(LQ, k, n0, n1, n2), 0.0)
                e0 = decode(P[i, jb, 0, k]) - clamp01(t0 * qq)
                e1 = decode(P[i, jb, 1, k]) - clamp01(t1 * qq)
                e2 = decode(P[i, jb, 2, k]) - clamp01(t2 * qq)
                acc += e0 * e0 + e1 * e1 + e2 * e2
                k = next_index(k, mask, steer)
            er[r] = acc
        for l in ti.static(range(LANES)):
            j = jb * LANES + l
            if j < W:
                Tout[i, j] = vec3(t0[l], t1[l], t2[l])
                nout[i, j] = vec3(n0[l], n1[l], n2[l])
                aout[i, j] = a[l]
                singular[i, j] = ti.select(fitted[l], 0, 1)
                unusable[i, j] = ti.select(enough[l], 0, 1)
                nclip[i, j] = ti.cast(nc[l], ti.i32)
                e = vecR(0.0)
                for r in ti.static(range(MAX_RINGS)):
                    e[r] = er[r][l]
                err_ring[i, j] = e
                mse[i, j] = e.sum() / (3.0 * S)
