"""The diffuse part refitted with the specular lobe modelled, after a robust fit: what makes the specular exponent
sweep (fit.specular) recover the exponent of broad lobes.

Why: a robust fit of q_k = a + max(n . l_k, 0) (q = T . p / |T|^2, fit.robust) still absorbs a broad lobe: for a
flat texel (n . h_k)^e with e = 10-25 is nearly a linear function of n . l_k over the lights, so a and |n| grow and
the residual the sweep sees (eq. 4.29/4.30, L = residual of the frontal sample) is the narrow rest of the lobe: the
fitted exponent comes out 2-6x too high (10 -> ~58 on a 48^2 sphere). Modelling the lobe removes that bias:

    q_k = a + rho c_k + s g_k^e,   c_k = max(nhat . l_k, 0),   g_k = max(nhat . h_k, 0)           (eq. L.1)

per texel, with nhat the robust fit's normal direction (kept: the normal map does not change), h_k the Blinn half
vector and e shared by all texels. For a given e, eq. L.1 is linear in (a, rho, s): a 3x3 least squares per texel
(2x2 with the ambient held at 0) over the usable samples that are not in a cast shadow (residual of the robust fit
q_k - a - |n| c_k > -CAST_CUT). The exponent minimises the summed squared residual

    E(e) = sum_texels min_(a, rho, s) sum_k (q_k - a - rho c_k - s g_k^e)^2                         (eq. L.2)

over the integers 1..kmax (a log grid, then finer grids around its minimum), on every `stride`-th row and column
(at most ~4096 texels: e is one number). Then every texel gets a and n = rho nhat of eq. L.1 at that e, and the
specular stage runs on them as before (specular map eq. 4.29, sweep table 4.1).
Sums in float64: E(e) = sum q^2 - x . rhs is a difference of terms ~1e5 times larger than its changes.
"""
import numpy as np
import taichi as ti

from . import robust_lobe
from .kernel_types import A1, A1v, A2, A2v, AP, EPS_W, sample, usable

CAST_CUT = 0.3        # q_k - a - |n| c_k below -CAST_CUT (q has mean 1): a cast shadow, left out
GRID = 24             # candidates per search round
TARGET_TEXELS = 4096  # the exponent search uses about this many texels
RIDGE = 1e-9          # added to the lobe's diagonal entry (a lobe that no light sees: s = 0)
NORMAL_ROUNDS = 2     # exponent search + normal refit (fit.robust_lobe) rounds before the final refit
NORMAL_KMAX = 512     # the normal refit's exponent search range (the sweep's kmax may be small)
D2 = ti.types.ndarray(dtype=ti.f64, ndim=2)


@ti.func
def _texel_system(P: ti.template(), light: ti.template(), half: ti.template(), wuse: ti.template(), i, j, T, n, a,
                  e, ambient):
    """(ok, x = (a, rho, s), E) of eq. L.1 for texel (i, j) at exponent e (sums and solve in float64)."""
    w = T.dot(T)
    rho = n.norm()
    nh = n / ti.max(rho, 1e-30)
    M = ti.Matrix.zero(ti.f64, 3, 3)
    r = ti.Vector.zero(ti.f64, 3)
    qq = ti.f64(0.0)
    for k in range(P.shape[3]):
        if wuse[k] * usable(P, i, j, k) > 0.0:
            q = T.dot(sample(P, i, j, k)) / w
            c = ti.max(nh.dot(light[k]), 0.0)
            if q - a - rho * c > -CAST_CUT:
                g = ti.max(nh.dot(half[k]), 0.0)
                ge = ti.f64(0.0)
                if g > 0.0:                         # float32 power: its rounding is far below the lobe's changes
                    ge = ti.cast(ti.exp(e * ti.log(g)), ti.f64)
                x = ti.Vector([1.0, ti.cast(c, ti.f64), ge], dt=ti.f64)
                M += x.outer_product(x)
                r += ti.cast(q, ti.f64) * x
                qq += ti.cast(q, ti.f64) ** 2
    M[2, 2] += RIDGE + RIDGE * M[2, 2]
    if ambient == 0:
        M[0, 0] = 1.0
        for m in ti.static(range(1, 3)):
            M[0, m] = 0.0
            M[m, 0] = 0.0
        r[0] = 0.0
    det = M.determinant()
    ok = ti.abs(det) > 1e-24
    sol = ti.Vector.zero(ti.f64, 3)
    E = qq
    if ok:
        sol = M.inverse() @ r
        E = qq - sol.dot(r)
    return ok, sol, E


