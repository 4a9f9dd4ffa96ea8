"""The normals of a robust fit refitted with the specular lobe modelled: what keeps a broad lobe out of the normal.

Why: a robust fit of q_k = a + max(n . l_k, 0) (fit.robust_trimmed) rejects a sharp highlight (a few samples far
above the model), but a broad lobe (Blinn exponent 10-20, up to 4x the diffuse) lifts most of the lit samples and
is no outlier any more: the normal tilts towards the view and the mean error grows to 3-6 degrees on a glossy
sphere. So, per texel, with e shared by all texels (eq. L.2 of fit.lobe), Gauss-Newton on

    q_k = a + max(n . l_k, 0) + s max(nhat . h_k, 0)^e,     nhat = n / |n|, h_k the half vector       (eq. L.3)

in the unknowns (a, n, s) (a stays 0 where the ambient is held at 0), with Tukey weights (c = TUKEY_C sigma, sigma =
1.4826 x the median |residual| of the start, at least `scale`) and, where the ambient is fitted, a sample nearer
the shadow level a than the lit prediction counted as shadowed (its residual q_k - a; eq. R.1 of docs/theory.md).
Each step solves the weighted 5x5 normal equations J^T W J dx = J^T W r, the Jacobian row of a lit sample being
(1, l_k + s e g^(e-1) (h_k - g nhat) / |n|, g^e), g = nhat . h_k; a step is taken only where it lowers the Tukey
cost, else halved (up to HALVINGS times). The lobe starts at s = 0, so the robust fit's cost is the one to beat.
Two starts per texel: the robust fit's (a, n), and IRLS from the texel's thesis LS (`ls-irls`, fit.robust),
which a broad lobe on a shadowed texel pulls less far from the basin than the rank-trimmed start; each is refined
with its own scale, and the end with the lower cost at the tighter of the two scales is taken. It replaces the
robust normal only where it lowers the robust fit's cost (at its scale) below GAIN of it and turns the normal by
at most MAX_TURN_DEG from its start; texels none of whose samples lies LOBE_MIN above the robust fit (no lobe to
model) are not refitted at all: on a matte texel with cast shadows a lobe fitted to penumbrae buys a little
cost with a worse normal, a broad highlight removed buys most of it. One thread per texel; float32 (q has mean
1; the sums have tens of terms).
Cost: the gate is one pass, tested before anything else; a texel's q_k are decoded once into a per-sample table
(Q, fit.lstsq's qscratch) that every later pass reads; g^e is taken by squaring (e is an integer, fit.lobe's
search), the lobe skipped while s = 0; a start's steps stop once a step fails every halving (the next would be the
same step).
"""
import math

import taichi as ti

from .kernel_types import A1, A1v, A2, A2v, AP, EPS_W, ls_texel, sample, solve_rows, usable, vec3, vecP

TUKEY_C = 2.0          # Tukey's c in units of sigma (as fit.robust_trimmed)
HALVINGS = 3           # step halvings tried before a step is given up
MAX_TURN_DEG = 30.0    # a texel whose normal would turn more than this keeps the robust one
VIS_SPLIT = 0.5        # ambient fitted: shadowed where q - a < VIS_SPLIT x the lit prediction (eq. R.1)
LS_IRLS_ITERS = 3      # the second start: `ls-irls`'s IRLS (fit.robust), its first steps (they set the split)
LS_SHADOW_COS = 0.05
LS_TUKEY_C = 4.685
LOBE_MIN = 0.2         # the gate: a texel no sample of which lies this far above the robust fit is left out
GAIN = 0.8             # the refit is kept where it lowers the robust fit's Tukey cost below this fraction
EXP_BITS = 10          # the lobe exponent e is an integer below 2^EXP_BITS (fit.lobe's search: 1..512)
MAD_ROUNDS = 7         # bisection rounds of the scales (largest |residual| / 128: a weight's scale)
vec5 = ti.types.vector(5, ti.f32)
AQ = ti.types.ndarray(dtype=vecP, ndim=3)     # Q[i, jb, k]: q_k of the block's eight texels (_fill_q)
mat5 = ti.types.matrix(5, 5, ti.f32)


