"""`--method trimmed` and `--method trimmed-irls` (= `robust`): a robust per-texel fit that does not lean on the
least-squares start.

Per texel, with q_k = T . p_k / |T|^2 over the used, unclipped samples (T their mean; q has mean 1 and the model
is q_k = a + max(n . l_k, 0), fit.robust):
  1. rank trimming: drop the darkest `trim_lo` and the brightest `trim_hi` fraction of the q_k (cast and attached
     shadows are the darkest, highlights the brightest, whatever the normal), by bisection on the value over a
     local copy of the q_k (no sort);
  2. least squares of q on (1, l) over the rest (ambient held at 0: on l alone);
  3. `irls_iters` IRLS steps from there (fit.robust.irls_texel's step, on the local q_k): max() restored (samples
     predicted in attached shadow measure the ambient, q_k = a), Tukey weights, which take back the lit samples the
     trimming dropped and keep out the shadowed and highlight ones.
The start does not depend on the thesis LS, which highlights and shadows can pull far off (docs/fitting.md).
Texels with fewer than `min_usable` usable samples are marked unusable (n = 0, singular).
"""
import taichi as ti

from fit.kernel_types import (A1, A1R, A1v, A2, A2R, A2i, A2v, AP, EPS_W, sample, solve_rows, store_texel, usable,
                              vec3, vec4)

MAX_SAMPLES = 256          # local copy of a texel's q_k; stacks with more lights are refused by fit.pipeline
BISECT = 12                # trimming thresholds: resolution (max q - min q) / 4096
BISECT_MAD = 8             # IRLS scale: median |residual| to 1/256 of the largest
MAD_STEPS = 2              # IRLS steps that re-estimate the scale (later ones only reweight)
FLAT_Q = 1e-4              # max q - min q below this (q has mean 1): a constant texel, singular


@ti.kernel
def fit_trimmed_kernel(P: AP, light: A1v, wuse: A1, onehot: A1R, Tout: A2v, nout: A2v, aout: A2, singular: A2i,
                       unusable: A2i, nclip: A2i, err_ring: A2R, mse: A2, trim_lo: ti.f32, trim_hi: ti.f32,
                       irls_iters: ti.i32, ambient: ti.i32, scale: ti.f32, shadow_cos: ti.f32, tukey_c: ti.f32,
                       min_usable: ti.i32):
    S = P.shape[3]
    for i, j in ti.ndrange(Tout.shape[0], Tout.shape[1]):
        nu = 0.0
        sp = vec3(0.0)
        nc = 0
        for k in range(S):
            u = usable(P, i, j, k)
            nc += ti.cast(1.0 - u, ti.i32)
            u *= wuse[k]
            sp += u * sample(P, i, j, k)
            nu += u
        T, n, a = vec3(0.0), vec3(0.0), 0.0
        sing, bad = 1, 0
        if nu < min_usable:
            bad = 1
        else:
            T = sp / nu
            w = T.dot(T)
            if w > EPS_W:
                q = ti.Vector([0.0] * MAX_SAMPLES, dt=ti.f32)     # q_k, or -1 where the sample does not count
                qmin, qmax = 1e30, -1e30
                for k in range(S):
                    v = -1.0
                    if wuse[k] * usable(P, i, j, k) > 0.0:
                        v = T.dot(sample(P, i, j, k)) / w
                        qmin = ti.min(qmin, v)
                        qmax = ti.max(qmax, v)
                    q[k] = v
                # thresholds: at most m_lo samples below t_lo, at most m_hi above t_hi
                m_lo = ti.floor(trim_lo * nu)
                m_hi = ti.floor(trim_hi * nu)
                lo0, hi0 = qmin, qmax + 1e-6
                lo1, hi1 = qmin - 1e-6, qmax
                for _ in range(BISECT):
                    mid0 = 0.5 * (lo0 + hi0)
                    mid1 = 0.5 * (lo1 + hi1)
                    below, above = 0.0, 0.0
                    for k in range(S):
                        v = q[k]
                        below += ti.select((v >= 0.0) & (v < mid0), 1.0, 0.0)
                        above += ti.select(v > mid1, 1.0, 0.0)
                    if below <= m_lo:
                        lo0 = mid0
                    else:
                        hi0 = mid0
                    if above <= m_hi:
                        hi1 = mid1
                    else:
                        lo1 = mid1
                M = ti.math.mat4(0.0)
                rhs = vec4(0.0)
                for k in range(S):
                    v = q[k]
                    if v >= lo0 and v <= hi1 and v >= 0.0:
                        l = light[k]
                        x = vec4(1.0, l[0], l[1], l[2])
                        M += x.outer_product(x)
                        rhs += v * x
                ok, a, n = solve_rows(M, rhs, ambient)
                if ok and qmax - qmin > FLAT_Q:         # samples that do not vary carry no normal: singular
                    # IRLS with max() restored on the local q_k (fit.robust.irls_texel's step, without re-reading
                    # the samples): Tukey weights, scale 1.4826 MAD of the lit residuals (first MAD_STEPS steps)
                    sigma = scale
                    for it in range(irls_iters):
                        nn = n.norm()
                        if it < MAD_STEPS:
                            rmax = 0.0
                            cnt = 0.0
                            for k in range(S):
                                nl = n.dot(light[k])
                                if q[k] >= 0.0 and nl >= shadow_cos * nn:
                                    rmax = ti.max(rmax, ti.abs(q[k] - a - nl))
                                    cnt += 1.0
                            lo, hi = 0.0, rmax
                            for _ in range(BISECT_MAD):
                                mid = 0.5 * (lo + hi)
                                below = 0.0
                                for k in range(S):
                                    nl = n.dot(light[k])
                                    lit = (q[k] >= 0.0) & (nl >= shadow_cos * nn)
                                    below += ti.select(lit & (ti.abs(q[k] - a - nl) <= mid), 1.0, 0.0)
                                if 2.0 * below >= cnt:
                                    hi = mid
                                else:
                                    lo = mid
                            sigma = ti.max(1.4826 * hi, scale)
                        c = tukey_c * sigma
                        M = ti.math.mat4(0.0)
                        rhs = vec4(0.0)
                        for k in range(S):
                            v = q[k]
                            if v >= 0.0:
                                l = light[k]
                                nl = n.dot(l)
                                if nl >= shadow_cos * nn:
                                    r = (v - a - nl) / c
                                    if ti.abs(r) < 1.0:
                                        wt = (1.0 - r * r) ** 2
                                        x = vec4(1.0, l[0], l[1], l[2])
                                        M += wt * x.outer_product(x)
                                        rhs += wt * v * x
                                elif ambient and nl < -shadow_cos * nn:     # in attached shadow: q = a
                                    r = (v - a) / c
                                    if ti.abs(r) < 1.0:
                                        wt = (1.0 - r * r) ** 2
                                        M[0, 0] += wt
                                        rhs[0] += wt * v
                        ok2, a2, n2 = solve_rows(M, rhs, ambient)
                        if ok2:
                            a, n = a2, n2
                    if n.norm() >= 1e-6:
                        sing = 0
        if sing:
            n, a = vec3(0.0), 0.0
        store_texel(P, light, onehot, i, j, T, n, a, sing, bad, nc, Tout, nout, aout, singular, unusable, nclip,
                    err_ring, mse)
