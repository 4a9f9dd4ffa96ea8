"""Deferred per-pixel shading (docs/theory.md eq. 2.5–2.10), one kernel over the image.

Per pixel: the visibility buffer gives the triangle; the camera ray through the pixel centre is
intersected with it (exact, perspective-correct barycentrics and position); normal, tangent and uv are
interpolated, the normal is re-normalised (and normal-mapped, eq. 2.11–2.13), and for every light
    I_D += max(n·l, 0) · L · a · s,   I_S += max(n·h, 0)^e · L · a · s   (eq. 2.5, 2.8, 2.9)
with a = attenuation (eq. 2.3/2.4, spot cone), s = shadow visibility (PCF). Then eq. 2.10:
    P = I_A ⊗ K_A·T_amb + I_D ⊗ K_D·T_alb + I_S ⊗ K_S·T_spec.
The specular term is taken only where n·l > 0 (no highlights on the side facing away from the light).
Two-sided objects (the cloth) seen from behind are shaded with the flipped (normal-mapped) normal.
"""
import numpy as np
import taichi as ti

from render.frame_constants import OFFSET
from render.lights import TYPE_DIRECTIONAL, TYPE_POINT, TYPE_SPOT
from render.normalmap import perturb_normal, sample_packed, sample_packed4
from render.raster import EMPTY_KEY
from render.shadows import cube_face, shadow_visibility

vec3, vec4 = ti.math.vec3, ti.math.vec4

# what `shade` computes (its `mode` argument)
SHADE_FULL = 0        # every pixel of `vis` into `image`
SHADE_STATIC = 1      # the static scene (`vis_static`, static shadow maps) into the cache `img_static`
SHADE_LIST = 2        # only the pixels `classify` listed in `todo`, into `image`
SHADE_DARK = 3        # the static scene with every shadow lookup occluded, into `img_dark`

# what a pixel shows (RenderSettings.output)
OUTPUT_MODES = {"color": 0, "uv": 1, "normal": 2, "depth": 3}
OUT_COLOR, OUT_UV, OUT_NORMAL, OUT_DEPTH = (OUTPUT_MODES[k] for k in ("color", "uv", "normal", "depth"))

MAX_LIGHTS = 16
MAX_GOBOS = 4
GOBO_SIZE = 256


@ti.data_oriented
class LightBuffer:
    """Light parameters packed for the kernel: ldata[k, row] rows =
    0 (type, shadow slot or −1, gobo or −1, radius or 0), 1 (L = colour·intensity, -),
    2 (position, cos inner), 3 (direction of travel, cos outer), 4 (attenuation c, l, q, -)."""

    def __init__(self):
        self.data = ti.Vector.field(4, ti.f32, shape=(MAX_LIGHTS, 5))
        self.vp = ti.Matrix.field(4, 4, ti.f32, shape=MAX_LIGHTS)     # spot projection (gobo)
        self.gobo = ti.Vector.field(3, ti.f32, shape=(MAX_GOBOS, GOBO_SIZE, GOBO_SIZE))
        self.count = 0
        self._gobo_ids = {}
        self._key = None

    def upload(self, lights, slots, spot_vps):
        from PIL import Image

        from render.normalmap import to_field_layout

        if len(lights) > MAX_LIGHTS:
            from render.errors import RenderError
            raise RenderError(f"at most {MAX_LIGHTS} lights, got {len(lights)}")
        a = np.zeros((MAX_LIGHTS, 5, 4), np.float32)
        vp = np.tile(np.eye(4, dtype=np.float32), (MAX_LIGHTS, 1, 1))
        for k, (lt, slot) in enumerate(zip(lights, slots)):
            gob = -1
            g = getattr(lt, "gobo", None)
            if g is not None:
                gid = id(g)
                if gid not in self._gobo_ids:
                    if len(self._gobo_ids) >= MAX_GOBOS:
                        from render.errors import RenderError
                        raise RenderError(f"at most {MAX_GOBOS} gobo textures")
                    im = Image.fromarray(np.clip(np.asarray(g) * 255 + 0.5, 0, 255).astype(np.uint8)[..., :3])
                    im = np.asarray(im.resize((GOBO_SIZE, GOBO_SIZE), Image.BILINEAR), np.float32) / 255.0
                    full = self.gobo.to_numpy()
                    full[len(self._gobo_ids)] = to_field_layout(im)
                    self.gobo.from_numpy(full)
                    self._gobo_ids[gid] = len(self._gobo_ids)
                gob = self._gobo_ids[gid]
            a[k, 0] = (lt.kind, slot, gob, getattr(lt, "radius", None) or 0.0)
            a[k, 1, :3] = np.asarray(lt.color, np.float32) * lt.intensity
            if hasattr(lt, "position"):
                a[k, 2, :3] = lt.position
            if hasattr(lt, "direction"):
                d = np.asarray(lt.direction, np.float64)
                a[k, 3, :3] = d / np.linalg.norm(d)
            if hasattr(lt, "inner_deg"):
                a[k, 2, 3] = np.cos(np.radians(lt.inner_deg))
                a[k, 3, 3] = np.cos(np.radians(lt.outer_deg))
            if hasattr(lt, "attenuation"):
                a[k, 4, :3] = lt.attenuation
            if spot_vps[k] is not None:
                vp[k] = spot_vps[k]
        key = (a.tobytes(), vp.tobytes())
        if key != self._key:          # upload only when something changed
            self._upload(a, vp)
            self._key = key
        self.count = len(lights)

    @ti.kernel
    def _upload(self, a: ti.types.ndarray(dtype=vec4, ndim=2), vp: ti.types.ndarray(dtype=ti.math.mat4, ndim=1)):
        for k, r in self.data:
            self.data[k, r] = a[k, r]
        for k in self.vp:
            self.vp[k] = vp[k]