@ti.kernel
def _lobe_sse(P: AP, light: A1v, half: A1v, wuse: A1, T: A2v, n: A2v, a: A2, expo: A1, stride: ti.i32,
              ambient: ti.i32, out: D2):
    """out[c, i] = sum over the texels (i, j), j = 0, stride, 2 stride, ... of E at exponent expo[c] (row i a
    multiple of stride; other rows 0)."""
    for c, i in out:
        acc = ti.f64(0.0)
        if i % stride == 0:
            for jj in range((T.shape[1] + stride - 1) // stride):
                j = jj * stride
                Tt, nt = T[i, j], n[i, j]
                if Tt.dot(Tt) > EPS_W and nt.norm() >= 1e-6:
                    ok, x, E = _texel_system(P, light, half, wuse, i, j, Tt, nt, a[i, j], expo[c], ambient)
                    acc += E
        out[c, i] = acc


@ti.kernel
def _lobe_refit(P: AP, light: A1v, half: A1v, wuse: A1, T: A2v, n: A2v, a: A2, e: ti.f32,
                ambient: ti.i32):
    """a and n = rho nhat of eq. L.1 at exponent e, every fitted texel, in place (the direction of n is kept)."""
    for i, j in T:
        Tt, nt = T[i, j], n[i, j]
        if Tt.dot(Tt) > EPS_W and nt.norm() >= 1e-6:
            ok, x, E = _texel_system(P, light, half, wuse, i, j, Tt, nt, a[i, j], e, ambient)
            if ok and x[1] > 0.0:
                n[i, j] = ti.cast(x[1], ti.f32) * nt / nt.norm()
                a[i, j] = ti.cast(x[0], ti.f32)


def search(evaluate, kmax):
    """The integer e in 1..kmax minimising evaluate(array of candidates) -> array of E: a log grid, then finer
    grids around the best until every integer of the bracket is tried."""
    cand = np.unique(np.round(np.geomspace(1, kmax, GRID)).astype(np.int64))
    while True:
        E = evaluate(cand)
        j = int(np.argmin(E))
        lo, hi = int(cand[max(j - 1, 0)]), int(cand[min(j + 1, len(cand) - 1)])
        if len(cand) > 1 and cand[-1] - cand[0] + 1 == len(cand):
            return int(cand[j])
        cand = np.arange(lo, hi + 1) if hi - lo + 1 <= GRID else np.unique(np.round(np.linspace(lo, hi, GRID)))
        cand = cand.astype(np.int64)


def refit_with_lobe(fit, kmax, ambient=True, normals=True):
    """With `normals`, NORMAL_ROUNDS times: eq. L.2's exponent over 1..NORMAL_KMAX, then the normals refitted with
    that lobe (fit.robust_lobe, eq. L.3); then eq. L.2's exponent over 1..kmax on a subsample of the texels and
    eq. L.1 for every texel (fit.n, fit.amb in place). -> the last exponent."""
    H, W = fit.H, fit.W
    stride = max(1, int(np.floor(np.sqrt(H * W / TARGET_TEXELS))))
    amb = int(bool(ambient))

    def evaluate(cand):
        ex = ti.ndarray(ti.f32, shape=len(cand))
        ex.from_numpy(np.asarray(cand, np.float32))
        out = ti.ndarray(ti.f64, shape=(len(cand), H))
        _lobe_sse(fit.P, fit.light, fit.half, fit.wuse, fit.T, fit.n, fit.amb, ex, stride, amb, out)
        return out.to_numpy().sum(axis=1)

    if normals:
        for _ in range(NORMAL_ROUNDS):
            robust_lobe.refine(fit, search(evaluate, NORMAL_KMAX), ambient)
    e = search(evaluate, int(kmax))
    _lobe_refit(fit.P, fit.light, fit.half, fit.wuse, fit.T, fit.n, fit.amb, float(e), amb)
    return e
