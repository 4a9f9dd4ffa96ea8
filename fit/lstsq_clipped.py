"""The thesis least squares (eq. 4.21-4.27) for the texels that have clipped samples, over their usable samples.

Clipped samples (saturated, black, not finite: fit.kernel_types) carry no measurement the model can use, so they
never enter the fit. The block kernels (fit.lstsq, fit.lstsq_rings) count them per texel (nclip) and leave those
texels' errors out; this kernel refits each such texel with its own light set: with u_k = 1 for the used,
unclipped samples, N_u = sum u_k, lbar_u = sum u_k l_k / N_u, C_u = sum u_k l_k l_k^T - N_u lbar_u lbar_u^T,
    T = sum u_k p_k / N_u,   w = |T|^2,   n = C_u^-1 (sum_k u_k (T . p_k) l_k - N_u w lbar_u) / w,   a = 1 - lbar_u . n
(the closed form of fit.lstsq's module doc with the texel's own shared block). It runs in fit.lstsq's block
layout, eight texels a thread with 8-wide sums, solve and probe, on the blocks that hold a clipped texel (about a
fifth of the blocks of the wool stack, which costs about a third of a stream pass). A texel with fewer than
`min_usable` usable samples, or whose usable lights cannot separate normal and ambient (C_u near singular), is
unusable: n = 0, a = 0, singular, and marked in `unusable`. Its probe (squared error per ring over every sample, the
clipped ones as measured) goes into err_ring and, summed per block, into err_cblk, which add_clipped_errors adds to
the ring totals. Texels without clipped samples are only marked usable: one read of nclip each.
"""
import taichi as ti

from .loop_steer import next_index, once_bound, once_next
from .kernel_types import A1, A1d, A1i, A2, A2R, A2i, A2v, AP, EPS_W, LANES, MAX_RINGS, clamp01, vec3, vecP, vecR

MIN_SPREAD = 1e-6       # det(C_u) / (tr(C_u) / 3)^3 below this: the usable lights lie on one cone (or plane)


@ti.func
def _usable_channel(P: ti.template(), L: ti.template(), wuse: ti.template(), i, jb, c: ti.template(), mask,
                   steer: ti.template()):
    """Over the used, unclipped samples of the eight texels of block (i, jb), channel c, 8-wide: (sum_k u_k p_ck,
    sum_k u_k p_ck l_k) and, in channel 0's pass, (N_u, sum_k u_k l_k, the six entries of sum_k u_k l_k l_k^T). A
    clipped sample is negative in every channel (fit.kernel_types), so each channel's own sign tells u_k.
    Stepped by fit.loop_steer.next_index."""
    sp, m0, m1, m2 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
    nu, s0, s1, s2 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
    q00, q01, q02, q11, q12, q22 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
    k = 0
    while k < P.shape[3]:
        x = P[i, jb, c, k]
        u = ti.select(x >= 0.0, wuse[k], 0.0)
        p = u * ti.select(x >= 0.0, x, 0.0)
        l0, l1, l2 = L[0, k], L[1, k], L[2, k]
        sp += p
        m0 += p * l0
        m1 += p * l1
        m2 += p * l2
        if ti.static(c == 0):
            nu += u
            s0 += u * l0
            s1 += u * l1
            s2 += u * l2
            q00 += u * (l0 * l0)
            q01 += u * (l0 * l1)
            q02 += u * (l0 * l2)
            q11 += u * (l1 * l1)
            q12 += u * (l1 * l2)
            q22 += u * (l2 * l2)
        k = next_index(k, mask, steer)
    return sp, m0, m1, m2, nu, s0, s1, s2, q00, q01, q02, q11, q12, q22


