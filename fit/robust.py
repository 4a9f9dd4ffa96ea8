"""`--method ls-irls`: IRLS with max() restored and Tukey weights, started from the thesis closed form of the same
texel, and its probe, as a Taichi kernel on the arrays of `fit.lstsq.BTFFit`.

It keeps the LS start's split between shadowed, lit and highlight samples: where highlights and shadows pull the LS
far off (glossy, curved), it does not recover (docs/fitting.md, failure map). fit.robust_trimmed runs the same step
(with shadowed samples measuring the ambient) from a rank-trimmed start instead.
"""
import taichi as ti

from .kernel_types import (A1, A1R, A1v, A2, A2R, A2i, A2v, AP, guard_singular, ls_texel, sample, store_texel,
                              solve_rows, usable, vec3)

MAD_ROUNDS = 12        # the scale's bisection: rmax / 4096


@ti.func
def median_abs_residual(P: ti.template(), light: ti.template(), wuse: ti.template(), i, j, T, w, n, a, nn,
                         shadow_cos, rounds: ti.template()):
    """Median of |q_k - a - n.l_k| over the lit samples, by bisection on the value (no local arrays, no sort)."""
    rmax = 0.0
    cnt = 0
    for k in range(P.shape[3]):
        nl = n.dot(light[k])
        if wuse[k] * usable(P, i, j, k) > 0.0 and nl >= shadow_cos * nn:
            rmax = ti.max(rmax, ti.abs(T.dot(sample(P, i, j, k)) / w - a - nl))
            cnt += 1
    lo, hi = 0.0, rmax
    for _ in range(rounds):               # 12: rmax / 4096, plenty for a scale estimate
        mid = 0.5 * (lo + hi)
        below = 0
        for k in range(P.shape[3]):
            nl = n.dot(light[k])
            if wuse[k] * usable(P, i, j, k) > 0.0 and nl >= shadow_cos * nn:
                if ti.abs(T.dot(sample(P, i, j, k)) / w - a - nl) <= mid:
                    below += 1
        if 2 * below >= cnt:
            hi = mid
        else:
            lo = mid
    return hi


@ti.func
def irls_texel(P: ti.template(), light: ti.template(), wuse: ti.template(), i, j, T, n0, a0, iters, scale,
               shadow_cos, tukey_c, ambient, mad_rounds: ti.template()):
    """Robust refit of q_k = a + max(n . l_k, 0), q = T . p / |T|^2 (mean 1; the thesis LS is exactly the plain
    regression of q on (1, l)). Samples predicted in attached shadow (n . l < shadow_cos |n|) get weight 0
    (max() restored); the rest Tukey biweights with c = tukey_c sigma, sigma = 1.4826 MAD of the residuals
    (at least `scale`), which reject cast shadows (r << 0) and highlights (r >> 0). One weighted 4x4
    normal-equation solve per iteration; ambient = 0 holds a at 0. mad_rounds: bisection rounds of the scale
    (MAD_ROUNDS for `ls-irls`)."""
    w = T.dot(T)
    n, a = n0, a0
    sigma = scale
    for it in range(iters):
        nn = n.norm()
        if it < 3:                        # the scale settles in a few steps; later steps only reweight
            sigma = ti.max(1.4826 * median_abs_residual(P, light, wuse, i, j, T, w, n, a, nn, shadow_cos, mad_rounds),
                           scale)
        c = tukey_c * sigma
        M = ti.math.mat4(0.0)
        rhs = ti.math.vec4(0.0)
        for k in range(P.shape[3]):
            l = light[k]
            nl = n.dot(l)
            if wuse[k] * usable(P, i, j, k) > 0.0 and nl >= shadow_cos * nn:
                q = T.dot(sample(P, i, j, k)) / w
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


@ti.kernel
def fit_robust_kernel(P: AP, light: A1v, L: A2, wuse: A1, onehot: A1R, Tout: A2v, nout: A2v, aout: A2,
                      singular: A2i, unusable: A2i, nclip: A2i, err_ring: A2R, mse: A2, N: ti.f32, lbar: vec3,
                      Cinv: ti.math.mat3,
                      iters: ti.i32, scale: ti.f32, shadow_cos: ti.f32, tukey_c: ti.f32, min_usable: ti.i32):
    """ls-irls per texel (module doc): `iters` IRLS steps from the thesis LS start, and the probe; writes the
    maps, flags and per-ring errors."""
    S = P.shape[3]
    for i, j in ti.ndrange(Tout.shape[0], Tout.shape[1]):
        nu = 0.0
        nc = 0
        for k in range(S):
            u = usable(P, i, j, k)
            nc += ti.cast(1.0 - u, ti.i32)
            nu += wuse[k] * u
        T, n, a, sing = ls_texel(P, L, wuse, i, j, N, lbar, Cinv)
        bad = 0
        if nu < min_usable:
            sing, bad = 1, 1
        if not sing:
            n, a = irls_texel(P, light, wuse, i, j, T, n, a, iters, scale, shadow_cos, tukey_c, 1, MAD_ROUNDS)
        n, a, sing = guard_singular(n, a, sing)
        store_texel(P, light, onehot, i, j, T, n, a, sing, bad, nc, Tout, nout, aout, singular, unusable, nclip,
                    err_ring, mse)
