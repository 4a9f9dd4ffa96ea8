"""Specular map exponent: exact sweep of the total deviation over every integer n = 1..1024 (table 4.1).

Variants: thesis (eq. 4.29)  P' = b + max(n^ . h_i, 0)^n L     (n^ = fitted unit normal)
          improved (eq. 4.30) P'' = b + (n_s . h_i)^n L,  n_s = (0, 0, 1)
with b = T (a + n . l_i) the diffuse reconstruction and L the specular map (residual of sample #1).

Why not 1024 probes: that is 1024 reads of the stack (~16 G evaluations at 256^2 x 81). Instead each
(texel, sample, channel) term (o - clip(b + g^n L, 0, 1))^2 is split into
  * its unclipped quadratic (o - b)^2 - 2 (o - b) L g^n + L^2 g^2n, i.e. weights on the powers g^n and (g^2)^n.
    Those are accumulated in bins of log(-log g) (relative width 1/200) with the first four moments of
    eps = log g - log g_bin, so sum_e w_e g_e^n = sum_bins g_bin^n (M0 + n M1 + n^2 M2/2 + n^3 M3/6)
    (relative error <~ 3e-6 wherever g^n is not negligible);
  * an exact correction for the clipped range of n only. b + g^n L is monotone in n, so a term is clipped
    over an interval of n; it is walked until g^n |L| < 1e-7 and the rest is a constant (suffix sum).
One pass over the data per variant (both variants in the same pass), then a tiny evaluation per n.
"""
import math

import numpy as np
import taichi as ti

from .kernel_types import A1, A1i, A1R, A1v, A2, A2v, A3, AP, exp64, log64, sample, vecR

KMAX = 1024
NBINS = 4000
SLICE_TEXELS = 16384  # texels a sweep launch visits per sample: short launches (Ctrl-C between them); a driver's
                      # cap on a thread's loop iterations cuts them further (SweepConfig)
LMIN = 1e-7          # -log g below this: bin 0, g treated as 1 (+ moments)
RHO = 1.0 / 200.0    # relative bin width in -log g
LMAX = 30.0          # g < e^-30: g^n negligible for every n >= 1
LOG_LMIN = math.log(LMIN)
LOG_STEP = math.log(1.0 + RHO)
INV_LOG_STEP = 1.0 / LOG_STEP
LOG2 = math.log(2.0)
# -log g at the bin centres (bin 0: g = 1)
CENTERS = np.concatenate([[0.0], np.exp(LOG_LMIN + (np.arange(1, NBINS) - 0.5) * LOG_STEP)])


class SweepConfig:
    """How the sweep's launches are cut, read at every sweep.
    loop_budget: loop iterations one thread may run in one launch (the app sets it below the driver's cap where a
    driver ends a thread's loops after a fixed number of iterations in all, app/taichi_tuning/backend_probe.py;
    the default is no cut). A sample's thread then goes over a slice's texels in several launches, in the same
    order, so the sums are the same bits whatever the budget."""
    loop_budget = 1 << 30


D1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
D2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
D3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
D4 = ti.types.ndarray(dtype=ti.f64, ndim=4)
A3R = ti.types.ndarray(dtype=vecR, ndim=3)