@ti.func
def sky_color(d, zenith, horizon):
    t = ti.sqrt(ti.math.clamp(d[1], 0.0, 1.0))
    c = horizon * (1 - t) + zenith * t
    if d[1] < 0:
        c = horizon * (1.0 - 0.5 * ti.min(-d[1] * 4, 1.0))
    return c


@ti.kernel
def shade(geom: ti.template(), lb: ti.template(), sm: ti.template(), vis: ti.template(), image: ti.template(),
          tex: ti.template(), cst: ti.template(),
          vis_static: ti.template(), img_static: ti.template(), fixed: ti.template(), tap_static: ti.template(),
          thr_static: ti.template(), img_dark: ti.template(), todo: ti.template(), todo_n: ti.template(),
          mode: ti.i32, same_dims: ti.template()):
    """mode SHADE_FULL: shade every pixel of `vis` into `image`. SHADE_STATIC: shade the static scene (`vis_static`,
    the static shadow maps) into the cache `img_static`. SHADE_LIST: shade only the pixels `classify` listed in
    `todo` (the pixel list balances the work: the cloth's pixels are few and clustered). SHADE_STATIC also records in
    `fixed` the pixels whose colour no change of the shadow maps' depth downwards can alter, and per pixel
    the texel and depth of its (last) shadow tap (`tap_static`, `thr_static`: classify's exact test with
    one map and one tap). SHADE_DARK: the static scene with every shadow lookup answering "occluded" into
    `img_dark` (with one map and one tap, what a cached pixel the cloth now shadows looks like).
    cst: a 1-D f32 field of N_CONSTANTS, the frame's constants (render/frame_constants.py). same_dims
    (compile-time): the material's four maps share one size, so one bilinear footprint serves all four
    (sample_packed4); only the variant the material needs is compiled. (W, H): the size drawn, in the corner
    of the fields (the render scale); pixel ids are x·HS + y with HS the fields' height (a compile-time
    constant, so the id's division is a multiply)."""
    HS = image.shape[1]
    W = ti.cast(cst[OFFSET["W"]], ti.i32)
    n_items = W * HS
    if mode == SHADE_LIST:
        n_items = todo_n[None]
    for k in range(n_items):
        pid = k
        if mode == SHADE_LIST:
            pid = todo[k]
        x, y = pid // HS, pid % HS
        H = ti.cast(cst[OFFSET["H"]], ti.i32)
        if y >= H:
            continue
        key = vis[x, y]
        static = mode == SHADE_STATIC or mode == SHADE_DARK
        if static:
            key = vis_static[x, y]
        td = ti.Vector([ti.cast(cst[OFFSET["td"] + i], ti.i32) for i in ti.static(range(8))])
        eye = vec3([cst[OFFSET["eye"] + i] for i in ti.static(range(3))])
        right = vec3([cst[OFFSET["right"] + i] for i in ti.static(range(3))])
        up = vec3([cst[OFFSET["up"] + i] for i in ti.static(range(3))])
        fwd = vec3([cst[OFFSET["fwd"] + i] for i in ti.static(range(3))])
        ambient = vec3([cst[OFFSET["ambient"] + i] for i in ti.static(range(3))])
        zenith = vec3([cst[OFFSET["zenith"] + i] for i in ti.static(range(3))])
        horizon = vec3([cst[OFFSET["horizon"] + i] for i in ti.static(range(3))])
        mat_k = vec4([cst[OFFSET["mat_k"] + i] for i in ti.static(range(4))])
        col, fx, tap, thr = shade_pixel(
            geom, lb, sm, key, x, y, W, H, tex, td, eye, right, up, fwd, cst[OFFSET["sx"]], cst[OFFSET["sy"]],
            ti.cast(cst[OFFSET["n_lights"]], ti.i32), ambient, zenith, horizon, mat_k, cst[OFFSET["uv_scale"]],
            ti.cast(cst[OFFSET["use_nmap"]], ti.i32), ti.cast(cst[OFFSET["shadows_on"]], ti.i32),
            ti.cast(cst[OFFSET["n_taps"]], ti.i32), ti.cast(cst[OFFSET["tap0"]], ti.i32), cst[OFFSET["pcf_radius"]],
            cst[OFFSET["bias_c"]], cst[OFFSET["bias_s"]], cst[OFFSET["sky_reflect"]],
            ti.cast(cst[OFFSET["out_mode"]], ti.i32),
            cst[OFFSET["far"]], static, mode == SHADE_DARK, same_dims)
        if mode == SHADE_STATIC:
            img_static[x, y] = col
            fixed[x, y] = ti.cast(fx, ti.u8)
            tap_static[x, y] = tap
            thr_static[x, y] = thr
        elif mode == SHADE_DARK:
            img_dark[x, y] = col
        else:
            image[x, y] = col