@ti.func
def refit_lanes(P: ti.template(), L: ti.template(), wuse: ti.template(), ring_range: ti.template(), i, jb, has,
                Tout: ti.template(), nout: ti.template(), aout: ti.template(), singular: ti.template(),
                unusable: ti.template(), err_ring: ti.template(), mse: ti.template(), min_usable, one, mask,
                n_rings: ti.template(), steer: ti.template()):
    """The refit of the lanes of block (i, jb) where has > 0 (sums, solve and probe 8-wide, lane l = texel
    8 jb + l): writes those texels' maps, unusable flag and per-ring errors; -> their per-ring errors summed
    (vecR)."""
    S = P.shape[3]
    W = Tout.shape[1]
    eb = vecR(0.0)
    sp0, mr0, mr1, mr2, nu, sl0, sl1, sl2, c00, c01, c02, c11, c12, c22 = _usable_channel(P, L, wuse, i, jb,
                                                                                          0, mask, steer)
    sp1, mg0, mg1, mg2, _, _, _, _, _, _, _, _, _, _ = _usable_channel(P, L, wuse, i, jb, 1, mask, steer)
    sp2, mb0, mb1, mb2, _, _, _, _, _, _, _, _, _, _ = _usable_channel(P, L, wuse, i, jb, 2, mask, steer)
    t0, t1, t2 = vecP(0.0), vecP(0.0), vecP(0.0)
    n0, n1, n2, av = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
    ok, bad = vecP(0.0), vecP(0.0)
    it = 0
    while it < once_bound(one, steer):     # the closed form, 8-wide, in a one-trip loop (fit.loop_steer)
        enough = nu >= ti.cast(min_usable, ti.f32)
        ni = 1.0 / ti.select(enough, nu, 1.0)
        b0, b1, b2 = sl0 * ni, sl1 * ni, sl2 * ni                      # lbar_u
        d00, d01, d02 = c00 - nu * b0 * b0, c01 - nu * b0 * b1, c02 - nu * b0 * b2   # C_u
        d11, d12, d22 = c11 - nu * b1 * b1, c12 - nu * b1 * b2, c22 - nu * b2 * b2
        a00, a01, a02 = d11 * d22 - d12 * d12, d02 * d12 - d01 * d22, d01 * d12 - d02 * d11   # adj(C_u)
        a11, a12, a22 = d00 * d22 - d02 * d02, d01 * d02 - d00 * d12, d00 * d11 - d01 * d01
        det = d00 * a00 + d01 * a01 + d02 * a02
        tr = (d00 + d11 + d22) / 3.0
        spread = (tr > 0.0) & (det > MIN_SPREAD * tr * tr * tr)     # the usable lights separate n and a
        fits = enough & spread
        t0, t1, t2 = ti.select(fits, sp0 * ni, 0.0), ti.select(fits, sp1 * ni, 0.0), \
            ti.select(fits, sp2 * ni, 0.0)
        w = t0 * t0 + t1 * t1 + t2 * t2
        good = fits & (w > EPS_W)
        f = 1.0 / ti.select(good, det * w, 1.0)
        r0 = t0 * mr0 + t1 * mg0 + t2 * mb0 - nu * w * b0
        r1 = t0 * mr1 + t1 * mg1 + t2 * mb1 - nu * w * b1
        r2 = t0 * mr2 + t1 * mg2 + t2 * mb2 - nu * w * b2
        n0 = (a00 * r0 + a01 * r1 + a02 * r2) * f
        n1 = (a01 * r0 + a11 * r1 + a12 * r2) * f
        n2 = (a02 * r0 + a12 * r1 + a22 * r2) * f
        good = good & (n0 * n0 + n1 * n1 + n2 * n2 >= 1e-12)          # |n| >= 1e-6
        n0, n1, n2 = ti.select(good, n0, 0.0), ti.select(good, n1, 0.0), ti.select(good, n2, 0.0)
        av = ti.select(good, 1.0 - (b0 * n0 + b1 * n1 + b2 * n2), 0.0)
        ok = ti.select(good, 1.0, 0.0)
        bad = ti.select(fits, 0.0, 1.0)
        it = once_next(it, mask, steer)
    # probe, 8-wide: squared error per ring over every sample, the clipped ones as measured
    er = [vecP(0.0) for _ in ti.static(range(MAX_RINGS))]
    for r in ti.static(range(n_rings)):
        acc = vecP(0.0)
        k = ring_range[r]
        while k < ring_range[r + 1]:
            q = av + (n0 * L[0, k] + n1 * L[1, k] + n2 * L[2, k])
            x0, x1, x2 = P[i, jb, 0, k], P[i, jb, 1, k], P[i, jb, 2, k]
            e0 = ti.select(x0 < 0.0, -1.0 - x0, x0) - clamp01(t0 * q)
            e1 = ti.select(x1 < 0.0, -1.0 - x1, x1) - clamp01(t1 * q)
            e2 = ti.select(x2 < 0.0, -1.0 - x2, x2) - clamp01(t2 * q)
            acc += e0 * e0 + e1 * e1 + e2 * e2
            k = next_index(k, mask, steer)
        er[r] = ti.select(has > 0.0, acc, 0.0)
        eb[r] = er[r].sum()
    for l in ti.static(range(LANES)):
        j = jb * LANES + l
        if j < W and has[l] > 0.0:
            Tout[i, j] = vec3(t0[l], t1[l], t2[l])
            nout[i, j] = vec3(n0[l], n1[l], n2[l])
            aout[i, j] = av[l]
            singular[i, j] = ti.select(ok[l] > 0.0, 0, 1)
            unusable[i, j] = ti.select(bad[l] > 0.0, 1, 0)
            e = vecR(0.0)
            for r in ti.static(range(MAX_RINGS)):
                e[r] = er[r][l]
            err_ring[i, j] = e
            mse[i, j] = e.sum() / (3.0 * S)
    return eb