class SpecularSweep:
    """The exponent sweep (eq. 4.29/4.30) on a fitted BTFFit: `sweep()` the total error of every exponent
    1..kmax, thesis and improved variants. Refuses (RuntimeError) a fit whose specular_map() has not run."""

    def __init__(self, fit, kmax=KMAX):
        if not fit.spec_ready:                   # L_specular is the sweep's input, made by the fit's specular_map()
            raise RuntimeError("SpecularSweep: call fit.specular_map() after the fit first")
        self.fit, self.kmax = fit, kmax
        S, H, W = fit.S, fit.H, fit.W
        # per-sample rows: the outer parallel loop runs over samples, so each thread owns its rows (no contention)
        self.bins = ti.ndarray(ti.f64, shape=(2, S, NBINS, 4))
        self.const = ti.ndarray(ti.f64, shape=(2, S))
        self.corr = ti.ndarray(ti.f64, shape=(2, S, kmax + 2))
        self.suffix = ti.ndarray(ti.f64, shape=(2, S, kmax + 2))
        self.acc = ti.ndarray(ti.f64, shape=(4, S))          # a slice's running sums per sample, across launches
        self.cursor = ti.ndarray(ti.i32, shape=S)            # the next texel of the slice per sample
        self.launches = 0                                    # accumulation launches of the last sweep
        self.tot = ti.ndarray(ti.f64, shape=(2, NBINS, 4))
        self.curve = ti.ndarray(ti.f64, shape=(2, kmax + 1))
        self.err_ring = ti.ndarray(vecR, shape=(2, H, W))   # per-ring squared errors, chosen n; numpy (2, H, W, 8)
        self.mse = ti.ndarray(ti.f32, shape=(2, H, W))
        self.hz_pow = ti.ndarray(ti.f32, shape=S)    # (n_s . h_i)^n for the probe, shared by all texels
        self.centers = ti.ndarray(ti.f64, shape=NBINS)
        self.centers.from_numpy(CENTERS)

    def sweep(self, robust=False):
        """-> (ns, sse_thesis, sse_improved): total squared error for every n = 1..kmax, both variants."""
        f = self.fit
        H, W = f.T.shape[0], f.T.shape[1]
        rows = max(1, SLICE_TEXELS // max(W, 1))
        for a in (self.bins, self.const, self.corr, self.suffix):
            a.fill(0.0)
        # the most loop iterations one texel costs a thread: its own, and the clip walks of 3 channels x 2 variants
        worst = 1 + 6 * self.kmax
        budget = max(int(SweepConfig.loop_budget), worst)
        self.launches = 0
        for y0 in range(0, H, rows):        # slices of rows: a launch stays short (Ctrl-C is seen between them)
            y1 = min(H, y0 + rows)
            self.acc.fill(0.0)
            self.cursor.fill(0)
            while True:                     # one launch, unless a thread's loop budget ends it before the slice's end
                left = _accumulate(f.P, f.light, f.half, f.wuse, f.T, f.n, f.amb, f.spec, self.centers, self.bins,
                                   self.const, self.corr, self.suffix, self.acc, self.cursor, bool(robust), self.kmax,
                                   y0, y1, budget, worst)
                self.launches += 1
                if left == 0:
                    break
        _reduce(self.bins, self.tot)
        _evaluate(self.tot, self.centers, self.curve)
        curve = self.curve.to_numpy()[:, 1:]
        const = self.const.to_numpy().sum(axis=1)
        corr = self.corr.to_numpy().sum(axis=1)[:, 1:self.kmax + 1]
        suffix = np.cumsum(self.suffix.to_numpy().sum(axis=1), axis=1)[:, 1:self.kmax + 1]
        sse = const[:, None] + curve + corr + suffix
        return np.arange(1, self.kmax + 1), sse[0], sse[1]

    def probe(self, k_thesis, k_improved, robust=False):
        """Exact reconstruction with the specular term at the chosen exponents; per-ring squared errors."""
        f = self.fit
        hz = f.half.to_numpy()[:, 2].astype(np.float64)
        self.hz_pow.from_numpy((np.maximum(hz, 0) ** float(k_improved)).astype(np.float32))
        _probe(f.P, f.light, f.half, f.ring_onehot, f.T, f.n, f.amb, f.spec, self.hz_pow, self.err_ring, self.mse,
               float(k_thesis), bool(robust))


@ti.func
def _bin(bins: ti.template(), centers: ti.template(), v, i, ell, log_ell, wt):
    """Add weight wt on the power g^n with -log g = ell (moments of eps = log g - log g_bin).
    Row (v, i) belongs to one thread (outer loop over samples), so plain read-modify-write, no atomics."""
    if ell < LMAX and wt != 0.0:
        b = 0
        if ell >= LMIN:
            b = 1 + ti.cast(ti.floor((log_ell - LOG_LMIN) * INV_LOG_STEP), ti.i32)
        if b < NBINS:
            e = centers[b] - ell
            e2 = e * e
            bins[v, i, b, 0] = bins[v, i, b, 0] + wt
            bins[v, i, b, 1] = bins[v, i, b, 1] + wt * e
            bins[v, i, b, 2] = bins[v, i, b, 2] + wt * e2
            bins[v, i, b, 3] = bins[v, i, b, 3] + wt * e2 * e


@ti.func
def _clip_corr(corr: ti.template(), suffix: ti.template(), v, i, o, b, L, g, kmax):
    """Exact correction (o - clip(v))^2 - (o - v)^2 over the clipped n-range of one term.
    b + g^n L lies between b and b + g L for every n, so both in [0, 1] means never clipped.
    Returns the iterations its walk ran (the sweep's loop budget)."""
    v1 = b + g * L
    walked = 0
    if v1 < 0.0 or v1 > 1.0 or b < 0.0 or b > 1.0:
        gk = ti.f64(1.0)
        for k in range(1, kmax + 1):
            walked += 1
            gk *= g
            s = gk * L
            if ti.abs(s) < 1e-7:
                if b < 0.0 or b > 1.0:
                    cb = ti.math.clamp(b, 0.0, 1.0)
                    suffix[v, i, k] = suffix[v, i, k] + (o - cb) ** 2 - (o - b) ** 2
                break
            x = b + s
            if x < 0.0 or x > 1.0:
                cx = ti.math.clamp(x, 0.0, 1.0)
                corr[v, i, k] = corr[v, i, k] + (o - cx) ** 2 - (o - x) ** 2
    return walked


@ti.func
def _term(corr: ti.template(), suffix: ti.template(), v, i, p, bb, L, g, kmax):
    """One (texel, sample): constant part, the weights on g^n and g^2n, and the clip corrections; and the
    iterations of its clip walks."""
    w1 = ti.f64(0.0)
    w2 = ti.f64(0.0)
    c0 = ti.f64(0.0)
    walked = 0
    for c in ti.static(range(3)):
        o = ti.cast(p[c], ti.f64)
        b = ti.cast(bb[c], ti.f64)
        Lc = ti.cast(L[c], ti.f64)
        c0 += (o - b) ** 2
        w1 += -2.0 * (o - b) * Lc
        w2 += Lc * Lc
        if g > 0.0:
            walked += _clip_corr(corr, suffix, v, i, o, b, Lc, g, kmax)
        elif b < 0.0 or b > 1.0:
            cb = ti.math.clamp(b, 0.0, 1.0)
            suffix[v, i, 1] = suffix[v, i, 1] + (o - cb) ** 2 - (o - b) ** 2
    return c0, w1, w2, walked


@ti.kernel
def _accumulate(P: AP, light: A1v, half: A1v, wuse: A1, Tm: A2v, nm: A2v, am: A2, Lm: A2v, centers: D1, bins: D4,
                const: D2, corr: D3, suffix: D3, acc: D2, cursor: A1i, robust: ti.template(), kmax: ti.i32, y0: ti.i32,
                y1: ti.i32, budget: ti.i32, worst: ti.i32) -> ti.i32:
    """The sweep's sums over the texel rows y0..y1-1, added to what earlier slices left (the arrays start at zero).
    Sample i's thread goes over the slice's texels in order from cursor[i], while its loop iterations stay within
    budget (each texel costs at most `worst`); its running sums wait in acc between launches. At the slice's end
    they join const and the bins. Returns how many samples have texels of the slice left."""
    W, S = Tm.shape[1], P.shape[3]
    n_tex = (y1 - y0) * W
    left = 0
    for i in range(S):
        if wuse[i] > 0.0 and cursor[i] < n_tex:
            l = light[i]
            h = half[i]
            gi = ti.cast(h[2], ti.f64)                       # improved: n_s . h = h_z (eq. 4.30)
            ct = acc[0, i]
            ci = acc[1, i]
            w1i = acc[2, i]
            w2i = acc[3, i]
            t = cursor[i]
            used = 0
            while t < n_tex and used + worst <= budget:
                y, x = y0 + t // W, t % W
                T = Tm[y, x]
                n = nm[y, x]
                L = Lm[y, x]
                p = sample(P, y, x, i)
                nl = n.dot(l)
                if ti.static(robust):
                    nl = ti.max(nl, 0.0)
                bb = T * (am[y, x] + nl)
                nn = n.norm()
                nh = h[2]
                if nn > 0.0:
                    nh = n.dot(h) / nn
                g = ti.cast(ti.max(nh, 0.0), ti.f64)         # thesis: fitted normal (eq. 4.29)
                c0, w1, w2, k0 = _term(corr, suffix, 0, i, p, bb, L, g, kmax)
                ct += c0
                if g > 0.0:
                    ell = -log64(g)
                    log_ell = log64(ti.max(ell, 1e-300))
                    _bin(bins, centers, 0, i, ell, log_ell, w1)
                    _bin(bins, centers, 0, i, 2.0 * ell, log_ell + LOG2, w2)     # (g^2)^n
                c0, w1, w2, k1 = _term(corr, suffix, 1, i, p, bb, L, gi, kmax)
                ci += c0
                w1i += w1
                w2i += w2
                used += 1 + k0 + k1
                t += 1
            cursor[i] = t
            acc[0, i] = ct
            acc[1, i] = ci
            acc[2, i] = w1i
            acc[3, i] = w2i
            if t < n_tex:
                left += 1
            else:
                const[0, i] = const[0, i] + ct               # (row i is this thread's: no atomics)
                const[1, i] = const[1, i] + ci
                if gi > 0.0:                                 # g shared by all texels: bin once
                    ell_i = -log64(gi)
                    log_i = log64(ti.max(ell_i, 1e-300))
                    _bin(bins, centers, 1, i, ell_i, log_i, w1i)
                    _bin(bins, centers, 1, i, 2.0 * ell_i, log_i + LOG2, w2i)
    return left


@ti.kernel
def _reduce(bins: D4, tot: D3):
    for v, b, m in ti.ndrange(2, NBINS, 4):
        s = ti.f64(0.0)
        for i in range(bins.shape[1]):
            s += bins[v, i, b, m]
        tot[v, b, m] = s


@ti.kernel
def _evaluate(tot: D3, centers: D1, curve: D2):
    for v, k in ti.ndrange(2, curve.shape[1]):
        if k >= 1:
            kf = ti.cast(k, ti.f64)
            s = ti.f64(0.0)
            for b in range(NBINS):
                m0, m1, m2, m3 = tot[v, b, 0], tot[v, b, 1], tot[v, b, 2], tot[v, b, 3]
                c = centers[b]
                if (m0 != 0.0 or m1 != 0.0 or m2 != 0.0 or m3 != 0.0) and c * kf < 60.0:
                    s += exp64(-c * kf) * (m0 + kf * m1 + kf * kf * 0.5 * m2 + kf * kf * kf / 6.0 * m3)
            curve[v, k] = s


@ti.kernel
def _probe(P: AP, light: A1v, half: A1v, onehot: A1R, Tm: A2v, nm: A2v, am: A2, Lm: A2v, hz_pow: A1,
           err_ring: A3R, mse: A3, k_thesis: ti.f32, robust: ti.template()):
    S = P.shape[3]
    for y, x in ti.ndrange(Tm.shape[0], Tm.shape[1]):
        T, n, a, L = Tm[y, x], nm[y, x], am[y, x], Lm[y, x]
        nn = n.norm()
        acc_t = vecR(0.0)
        acc_i = vecR(0.0)
        for k in range(S):
            l, h = light[k], half[k]
            nl = n.dot(l)
            if ti.static(robust):
                nl = ti.max(nl, 0.0)
            b = T * (a + nl)
            nh = h[2]
            if nn > 0.0:
                nh = n.dot(h) / nn
            p = sample(P, y, x, k)
            dt = p - ti.math.clamp(b + ti.pow(ti.max(nh, 0.0), k_thesis) * L, 0.0, 1.0)   # eq. 4.29
            di = p - ti.math.clamp(b + hz_pow[k] * L, 0.0, 1.0)                          # eq. 4.30
            acc_t += dt.dot(dt) * onehot[k]
            acc_i += di.dot(di) * onehot[k]
        err_ring[0, y, x] = acc_t
        err_ring[1, y, x] = acc_i
        mse[0, y, x] = acc_t.sum() / (3.0 * S)
        mse[1, y, x] = acc_i.sum() / (3.0 * S)