@ti.func
def shade_pixel(geom: ti.template(), lb: ti.template(), sm: ti.template(), key, x, y, W, H,
                tex: ti.template(), td, eye, right, up, fwd, sx, sy, n_lights, ambient, zenith, horizon, mat_k, uv_scale, use_nmap,
                shadows_on, n_taps, tap0, pcf_radius, bias_c, bias_s, sky_reflect, out_mode, far, use_static, dark,
                same_dims: ti.template()):
    """Eq. 2.10 at pixel (x, y) showing visibility key `key` (sky if empty). Also returns `fixed`: 1 unless
    a shadow lookup saw some light (then a lower depth in the map, the cloth, could change the colour)."""
    fixed = 1
    tap = -1
    thr = 0.0
    d = (fwd + ((x + 0.5) / W * 2.0 - 1.0) * sx * right + ((y + 0.5) / H * 2.0 - 1.0) * sy * up).normalized()
    col = vec3(0.0)
    if key == ti.u64(EMPTY_KEY):
        col = sky_color(d, zenith, horizon)
    else:
        tid = ti.cast(key & ti.u64(0xFFFFFFFF), ti.i32)
        ids = geom.tri[tid]
        p0, p1, p2 = geom.vpos[ids[0]], geom.vpos[ids[1]], geom.vpos[ids[2]]
        # Möller–Trumbore: exact barycentrics of the pixel ray (perspective-correct by construction).
        e1, e2 = p1 - p0, p2 - p0
        pv = d.cross(e2)
        det = e1.dot(pv)
        b1, b2, tt = 1.0 / 3.0, 1.0 / 3.0, 0.0
        if ti.abs(det) > 1e-20:
            inv = 1.0 / det
            tv = eye - p0
            qv = tv.cross(e1)
            b1, b2, tt = tv.dot(pv) * inv, d.dot(qv) * inv, e2.dot(qv) * inv
        b0 = 1.0 - b1 - b2
        p = eye + tt * d
        ob = geom.tri_obj[tid]
        flags = geom.obj_flags[ob]
        n = (b0 * geom.vnrm[ids[0]] + b1 * geom.vnrm[ids[1]] + b2 * geom.vnrm[ids[2]]).normalized()
        tg = b0 * geom.vtan[ids[0]] + b1 * geom.vtan[ids[1]] + b2 * geom.vtan[ids[2]]
        uv = b0 * geom.vuv[ids[0]] + b1 * geom.vuv[ids[1]] + b2 * geom.vuv[ids[2]]
        ng = e1.cross(e2).normalized()
        v = -d
        sgn = 1.0
        if flags[2] > 0.5 and ng.dot(v) < 0:
            sgn = -1.0
        k = geom.obj_k[ob]
        T_alb = geom.obj_color[ob]
        if flags[3] > 0:  # checkerboard (ground)
            par = (ti.cast(ti.floor(uv[0] / flags[3]), ti.i32) + ti.cast(ti.floor(uv[1] / flags[3]), ti.i32)) & 1
            T_alb = T_alb * (0.82 + 0.18 * par)
        T_amb = T_alb
        T_spec = vec3(1.0, 1.0, 1.0)
        if flags[0] > 0.5:  # the cloth material's maps
            us, vs = uv[0] * uv_scale, uv[1] * uv_scale
            k = mat_k
            if ti.static(same_dims):        # all four maps of one size (the fit writes them so)
                T_alb, T_amb, T_spec, T_nrm = sample_packed4(tex, td[0], td[1], us, vs)
                if use_nmap != 0:
                    n = perturb_normal(n, tg, T_nrm)
            else:
                T_alb = sample_packed(tex, 0, td[0], td[1], us, vs)
                T_amb = sample_packed(tex, 3, td[2], td[3], us, vs)
                T_spec = sample_packed(tex, 6, td[4], td[5], us, vs)
                if use_nmap != 0:
                    n = perturb_normal(n, tg, sample_packed(tex, 9, td[6], td[7], us, vs))
        n = n * sgn
        ngv = ng * sgn if flags[2] > 0.5 else ng
        diff = vec3(0.0)
        spec = vec3(0.0)
        for li in range(n_lights):
            L = lb.data[li, 1].xyz
            if L.sum() <= 0:          # a light switched off (the moon by day)
                continue
            r0 = lb.data[li, 0]
            kind = ti.cast(r0[0], ti.i32)
            l = -lb.data[li, 3].xyz
            a = 1.0
            if kind != TYPE_DIRECTIONAL:
                lp = lb.data[li, 2].xyz - p
                dist = lp.norm()
                l = lp / ti.max(dist, 1e-9)
                if r0[3] > 0:
                    a = ti.max(1.0 - dist / r0[3], 0.0)                          # eq. 2.4
                else:
                    at = lb.data[li, 4]
                    a = 1.0 / (at[0] + at[1] * dist + at[2] * dist * dist)        # eq. 2.3
                if kind == TYPE_SPOT:  # spot: smooth falloff between the outer and the inner cone
                    cos_a = -l.dot(lb.data[li, 3].xyz)
                    a *= ti.math.smoothstep(lb.data[li, 3][3], lb.data[li, 2][3], cos_a)
                    if r0[2] >= 0 and a > 0:  # gobo: project p with the spot's camera
                        c = lb.vp[li] @ vec4(p, 1.0)
                        if c[3] > 1e-6:
                            gu = c[0] / c[3] * 0.5 + 0.5
                            gv = c[1] / c[3] * 0.5 + 0.5
                            gi = ti.math.clamp(ti.cast(gu * 255.0, ti.i32), 0, 255)
                            gj = ti.math.clamp(ti.cast(gv * 255.0, ti.i32), 0, 255)
                            a *= lb.gobo[ti.cast(r0[2], ti.i32), gi, gj].dot(vec3(1.0)) / 3.0
            nl = n.dot(l)
            if nl > 0 and a > 0:
                s = 1.0
                slot = ti.cast(r0[1], ti.i32)
                if shadows_on != 0 and slot >= 0:
                    if kind == TYPE_POINT:
                        slot += cube_face(p - lb.data[li, 2].xyz)
                    cg = ngv.dot(l)
                    sg = 1.0 if cg > 0 else -1.0         # the side of the surface the light is on
                    s, tap, thr = shadow_visibility(sm, slot, p, ngv * sg, cg * sg, n_taps, tap0, pcf_radius, bias_c,
                                                    bias_s, use_static)
                    if s > 0:
                        fixed = 0
                    if dark:
                        s = 0.0
                if s > 0:
                    diff += nl * L * a * s                                            # eq. 2.5
                    h = (l + v).normalized()                                          # eq. 2.9
                    spec += ti.pow(ti.max(n.dot(h), 0.0), k[3]) * L * a * s           # eq. 2.8
        col = ambient * k[0] * T_amb + diff * k[1] * T_alb + spec * k[2] * T_spec  # eq. 2.10
        refl = geom.obj_reflect[ob] * sky_reflect
        if refl > 0:  # Fresnel (Schlick) sky reflection, fig. 2.8
            cv = ti.max(n.dot(v), 0.0)
            F = (0.04 + 0.96 * ti.pow(1.0 - cv, 5.0)) * refl
            col = col * (1.0 - F) + F * sky_color(d - 2.0 * d.dot(n) * n, zenith, horizon)
        if out_mode == OUT_UV:
            col = vec3(uv[0] - ti.floor(uv[0]), uv[1] - ti.floor(uv[1]), 0.0)
        elif out_mode == OUT_NORMAL:
            col = n * 0.5 + 0.5
        elif out_mode == OUT_DEPTH:
            col = vec3(tt / far)
    return col, fixed, tap, thr