@ti.func
def _pow_int(g, e):
    """g^e for an integer exponent 1 <= e < 2^EXP_BITS, by squaring (no log and exp a sample)."""
    p, b = 1.0, g
    for bit in ti.static(range(EXP_BITS)):
        p = ti.select((e >> bit) & 1 != 0, p * b, p)
        b *= b
    return p


@ti.func
def _residual(q, l, h, a, n, s, e, vis):
    """(r, shadowed, n . l, g, g^e) of sample (q, l, h) under eq. L.3."""
    rho = ti.max(n.norm(), 1e-12)
    nl = n.dot(l)
    g = ti.max(n.dot(h) / rho, 0.0)
    ge = 0.0
    if g > 0.0:
        ge = _pow_int(g, e)
    lit = ti.max(nl, 0.0) + s * ge
    d = q - a
    shadowed = (vis != 0) & (d < VIS_SPLIT * lit)
    return ti.select(shadowed, d, d - lit), shadowed, nl, g, ge


@ti.func
def _r(q, l, h, a, n, s, e, vis):
    """The residual of _residual alone; the lobe's power only where s > 0 (the starts have s = 0)."""
    lit = ti.max(n.dot(l), 0.0)
    if s > 0.0:
        g = ti.max(n.dot(h) / ti.max(n.norm(), 1e-12), 0.0)
        if g > 0.0:
            lit += s * _pow_int(g, e)
    d = q - a
    return ti.select((vis != 0) & (d < VIS_SPLIT * lit), d, d - lit)


@ti.func
def _q(Q: ti.template(), i, j, k):
    """q_k of texel (i, j) from the table _fill_q wrote; below 0 where sample k does not count."""
    return Q[i, j >> 3, k][j & 7]


@ti.func
def _fill_q(P: ti.template(), Q: ti.template(), wuse: ti.template(), i, j, T, w):
    """Q[i, j >> 3, k][j & 7] = q_k = T . p_k / |T|^2 of every sample, -1 where it is clipped or not used: the
    samples decoded once per texel, not once per pass over them."""
    for k in range(P.shape[3]):
        Q[i, j >> 3, k][j & 7] = ti.select(wuse[k] * usable(P, i, j, k) > 0.0, T.dot(sample(P, i, j, k)) / w, -1.0)


@ti.func
def _gate(Q: ti.template(), light: ti.template(), i, j, a, n, vis):
    """The largest residual of the robust fit (a, n, no lobe) over the counted samples: the gate's test."""
    rmax = -1e30
    for k in range(Q.shape[2]):
        q = _q(Q, i, j, k)
        if q >= 0.0:
            rmax = ti.max(rmax, _r(q, light[k], light[k], a, n, 0.0, 1, vis))
    return rmax


@ti.func
def _cost(Q: ti.template(), light: ti.template(), half: ti.template(), i, j, a, n, s,
          e, vis, c):
    """Tukey cost sum_k rho(r_k / c) (rho = 1 - (1 - x^2)^3, capped at 1) over the usable samples."""
    acc = 0.0
    for k in range(Q.shape[2]):
        q = _q(Q, i, j, k)
        if q >= 0.0:
            r = _r(q, light[k], half[k], a, n, s, e, vis)
            x = ti.min((r / c) ** 2, 1.0)
            acc += 1.0 - (1.0 - x) ** 3
    return acc


@ti.func
def _abs_residual(Q: ti.template(), light: ti.template(), half: ti.template(), i, j, k, a, n, s, e, vis, nn,
                  lit: ti.template()):
    """(counted, |r_k|): eq. L.3's residual over the usable samples, or with `lit` fit.robust's q_k - a - n . l_k
    over the usable samples predicted lit (n . l_k >= LS_SHADOW_COS |n|)."""
    q = _q(Q, i, j, k)
    ok = q >= 0.0
    r = 0.0
    if ti.static(lit):
        nl = n.dot(light[k])
        ok = ok & (nl >= LS_SHADOW_COS * nn)
        r = q - a - nl
    else:
        r = _r(q, light[k], half[k], a, n, s, e, vis)
    return ok, ti.abs(r)


