"""Per-texel conditioning of the fit: do the texel's usable light directions pin its unknowns?

The unknowns of a texel are its normal n (3) and, where the ambient is fitted, its ambient a. Over the texel's
usable samples (not clipped, used: fit.kernel_types) the least squares of q_k = a + n . l_k has the normal
equations of x_k = (1, l_k); eliminating a leaves the centred 3x3 block

    C_u = sum_k u_k l_k l_k^T - N_u lbar_u lbar_u^T      (ambient fitted; eq. 4.25 after the Schur complement)
    G_u = sum_k u_k l_k l_k^T                            (ambient held at 0)

and the normal is determined exactly when that matrix has full rank. Its conditioning is measured as
kappa = lambda_min / lambda_max (the inverse condition number, in [0, 1]): the error of n from noise sigma in q
grows like sigma / sqrt(lambda_min). A texel is **undetermined** when kappa < MIN_KAPPA (fit.confidence_map;
condition number above 1 / MIN_KAPPA = 10^4): its lights lie (almost) in one plane, or, with the ambient fitted,
on one cone around the texel (all at one elevation), where a tilt of n and a change of a explain the samples
equally. Such texels are flagged, not fitted (fit.pipeline).

Layout: fit.lstsq's texel blocks; one thread sums the ten 8-wide moments of a block's eight texels in one read,
then solves each lane's 3x3 eigenvalue problem in closed form (trigonometric form of the characteristic cubic;
lambda_min from the determinant, which keeps its relative accuracy in 32-bit). 32-bit throughout.
"""
import taichi as ti

from .kernel_types import A2, A2i, AP, LANES, vecP


@ti.func
def _kappa(a00, a01, a02, a11, a12, a22):
    """lambda_min / lambda_max of the symmetric positive semi-definite 3x3 matrix (0 where it is zero)."""
    q = (a00 + a11 + a22) / 3.0
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
    p = ti.sqrt(ti.max(p2, 0.0) / 6.0)
    det = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
    out = 0.0
    if q > 0.0:
        out = 1.0                          # a multiple of the identity
        if p > 1e-7 * q:
            pi = 1.0 / p
            c00, c11, c22, c01, c02, c12 = b00 * pi, b11 * pi, b22 * pi, a01 * pi, a02 * pi, a12 * pi
            r = 0.5 * (c00 * (c11 * c22 - c12 * c12) - c01 * (c01 * c22 - c12 * c02) + c02 * (c01 * c12 - c11 * c02))
            phi = ti.acos(ti.min(ti.max(r, -1.0), 1.0)) / 3.0
            e1 = q + 2.0 * p * ti.cos(phi)                          # largest
            e3 = q + 2.0 * p * ti.cos(phi + 2.0943951023931953)     # smallest (2 pi / 3)
            e2 = 3.0 * q - e1 - e3
            lo = ti.select(e1 * e2 > 0.0, det / ti.max(e1 * e2, 1e-30), e3)
            out = ti.min(ti.max(lo / e1, 0.0), 1.0)
    return out


@ti.kernel
def kappa_blocks(P: AP, LQ: A2, ambient: ti.i32, kappa: A2, count: A2i):
    """kappa[i, j] of C_u (ambient = 1) or G_u (ambient = 0) over texel (i, j)'s usable samples; count = N_u."""
    S = P.shape[3]
    W = kappa.shape[1]
    for i, jb in ti.ndrange(P.shape[0], P.shape[1]):
        n, s0, s1, s2 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
        m00, m01, m02, m11, m12, m22 = vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0), vecP(0.0)
        for k in range(S):
            u = ti.select(P[i, jb, 0, k] >= 0.0, LQ[9, k], 0.0)
            n += u
            s0 += u * LQ[0, k]
            s1 += u * LQ[1, k]
            s2 += u * LQ[2, k]
            m00 += u * LQ[3, k]
            m01 += u * LQ[4, k]
            m02 += u * LQ[5, k]
            m11 += u * LQ[6, k]
            m12 += u * LQ[7, k]
            m22 += u * LQ[8, k]
        if ambient != 0:                    # centre: C_u = G_u - N lbar lbar^T = G_u - s s^T / N
            ni = 1.0 / ti.max(n, 1.0)
            m00 -= s0 * s0 * ni
            m01 -= s0 * s1 * ni
            m02 -= s0 * s2 * ni
            m11 -= s1 * s1 * ni
            m12 -= s1 * s2 * ni
            m22 -= s2 * s2 * ni
        for l in ti.static(range(LANES)):
            j = jb * LANES + l
            if j < W:
                kappa[i, j] = _kappa(m00[l], m01[l], m02[l], m11[l], m12[l], m22[l])
                count[i, j] = ti.cast(n[l], ti.i32)


def texel_kappa(fit, ambient: bool):
    """-> (kappa (H, W) float32, usable sample count (H, W) int32) for the samples loaded into BTFFit `fit`."""
    kappa = ti.ndarray(ti.f32, shape=(fit.H, fit.W))
    count = ti.ndarray(ti.i32, shape=(fit.H, fit.W))
    kappa_blocks(fit.P, fit.lightq, int(bool(ambient)), kappa, count)
    return kappa.to_numpy(), count.to_numpy()
