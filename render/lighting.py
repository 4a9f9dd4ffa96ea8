"""Eq. 2.10 at a surface point: every light's diffuse and specular term with its shadow, the ambient term and
the sky (the second stage of `shading.shade`; docs/theory.md eq. 2.3–2.10).

For every light
    I_D += max(n·l, 0) · L · a · s,   I_S += max(n·h, 0)^e · L · a · s   (eq. 2.5, 2.8, 2.9)
with a = attenuation (eq. 2.3/2.4, spot cone and gobo), s = shadow visibility (PCF); then
    P = I_A ⊗ K_A·T_amb + I_D ⊗ K_D·T_alb + I_S ⊗ K_S·T_spec.
The specular term is taken only where n·l > 0 (no highlights on the side facing away from the light).
Two additions (docs/theory.md eq. 2.10a, 2.10b), both off in the thesis's model (RenderSettings.thesis):
    I_A = I_ground + (I_sky − I_ground) · (1 + n·up) / 2                          (eq. 2.10a, hemisphere)
    I_D += τ · max(−n·l, 0) · L · a · s   on two-sided surfaces (the cloth)         (eq. 2.10b, translucency)
With I_sky = I_ground = the rig's constant ambient and τ = 0 both are exactly eq. 2.10.

Written without branches: every pixel of a block runs the same instructions (a sky pixel computes a light
and discards it, a light that does not reach the pixel adds zero), the lights are unrolled per kind at
compile time and the PCF taps too, and `pow` is a polynomial (render/fastpow.py). That is what lets LLVM
run `shade`'s lighting loop on 8 pixels per instruction; the only loads by index left are the shadow-map
taps (and a point light's cube face, a spot's gobo).
"""
import taichi as ti

from .fastpow import pow01
from .lights import TYPE_DIRECTIONAL, TYPE_POINT, TYPE_SPOT
from .shadows import cube_face, shadow_visibility

vec3, vec4 = ti.math.vec3, ti.math.vec4

# what a pixel shows (RenderSettings.output)
OUTPUT_MODES = {"color": 0, "uv": 1, "normal": 2, "depth": 3}
OUT_COLOR, OUT_UV, OUT_NORMAL, OUT_DEPTH = (OUTPUT_MODES[k] for k in ("color", "uv", "normal", "depth"))


def light_kinds_code(lights):
    """The rig's light kinds as one compile-time integer for `shade` (its lights are unrolled per kind)."""
    code = 0
    for k, lt in enumerate(lights):
        code += (lt.kind + 1) << (2 * k)
    return code


def light_kinds(code):
    """light_kinds_code's inverse: the list of kinds."""
    kinds = []
    while code:
        kinds.append((code & 3) - 1)
        code >>= 2
    return kinds


@ti.func
def sky_color(d, zenith, horizon):
    """The sky's colour in unit direction d (a ti.func): horizon to zenith by sqrt of the height above the
    horizon; below it the horizon colour, darkened towards the ground."""
    t = ti.sqrt(ti.math.clamp(d[1], 0.0, 1.0))
    below = horizon * (1.0 - 0.5 * ti.min(-d[1] * 4, 1.0))
    return ti.select(d[1] < 0, below, horizon * (1 - t) + zenith * t)