@ti.func
def _median_abs(Q: ti.template(), light: ti.template(), half: ti.template(), i, j, a, n, s, e, vis,
                lit: ti.template()):
    """The median |r_k| of _abs_residual as the bisection of fit.robust.median_abs_residual finds it in MAD_ROUNDS
    rounds: the smallest multiple g rmax / 2^MAD_ROUNDS that at least half the counted samples lie at or below.
    Searched 8-ary (seven thresholds counted in one pass over the samples: 3 passes for 7 rounds), the same point
    in fewer passes; no local arrays, no sort."""
    nn = n.norm()
    rmax, cnt = 0.0, 0
    for k in range(Q.shape[2]):
        ok, x = _abs_residual(Q, light, half, i, j, k, a, n, s, e, vis, nn, lit)
        if ok:
            rmax = ti.max(rmax, x)
            cnt += 1
    grid = 1.0 / (2 ** MAD_ROUNDS)
    lo, hi = 0, 2 ** MAD_ROUNDS
    while hi - lo > 1:                     # the bracket [lo, hi] in grid steps, cut into (up to) eight each pass
        step = ti.max((hi - lo) // 8, 1)
        m_thr = (hi - lo) // step - 1      # thresholds lo + step, ..., hi - step
        thr = ti.Vector([rmax * (ti.cast(lo + (m + 1) * step, ti.f32) * grid) for m in range(7)])
        below = ti.Vector.zero(ti.i32, 7)
        for k in range(Q.shape[2]):
            ok, x = _abs_residual(Q, light, half, i, j, k, a, n, s, e, vis, nn, lit)
            if ok:
                below += ti.select(x <= thr, 1, 0)
        first = m_thr + 1                  # the first threshold holding half the samples (m_thr + 1: the bracket's top)
        for m in ti.static(range(6, -1, -1)):
            if m < m_thr and 2 * below[m] >= cnt:
                first = m + 1
        hi = lo + first * step
        lo = hi - step
    return rmax * (ti.cast(hi, ti.f32) * grid)


@ti.func
def _mad(Q: ti.template(), light: ti.template(), half: ti.template(), i, j, a, n, s, e, vis):
    """Median |r_k| of eq. L.3 over the usable samples (_median_abs)."""
    return _median_abs(Q, light, half, i, j, a, n, s, e, vis, 0)


@ti.func
def _lit_mad(Q: ti.template(), light: ti.template(), i, j, n, a):
    """fit.robust.median_abs_residual on the q table: the median of |q_k - a - n . l_k| over the samples predicted
    lit (n . l_k >= LS_SHADOW_COS |n|), to rmax / 2^MAD_ROUNDS (_median_abs)."""
    return _median_abs(Q, light, light, i, j, a, n, 0.0, 1, 0, 1)


@ti.func
def _ls_irls(Q: ti.template(), light: ti.template(), i, j, n0, a0, scale, ambient):
    """The second start: LS_IRLS_ITERS steps of `ls-irls`'s IRLS (fit.robust.irls_texel, the same step) from the
    texel's thesis LS (n0, a0), on the q table: samples predicted in attached shadow weigh 0, the others Tukey
    biweights (c = LS_TUKEY_C sigma, sigma = 1.4826 x _lit_mad, at least `scale`); one 4x4 solve a step."""
    n, a = n0, a0
    for it in range(LS_IRLS_ITERS):
        nn = n.norm()
        c = LS_TUKEY_C * ti.max(1.4826 * _lit_mad(Q, light, i, j, n, a), scale)
        M = ti.math.mat4(0.0)
        rhs = ti.math.vec4(0.0)
        for k in range(Q.shape[2]):
            l = light[k]
            q, nl = _q(Q, i, j, k), n.dot(l)
            if q >= 0.0 and nl >= LS_SHADOW_COS * nn:
                r = (q - a - nl) / c
                if ti.abs(r) < 1.0:
                    wt = (1.0 - r * r) ** 2
                    x = ti.math.vec4(1.0, l[0], l[1], l[2])
                    M += wt * x.outer_product(x)
                    rhs += wt * q * x
        ok, a1, n1 = solve_rows(M, rhs, ambient)
        if ok:
            a, n = a1, n1
    return n, a


@ti.func
def _solve5(M, b, ambient):
    """M dx = b for the symmetric 5x5 normal equations (Gaussian elimination, a ridge of 1e-6 of the mean
    diagonal); ambient = 0 pins dx[0] at 0."""
    A = M + mat5(0.0)
    y = b + vec5(0.0)
    if ambient == 0:
        for m in ti.static(range(5)):
            A[0, m] = 0.0
            A[m, 0] = 0.0
        A[0, 0] = 1.0
        y[0] = 0.0
    ridge = 1e-6 * (A[0, 0] + A[1, 1] + A[2, 2] + A[3, 3] + A[4, 4]) / 5.0 + 1e-12
    for m in ti.static(range(5)):
        A[m, m] += ridge
    for p in ti.static(range(5)):
        inv = 1.0 / A[p, p]
        for r in ti.static(range(p + 1, 5)):
            f = A[r, p] * inv
            for c in ti.static(range(p, 5)):
                A[r, c] -= f * A[p, c]
            y[r] -= f * y[p]
    x = vec5(0.0)
    for p in ti.static(range(4, -1, -1)):
        acc = y[p]
        for c in ti.static(range(p + 1, 5)):
            acc -= A[p, c] * x[c]
        x[p] = acc / A[p, p]
    return x


@ti.func
def _normal_equations(Q: ti.template(), light: ti.template(), half: ti.template(), i, j,
                      an, nn, s, e, vis, c):
    """J^T W J and J^T W r of eq. L.3 at (an, nn, s), Tukey weights at scale c, and the largest residual."""
    M = mat5(0.0)
    b = vec5(0.0)
    rmax = -1e30
    rho = ti.max(nn.norm(), 1e-12)
    nh = nn / rho
    for k in range(Q.shape[2]):
        q = _q(Q, i, j, k)
        if q >= 0.0:
            l, h = light[k], half[k]
            r, shadowed, nl, g, ge = _residual(q, l, h, an, nn, s, e, vis)
            rmax = ti.max(rmax, r)
            x = r / c
            if ti.abs(x) < 1.0:
                wt = (1.0 - x * x) ** 2
                J = vec5(1.0, 0.0, 0.0, 0.0, 0.0)
                if shadowed == 0:
                    dlobe = vec3(0.0)
                    if g > 0.0:
                        dlobe = s * e * (ge / g) / rho * (h - g * nh)      # g^(e-1) = g^e / g
                    dn = dlobe + ti.select(nl > 0.0, 1.0, 0.0) * l
                    J = vec5(1.0, dn[0], dn[1], dn[2], ge)
                M += wt * J.outer_product(J)
                b += wt * r * J
    return M, b, rmax


@ti.func
def _gauss_newton(Q: ti.template(), light: ti.template(), half: ti.template(), i, j,
                  a0, n0, s0, e, vis, c, iters, ambient):
    """`iters` damped Gauss-Newton steps of eq. L.3 from (a0, n0, s0) (module doc). -> (a, n, s, Tukey cost)."""
    an = 0.0
    nn = vec3(0.0)
    s = 0.0
    cost = 0.0
    an = a0
    nn = n0
    s = s0
    cost = _cost(Q, light, half, i, j, an, nn, s, e, vis, c)
    stuck = 0
    for it in range(iters):
        if stuck != 0:             # no step lowered the cost: the next would be the same step (nothing moved)
            break
        M, b, rmax = _normal_equations(Q, light, half, i, j, an, nn, s, e, vis, c)
        dx = _solve5(M, b, ambient)
        t = 1.0
        done = 0
        for hv in range(HALVINGS + 1):
            if done == 0:
                a2 = an + t * dx[0]
                n2 = nn + t * vec3(dx[1], dx[2], dx[3])
                s2 = ti.max(s + t * dx[4], 0.0)
                c2 = _cost(Q, light, half, i, j, a2, n2, s2, e, vis, c)
                if c2 < cost and n2.norm() >= 1e-6:
                    an = a2
                    nn = n2
                    s = s2
                    cost = c2
                    done = 1
                t *= 0.5
        stuck = 1 - done
    return an, nn, s, cost


@ti.kernel
def refine_normals(P: AP, Q: AQ, light: A1v, L: A2, half: A1v, wuse: A1, T: A2v, n: A2v, a: A2, e: ti.i32,
                   ambient: ti.i32, iters: ti.i32, scale: ti.f32, min_turn_cos: ti.f32, N: ti.f32, lbar: vec3,
                   Cinv: ti.math.mat3):
    """Eq. L.3 by Gauss-Newton for every fitted texel from two starts, the robust fit's (a, n) and IRLS from the
    texel's thesis LS (fit.robust), each with the lobe at 0 and its own scale; the end with the lower Tukey cost at
    the tighter of the two scales is kept where it turns the normal by at most MAX_TURN_DEG and lowers the robust
    fit's cost (at its scale) below GAIN of it; n and a in place (module doc). Q: per-sample scratch (_fill_q)."""
    for i, j in T:
        Tt, nstart = T[i, j], n[i, j]
        if Tt.dot(Tt) > EPS_W and nstart.norm() >= 1e-6:
            w = Tt.dot(Tt)
            _fill_q(P, Q, wuse, i, j, Tt, w)
            a_in = ti.select(ambient != 0, a[i, j], 0.0)
            sl = 0.0                       # the lobe starts at 0: the robust fit's cost is the one to beat
            vis = ambient
            # the gate, first: a texel none of whose samples lies LOBE_MIN (q has mean 1) above the robust fit has
            # no lobe to model and keeps the robust normal (one pass over its samples, nothing else)
            if _gate(Q, light, i, j, a_in, nstart, vis) >= LOBE_MIN:
                c = TUKEY_C * ti.max(1.4826 * _mad(Q, light, half, i, j, a_in, nstart, sl, e, vis), scale)
                cost0 = _cost(Q, light, half, i, j, a_in, nstart, 0.0, e, vis, c)   # the robust fit's
                aa, na, sa, ca = _gauss_newton(Q, light, half, i, j, a_in, nstart, sl, e, vis, c, iters, ambient)
                best_a, best_n, best_from, best_c = aa, na, nstart, ca
                # the second start: IRLS from the thesis LS of the texel (`ls-irls`)
                _t, nl0, al0, sing = ls_texel(P, L, wuse, i, j, N, lbar, Cinv)
                if sing == 0:
                    nb0, ab0 = _ls_irls(Q, light, i, j, nl0, al0, scale, ambient)
                    if nb0.norm() >= 1e-6:
                        ab0 = ti.select(ambient != 0, ab0, 0.0)
                        cB = TUKEY_C * ti.max(1.4826 * _mad(Q, light, half, i, j, ab0, nb0, sl, e, vis), scale)
                        ab, nb, sb, cb = _gauss_newton(Q, light, half, i, j, ab0, nb0, sl, e, vis, cB, iters,
                                                       ambient)
                        cm = ti.min(c, cB)             # both ends judged with the tighter of the two scales
                        if _cost(Q, light, half, i, j, ab, nb, sb, e, vis, cm) < \
                                _cost(Q, light, half, i, j, aa, na, sa, e, vis, cm):
                            best_a, best_n, best_from = ab, nb, nb0
                            best_c = _cost(Q, light, half, i, j, ab, nb, sb, e, vis, c)
                if best_n.dot(best_from) >= min_turn_cos * best_n.norm() * best_from.norm() and best_c < GAIN * cost0:
                    n[i, j] = best_n
                    a[i, j] = best_a


def refine(fit, e, ambient=True, iters=4, scale=0.01):
    """Eq. L.3 for every fitted texel of `fit` (fit.lstsq.BTFFit after a robust fit) at the shared exponent e;
    fit.n and fit.amb in place; fit.qscratch (H, nb, S) of 8-vectors is its per-sample scratch. e: an integer in
    1 .. 2^EXP_BITS - 1 (ValueError otherwise)."""
    if int(e) != e or not 1 <= int(e) < 2 ** EXP_BITS:
        raise ValueError(f"robust_lobe.refine: the exponent must be an integer in 1..{2 ** EXP_BITS - 1}, got {e!r}")
    refine_normals(fit.P, fit.qscratch, fit.light, fit.lightp, fit.half, fit.wuse, fit.T, fit.n, fit.amb, int(e),
                   int(bool(ambient)), int(iters), float(scale), math.cos(math.radians(MAX_TURN_DEG)),
                   *fit.shared_args())
