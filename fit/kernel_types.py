"""Taichi types, constants and per-texel helpers shared by every fit kernel (fit.lstsq, fit.lstsq_rings,
fit.lstsq_clipped, fit.robust, fit.robust_trimmed, fit.specular). The kernel modules import this one and nothing from
each other; fit.lstsq, which drives them, is imported by none of them: no import circle.

Sample layout: texel blocks, P[i, jb, c, k] = 8 floats, channel c of sample k for the texels j = 8 jb .. 8 jb + 7
of row i (fit.lstsq module doc says why).

Clipped samples (saturated: some channel within half an 8-bit step of 1; black: every channel within half a step
of 0; or not finite) are data the fit rejects. They are stored as -1 - v (v = the value, 0 where not finite), so
one sign test tells a usable sample (every channel >= 0) and `sample()` still returns the measured value for the
probe (how far the reconstruction is from what was photographed).
"""
import taichi as ti

MAX_RINGS = 8       # Bonn: 6 rings; generic stacks: 15-degree rings 0..90
EPS_W = 1e-8        # |T|^2 below this: a black texel, singular
LANES = 8
CLIP_HI = 1.0 - 0.5 / 255.0     # a channel at or above: saturated
CLIP_LO = 0.5 / 255.0           # every channel at or below: black

vec3 = ti.math.vec3
vec4 = ti.math.vec4
vecR = ti.types.vector(MAX_RINGS, ti.f32)
vecP = ti.types.vector(LANES, ti.f32)
A1v = ti.types.ndarray(dtype=vec3, ndim=1)
A2v = ti.types.ndarray(dtype=vec3, ndim=2)
A3v = ti.types.ndarray(dtype=vec3, ndim=3)
A1 = ti.types.ndarray(dtype=ti.f32, ndim=1)
A2 = ti.types.ndarray(dtype=ti.f32, ndim=2)
A3 = ti.types.ndarray(dtype=ti.f32, ndim=3)
A4 = ti.types.ndarray(dtype=ti.f32, ndim=4)
A1i = ti.types.ndarray(dtype=ti.i32, ndim=1)
A2i = ti.types.ndarray(dtype=ti.i32, ndim=2)
A1d = ti.types.ndarray(dtype=ti.f64, ndim=1)
A1R = ti.types.ndarray(dtype=vecR, ndim=1)
A2R = ti.types.ndarray(dtype=vecR, ndim=2)
A1v4 = ti.types.ndarray(dtype=vec4, ndim=1)
AP = ti.types.ndarray(dtype=vecP, ndim=4)     # samples P[i, jb, c, k][lane]


def f64_math():
    """Whether the backend has float64 log and exp: the LLVM backends (CPU, CUDA) do; SPIR-V's (Vulkan, Metal,
    OpenGL) are 32-bit only (float64 adds, multiplies, divides and square roots are there where the device has
    float64 at all). Read at compile time (ti.static)."""
    return ti.lang.impl.current_cfg().arch in (ti.x64, ti.arm64, ti.cuda)


@ti.func
def log64(x):
    """log of a float64; in float32 where the backend has no float64 log (f64_math), x clamped to float32's
    smallest normal (its callers only use the logarithm of x above 1e-7 there)."""
    r = ti.f64(0.0)
    if ti.static(f64_math()):
        r = ti.log(x)
    else:
        r = ti.cast(ti.log(ti.max(ti.cast(x, ti.f32), 1.2e-38)), ti.f64)
    return r


@ti.func
def exp64(x):
    """exp of a float64; in float32 where the backend has no float64 exp (f64_math)."""
    r = ti.f64(0.0)
    if ti.static(f64_math()):
        r = ti.exp(x)
    else:
        r = ti.cast(ti.exp(ti.cast(x, ti.f32)), ti.f64)
    return r


@ti.func
def decode(x):
    """The measured value of a stored channel (clipped samples are stored as -1 - v)."""
    return ti.select(x < 0.0, -1.0 - x, x)


@ti.func
def sample(P: ti.template(), i, j, k):
    """Sample k of texel (i, j) as an RGB vector (one lane of its block), as measured (clipped ones too)."""
    jb, l = j >> 3, j & 7
    return vec3(decode(P[i, jb, 0, k][l]), decode(P[i, jb, 1, k][l]), decode(P[i, jb, 2, k][l]))


@ti.func
def usable(P: ti.template(), i, j, k):
    """1.0 if sample k of texel (i, j) may enter a fit (not clipped, finite), else 0.0."""
    return ti.select(P[i, j >> 3, 0, k][j & 7] >= 0.0, 1.0, 0.0)