@ti.kernel
def fit_clipped_blocks(P: AP, L: A2, wuse: A1, ring_range: A1i, nclip: A2i, Tout: A2v, nout: A2v, aout: A2,
                       singular: A2i, unusable: A2i, err_ring: A2R, err_cblk: A2R, mse: A2, min_usable: ti.i32,
                       one: ti.i32, mask: ti.i32, n_rings: ti.template(), steer: ti.template()):
    """The refit after the thesis kernels, for the eight texels of a block at once (refit_lanes). Blocks
    without clipped samples only mark their texels usable (one read of nclip each); in a block with some, only the
    texels with clipped samples are written, and their per-ring errors summed into err_cblk[i, jb] (0 elsewhere)
    for add_clipped_errors."""
    W = Tout.shape[1]
    for i, jb in ti.ndrange(P.shape[0], P.shape[1]):
        has = vecP(0.0)
        for l in ti.static(range(LANES)):
            j = jb * LANES + l
            if j < W:
                if nclip[i, j] > 0:
                    has[l] = 1.0
                unusable[i, j] = 0
        eb = vecR(0.0)
        if has.max() > 0.0:
            eb = refit_lanes(P, L, wuse, ring_range, i, jb, has, Tout, nout, aout, singular, unusable, err_ring, mse,
                             min_usable, one, mask, n_rings, steer)
        err_cblk[i, jb] = eb


@ti.kernel
def add_clipped_errors(err_cblk: A2R, ring_tot: A1d):
    """ring_tot[r] += the errors of the texels fit_clipped_blocks refitted (one thread over the blocks, f64: no
    atomics)."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        acc = [ti.f64(0.0) for _ in ti.static(range(MAX_RINGS))]
        for i in range(err_cblk.shape[0]):
            for jb in range(err_cblk.shape[1]):
                e = err_cblk[i, jb]
                for r in ti.static(range(MAX_RINGS)):
                    acc[r] += ti.cast(e[r], ti.f64)
        for r in ti.static(range(MAX_RINGS)):
            ring_tot[r] += acc[r]