@ti.func
def light_pixel(lb: ti.template(), sm: ti.template(), geo, d, p, n, ngv, T_alb, T_amb, T_spec, k, refl, uv, tt,
                ambient, ground_amb, trans, zenith, horizon, shadows_on, pcf_radius, bias_c, bias_s, bias_n, out_mode,
                far, use_static, dark, kinds: ti.template(), n_taps: ti.template()):
    """The colour of a pixel whose ray d meets the surface (p, n, ngv, maps, k, refl; `surface`) if geo, else
    the sky. ambient, ground_amb: I_sky and I_ground of eq. 2.10a; trans: τ of eq. 2.10b for this pixel (0 unless
    its surface is two-sided). Also returns `fixed` (1 unless a shadow lookup saw some light: then a lower depth in the map,
    the cloth, could change the colour) and the last shadow tap's texel and compared depth (-1, 0 if none)."""
    v = -d
    diff = vec3(0.0)
    spec = vec3(0.0)
    fixed = 1
    tap = -1
    thr = 0.0
    kind_list = ti.static(light_kinds(kinds))
    for li in ti.static(range(len(kind_list))):
        kind = ti.static(kind_list[li])
        L = lb.data[li, 1].xyz
        r0 = lb.data[li, 0]
        l = -lb.data[li, 3].xyz
        a = 1.0
        if ti.static(kind != TYPE_DIRECTIONAL):
            lp = lb.data[li, 2].xyz - p
            dist = lp.norm()
            l = lp / ti.max(dist, 1e-9)
            at = lb.data[li, 4]
            rad = ti.select(r0[3] > 0, r0[3], 1.0)
            den = ti.select(r0[3] > 0, 1.0, at[0] + at[1] * dist + at[2] * dist * dist)
            a = ti.select(r0[3] > 0, ti.max(1.0 - dist / rad, 0.0), 1.0 / den)       # eq. 2.4 / eq. 2.3
            if ti.static(kind == TYPE_SPOT):  # spot: smooth falloff between the outer and the inner cone
                cos_a = -l.dot(lb.data[li, 3].xyz)
                a *= ti.math.smoothstep(lb.data[li, 3][3], lb.data[li, 2][3], cos_a)
                c = lb.vp[li] @ vec4(p, 1.0)          # gobo: p projected with the spot's camera
                cw = ti.select(c[3] > 1e-6, c[3], 1.0)
                gi = ti.math.clamp(ti.cast((c[0] / cw * 0.5 + 0.5) * 255.0, ti.i32), 0, 255)
                gj = ti.math.clamp(ti.cast((c[1] / cw * 0.5 + 0.5) * 255.0, ti.i32), 0, 255)
                g = lb.gobo[ti.max(ti.cast(r0[2], ti.i32), 0), gi, gj].dot(vec3(1.0)) / 3.0
                a = ti.select((r0[2] >= 0) & (a > 0) & (c[3] > 1e-6), a * g, a)
        nl = n.dot(l)
        front = nl > 0
        back = (trans > 0) & (nl < 0)                     # eq. 2.10b: light through the fabric from behind
        lit = (L.sum() > 0) & (front | back) & (a > 0) & geo     # (L = 0: a light switched off, the moon by day)
        slot = ti.cast(r0[1], ti.i32)
        mapped = lit & (shadows_on != 0) & (slot >= 0)
        if ti.static(kind == TYPE_POINT):    # a cube map's face; a light without a map (−1) keeps none
            slot = ti.select(slot >= 0, slot + cube_face(p - lb.data[li, 2].xyz), slot)
        cg = ngv.dot(l)
        sg = ti.select(cg > 0, 1.0, -1.0)         # the side of the surface the light is on
        s_m, tap_m, thr_m = shadow_visibility(sm, ti.max(slot, 0), p, ngv * sg, cg * sg, n_taps, pcf_radius,
                                              bias_c, bias_s, bias_n, use_static)
        s = ti.select(mapped, ti.select(dark, 0.0, s_m), 1.0)
        fixed = ti.select(mapped & (s_m > 0), 0, fixed)
        tap = ti.select(mapped, tap_m, tap)
        thr = ti.select(mapped, thr_m, thr)
        on = lit & (s > 0)
        h = (l + v).normalized()                                                       # eq. 2.9
        diff += ti.select(on & front, nl * L * a * s, 0.0)                             # eq. 2.5
        diff += ti.select(on & back, -trans * nl * L * a * s, 0.0)                     # eq. 2.10b
        spec += ti.select(on & front, pow01(ti.max(n.dot(h), 0.0), k[3]) * L * a * s, 0.0)    # eq. 2.8
    I_A = ground_amb + (ambient - ground_amb) * (0.5 + 0.5 * n[1])                    # eq. 2.10a
    col = I_A * k[0] * T_amb + diff * k[1] * T_alb + spec * k[2] * T_spec              # eq. 2.10
    # Fresnel (Schlick) sky reflection, fig. 2.8
    cv = 1.0 - ti.max(n.dot(v), 0.0)
    F = (0.04 + 0.96 * (cv * cv) * (cv * cv) * cv) * refl
    col = ti.select(refl > 0, col * (1.0 - F) + F * sky_color(d - 2.0 * d.dot(n) * n, zenith, horizon), col)
    col = ti.select(out_mode == OUT_UV, vec3(uv[0] - ti.floor(uv[0]), uv[1] - ti.floor(uv[1]), 0.0), col)
    col = ti.select(out_mode == OUT_NORMAL, n * 0.5 + 0.5, col)
    col = ti.select(out_mode == OUT_DEPTH, vec3(tt / far), col)
    return ti.select(geo, col, sky_color(d, zenith, horizon)), fixed, tap, thr