@ti.func
def clamp01(x):
    """clamp(x, 0, 1) (scalar or lane-wise on vectors) as compare-selects: one min and one max instruction each
    (ti.math.clamp adds NaN fix-ups)."""
    y = ti.select(x < 1.0, x, 1.0)
    return ti.select(y > 0.0, y, 0.0)


@ti.func
def store_lanes(Tout: ti.template(), nout: ti.template(), aout: ti.template(), singular: ti.template(), i, jb,
                t0, t1, t2, n0, n1, n2, a, ok):
    """The per-texel maps T, n, a, singular of the eight texels of block (i, jb) from 8-wide values."""
    for l in ti.static(range(LANES)):
        j = jb * LANES + l
        if j < Tout.shape[1]:
            Tout[i, j] = vec3(t0[l], t1[l], t2[l])
            nout[i, j] = vec3(n0[l], n1[l], n2[l])
            aout[i, j] = a[l]
            singular[i, j] = ti.select(ok[l], 0, 1)


@ti.func
def store_clipped(nclip: ti.template(), i, jb, bad):
    """How many samples of each of the eight texels of block (i, jb) are clipped (8-wide float count)."""
    for l in ti.static(range(LANES)):
        j = jb * LANES + l
        if j < nclip.shape[1]:
            nclip[i, j] = ti.cast(bad[l], ti.i32)


@ti.func
def guard_singular(n, a, sing):
    """|n| ~ 0 is singular too; singular texels get n = 0, a = 0."""
    if n.norm() < 1e-6:
        sing = 1
    if sing:
        n = vec3(0.0)
        a = 0.0
    return n, a, sing


@ti.func
def ls_texel(P: ti.template(), L: ti.template(), wuse: ti.template(), i, j, N, lbar, Cinv):
    """eq. 4.21-4.27 for one texel in closed form (fit.lstsq module doc), every used sample (no clipped ones in
    the texel: fit.lstsq_clipped takes the others). -> (T, n, a, singular)."""
    sp = vec3(0.0)
    mr, mg, mb = vec3(0.0), vec3(0.0), vec3(0.0)
    for k in range(P.shape[3]):
        p = sample(P, i, j, k) * wuse[k]          # branch-free: excluded samples weigh 0
        l = vec3(L[0, k], L[1, k], L[2, k])
        sp += p
        mr += p[0] * l
        mg += p[1] * l
        mb += p[2] * l
    T = sp / N
    w = T.dot(T)
    n = vec3(0.0)
    a = 0.0
    sing = 0
    if w > EPS_W:
        rhs = T[0] * mr + T[1] * mg + T[2] * mb - N * w * lbar
        n = Cinv @ rhs / w
        a = 1.0 - lbar.dot(n)
    else:
        sing = 1
    return T, n, a, sing


@ti.func
def solve_rows(M, rhs, ambient):
    """Weighted normal equations of q on (1, l): M x = rhs; with ambient held at 0 the first unknown is pinned.
    -> (ok, a, n)."""
    if not ambient:
        M[0, 0] = 1.0
        for c in ti.static(range(1, 4)):
            M[0, c] = 0.0
            M[c, 0] = 0.0
        rhs[0] = 0.0
    ok = ti.abs(M.determinant()) > 1e-10
    a, n = 0.0, vec3(0.0)
    if ok:
        sol = M.inverse() @ rhs
        a = sol[0]
        n = vec3(sol[1], sol[2], sol[3])
    return ok, a, n


@ti.func
def probe_texel(P: ti.template(), light: ti.template(), onehot: ti.template(), i, j, T, n, a, restored: ti.template()):
    """Squared error of the clipped reconstruction T (a + n . l) per ring over every sample (max(n . l, 0) where
    `restored`)."""
    acc = vecR(0.0)
    for k in range(P.shape[3]):
        nl = n.dot(light[k])
        if ti.static(restored):
            nl = ti.max(nl, 0.0)
        d = sample(P, i, j, k) - clamp01(T * (a + nl))
        acc += d.dot(d) * onehot[k]
    return acc


@ti.func
def store_texel(P: ti.template(), light: ti.template(), onehot: ti.template(), i, j, T, n, a, sing, bad, nc,
                Tout: ti.template(), nout: ti.template(), aout: ti.template(), singular: ti.template(),
                unusable: ti.template(), nclip: ti.template(), err_ring: ti.template(), mse: ti.template()):
    """One texel's robust-fit result into the per-texel outputs, with its probe errors (max() restored)."""
    Tout[i, j] = T
    nout[i, j] = n
    aout[i, j] = a
    singular[i, j] = sing
    unusable[i, j] = bad
    nclip[i, j] = nc
    e = probe_texel(P, light, onehot, i, j, T, n, a, True)
    err_ring[i, j] = e
    mse[i, j] = e.sum() / (3.0 * P.shape[3])

