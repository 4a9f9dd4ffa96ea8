"""What a pixel sees: the surface point behind it, its normals and its material (the first stage of
`shading.shade`; docs/rendering.md "Deferred shading").

The visibility buffer gives the triangle; the camera ray through the pixel centre is intersected with it
(Möller–Trumbore: exact, perspective-correct barycentrics and position); normal, tangent and uv are
interpolated, the normal is re-normalised and, on the cloth, normal-mapped (eq. 2.11–2.13) and its
material maps sampled. Two-sided objects (the cloth) seen from behind get the flipped normals.

Three parts, because loads by index and arithmetic want different loops: `fetch` reads a triangle's
corners by index (scalar code: on CPUs whose gathers are slow, such as this x86 host with the
gather-data-sampling fix, where an 8-wide gather costs more than 8 loads, a vectorized fetch was 2× slower),
`surface` does the arithmetic on what `fetch` wrote into the task's local table (vectorized), and
`material` samples the cloth's maps for the pixels that show the cloth (scalar, by index again).
"""
import taichi as ti

from .normalmap import perturb_normal, sample_packed, sample_packed4

vec3 = ti.math.vec3


@ti.func
def pixel_ray(x, y, W, H, right, up, fwd, sx, sy):
    """Unit direction of the camera ray through the centre of pixel (x, y) of a W×H image."""
    return (fwd + ((x + 0.5) / W * 2.0 - 1.0) * sx * right + ((y + 0.5) / H * 2.0 - 1.0) * sy * up).normalized()


@ti.func
def fetch(geom: ti.template(), tid):
    """Triangle `tid`'s corners (positions, normals, uvs) and its object's flags, colour, K and sky reflection:
    the loads by index, the scalar part."""
    ids = geom.tri[tid]
    ob = geom.tri_obj[tid]
    return (geom.vpos[ids[0]], geom.vpos[ids[1]], geom.vpos[ids[2]], geom.vnrm[ids[0]], geom.vnrm[ids[1]],
            geom.vnrm[ids[2]], geom.vuv[ids[0]], geom.vuv[ids[1]], geom.vuv[ids[2]], geom.obj_flags[ob],
            geom.obj_color[ob], geom.obj_k[ob], geom.obj_reflect[ob])


@ti.func
def surface(d, eye, p0, p1, p2, n0, n1, n2, uv0, uv1, uv2, flags, color, obj_k, mat_k):
    """Where the ray eye + t·d meets the triangle of corners p0, p1, p2 (normals n0..n2, uvs uv0..uv2) of an
    object with those flags, colour and K (`GeometryBuffers`). Returns p, n (shading normal, facing the viewer's side on two-sided objects), ngv (geometric normal,
    flipped alike), T_alb, k (K_A, K_D, K_S, exponent), uv, the ray parameter
    t, the barycentrics b1, b2, the flip sgn and whether the object wears the cloth material (then
    `material` replaces T_alb, T_amb, T_spec and n). Branch-free: it runs vectorized."""
    # Möller–Trumbore: exact barycentrics of the pixel ray (perspective-correct by construction).
    e1, e2 = p1 - p0, p2 - p0
    pv = d.cross(e2)
    det = e1.dot(pv)
    ok = ti.abs(det) > 1e-20
    inv = 1.0 / ti.select(ok, det, 1.0)
    tv = eye - p0
    qv = tv.cross(e1)
    b1 = ti.select(ok, tv.dot(pv) * inv, 1.0 / 3.0)
    b2 = ti.select(ok, d.dot(qv) * inv, 1.0 / 3.0)
    tt = ti.select(ok, e2.dot(qv) * inv, 0.0)
    b0 = 1.0 - b1 - b2
    p = eye + tt * d
    n = (b0 * n0 + b1 * n1 + b2 * n2).normalized()
    uv = b0 * uv0 + b1 * uv1 + b2 * uv2
    ng = e1.cross(e2).normalized()
    two_sided = flags[2] > 0.5
    sgn = ti.select(two_sided & (ng.dot(d) > 0), -1.0, 1.0)     # a two-sided object seen from behind
    checker = flags[3] > 0                                         # checkerboard (ground)
    cell = ti.select(checker, flags[3], 1.0)
    par = (ti.cast(ti.floor(uv[0] / cell), ti.i32) + ti.cast(ti.floor(uv[1] / cell), ti.i32)) & 1
    T_alb = ti.select(checker, color * (0.82 + 0.18 * par), color)
    textured = flags[0] > 0.5
    k = ti.select(textured, mat_k, obj_k)
    ngv = ti.select(two_sided, ng * sgn, ng)
    return p, n * sgn, ngv, T_alb, k, uv, tt, b1, b2, sgn, textured


@ti.func
def material(geom: ti.template(), tex: ti.template(), tid, b1, b2, uv, n, sgn, td, uv_scale, use_nmap,
             same_dims: ti.template()):
    """The cloth material's maps at uv (scalar: texture loads by index): T_alb, T_amb, T_spec and the
    normal-mapped n (n and the result carry the flip sgn of `surface`)."""
    ids = geom.tri[tid]
    b0 = 1.0 - b1 - b2
    tg = b0 * geom.vtan[ids[0]] + b1 * geom.vtan[ids[1]] + b2 * geom.vtan[ids[2]]
    us, vs = uv[0] * uv_scale, uv[1] * uv_scale
    nu = n * sgn                       # the unflipped normal (a sign flip is exact)
    T_alb, T_amb, T_spec = vec3(0.0), vec3(0.0), vec3(0.0)
    if ti.static(same_dims):        # all four maps of one size (the fit writes them so)
        T_alb, T_amb, T_spec, T_nrm = sample_packed4(tex, td[0], td[1], us, vs)
        if use_nmap != 0:
            nu = perturb_normal(nu, tg, T_nrm)
    else:
        T_alb = sample_packed(tex, 0, td[0], td[1], us, vs)
        T_amb = sample_packed(tex, 3, td[2], td[3], us, vs)
        T_spec = sample_packed(tex, 6, td[4], td[5], us, vs)
        if use_nmap != 0:
            nu = perturb_normal(nu, tg, sample_packed(tex, 9, td[6], td[7], us, vs))
    return T_alb, T_amb, T_spec, nu * sgn
