"""Deferred per-pixel shading (docs/theory.md eq. 2.5–2.10), one kernel over the image, in two stages per
block of pixels: what each pixel sees (render/surface.py: the triangle behind it, its normals and material,
scalar code) and its light (render/lighting.py: eq. 2.10 with every light and shadow, vectorized).
"""
import numpy as np
import taichi as ti

from .frame_constants import OFFSET
from .lighting import light_pixel, sky_color
from .lights import TYPE_POINT
from .raster import EMPTY_ID
from .surface import fetch, material, pixel_ray, surface

vec3, vec4 = ti.math.vec3, ti.math.vec4

# what `shade` computes (its `mode` argument)
SHADE_FULL = 0        # every pixel of `vis` into `image`
SHADE_STATIC = 1      # the static scene (`vis_static`, static shadow maps) into the cache `img_static`
SHADE_LIST = 2        # only the pixels `classify` listed in `todo`, into `image`
SHADE_DARK = 3        # the static scene with every shadow lookup occluded, into `img_dark`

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

    def upload(self, lights, slots, spot_vps, n_slots):
        """The lights with their first shadow slot (−1: no shadow) and spot projections. n_slots: the slots the
        shadow maps bound with them have; a light whose maps (a point light's six cube faces) do not all lie
        below it is stored without a shadow, so the shading never indexes past the maps it reads. More than
        MAX_LIGHTS lights are refused (RenderError)."""
        from PIL import Image

        from .normalmap import to_field_layout

        if len(lights) > MAX_LIGHTS:
            from .errors import RenderError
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
                        from .errors import RenderError
                        raise RenderError(f"at most {MAX_GOBOS} gobo textures")
                    im = Image.fromarray(np.clip(np.asarray(g) * 255 + 0.5, 0, 255).astype(np.uint8)[..., :3])
                    im = np.asarray(im.resize((GOBO_SIZE, GOBO_SIZE), Image.BILINEAR), np.float32) / 255.0
                    full = self.gobo.to_numpy()
                    full[len(self._gobo_ids)] = to_field_layout(im)
                    self.gobo.from_numpy(full)
                    self._gobo_ids[gid] = len(self._gobo_ids)
                gob = self._gobo_ids[gid]
            faces = 6 if lt.kind == TYPE_POINT else 1
            if slot < 0 or slot + faces > n_slots:
                slot = -1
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


BLOCK = 32            # pixels of a column (or of the list) that one task shades in its loops (on the CPU)


class ShadeConfig:
    """How `shade` cuts the image into tasks, read when it compiles.
    block: pixels one task takes through the stages. BLOCK on the CPU: the stage loops over a block are what
    LLVM vectorizes. The app sets 1 on a GPU backend (one pixel a thread: the device's lanes are the vector),
    where a block's local tables would only make the shader large (lavapipe took minutes to compile it)."""
    block = BLOCK

# a block's local tables, one row per value: R, what `fetch` read (triangle corners); G, what `surface` made of it
R_P0, R_P1, R_P2, R_N0, R_N1, R_N2, R_UV0, R_UV1, R_UV2, R_FLAGS, R_COLOR, R_K, R_REFL = (0, 3, 6, 9, 12, 15, 18, 20, 22,
                                                                              24, 28, 31, 35)
N_R = 36
G_P, G_N, G_NG, G_ALB, G_AMB, G_SPEC, G_K, G_REFL, G_UV, G_T, G_B1, G_B2, G_SGN = (0, 3, 6, 9, 12, 15, 18, 22, 23, 25,
                                                                                 26, 27, 28)
G_TRANS = 29          # τ of eq. 2.10b for the pixel's surface (0 unless two-sided)
N_G = 30


@ti.kernel
def shade(geom: ti.template(), lb: ti.template(), sm: ti.template(), vis: ti.template(), image: ti.template(),
          tex: ti.template(), cst: ti.template(),
          vis_static: ti.template(), img_static: ti.template(), fixed: ti.template(), tap_static: ti.template(),
          thr_static: ti.template(), img_dark: ti.template(), todo: ti.template(), todo_n: ti.template(),
          mode: ti.i32, same_dims: ti.template(), kinds: ti.template(), n_taps: ti.template()):
    """mode SHADE_FULL: shade every pixel of `vis` into `image`. SHADE_STATIC: shade the static scene (`vis_static`,
    the static shadow maps) into the cache `img_static`. SHADE_LIST: shade only the pixels `classify` listed in
    `todo` (the pixel list balances the work: the cloth's pixels are few and clustered). SHADE_STATIC also records in
    `fixed` the pixels whose colour no change of the shadow maps' depth downwards can alter, and per pixel
    the texel and depth of its (last) shadow tap (`tap_static`, `thr_static`: classify's exact test with
    one map and one tap). SHADE_DARK: the static scene with every shadow lookup answering "occluded" into
    `img_dark` (with one map and one tap, what a cached pixel the cloth now shadows looks like).
    cst: a 1-D f32 field of N_CONSTANTS, the frame's constants (render/frame_constants.py). Compile-time:
    same_dims (the material's four maps share one size, so one bilinear footprint serves all four,
    sample_packed4), kinds (`lighting.light_kinds_code` of the rig: the light loop is unrolled per kind) and
    n_taps (PCF taps). (W, H): the size drawn, in the corner of the fields (the render scale); pixel ids
    are x·HS + y with HS the fields' height.

    A task takes B = ShadeConfig.block pixels (a piece of a column, or of the list) through a loop per stage:
    `fetch` (the triangle behind each pixel, read by index: scalar), `surface` (the point, normals, uv: vectorized),
    `material` (the cloth's maps, for the cloth's pixels: scalar), `light_pixel` (eq. 2.10: vectorized) and
    the stores. The stages pass their values on in local tables (R, G, one row per value, one column per
    pixel). The vectorized loops read and write only those, so LLVM can tell that nothing in them aliases; a
    loop that stores into a field stays scalar (after every such store the fields' addresses are reloaded).
    A block of sky only skips the surface and the lighting."""
    HS = image.shape[1]
    B = ti.static(ShadeConfig.block)
    W = ti.cast(cst[OFFSET["W"]], ti.i32)
    H = ti.cast(cst[OFFSET["H"]], ti.i32)
    nby = (H + B - 1) // B
    n_blocks = W * nby
    if mode == SHADE_LIST:
        n_blocks = (todo_n[None] + B - 1) // B
    for blk in range(n_blocks):
        listed = mode == SHADE_LIST
        static = mode == SHADE_STATIC or mode == SHADE_DARK
        base = (blk // nby) * HS + (blk % nby) * B
        nb = ti.min(B, H - (blk % nby) * B)
        if listed:
            base = blk * B
            nb = ti.min(B, todo_n[None] - base)
        # the frame's constants, read per block: values the loops below keep in registers (W and H from above
        # the loop would be reloaded from Taichi's global temporaries at every use)
        Wf, Hf = cst[OFFSET["W"]], cst[OFFSET["H"]]
        td = ti.Vector([ti.cast(cst[OFFSET["td"] + i], ti.i32) for i in ti.static(range(8))])
        eye = vec3([cst[OFFSET["eye"] + i] for i in ti.static(range(3))])
        right = vec3([cst[OFFSET["right"] + i] for i in ti.static(range(3))])
        up = vec3([cst[OFFSET["up"] + i] for i in ti.static(range(3))])
        fwd = vec3([cst[OFFSET["fwd"] + i] for i in ti.static(range(3))])
        ambient = vec3([cst[OFFSET["ambient"] + i] for i in ti.static(range(3))])
        ground_amb = vec3([cst[OFFSET["ground_amb"] + i] for i in ti.static(range(3))])
        translucency, bias_n = cst[OFFSET["translucency"]], cst[OFFSET["bias_n"]]
        zenith = vec3([cst[OFFSET["zenith"] + i] for i in ti.static(range(3))])
        horizon = vec3([cst[OFFSET["horizon"] + i] for i in ti.static(range(3))])
        mat_k = vec4([cst[OFFSET["mat_k"] + i] for i in ti.static(range(4))])
        sx, sy, uv_scale, far = cst[OFFSET["sx"]], cst[OFFSET["sy"]], cst[OFFSET["uv_scale"]], cst[OFFSET["far"]]
        use_nmap = ti.cast(cst[OFFSET["use_nmap"]], ti.i32)
        shadows_on = ti.cast(cst[OFFSET["shadows_on"]], ti.i32)
        pcf_radius, bias_c, bias_s = cst[OFFSET["pcf_radius"]], cst[OFFSET["bias_c"]], cst[OFFSET["bias_s"]]
        sky_reflect = cst[OFFSET["sky_reflect"]]
        out_mode = ti.cast(cst[OFFSET["out_mode"]], ti.i32)
        pids = ti.Vector([0] * B)
        tids = ti.Vector([-1] * B)       # the pixel's triangle, -1: sky
        R = ti.Matrix.zero(ti.f32, N_R, B)
        G = ti.Matrix.zero(ti.f32, N_G, B)
        n_geo = 0
        # Every loop but the stores runs over the whole block (a short block repeats its last pixel): the
        # vectorized loops then never run their scalar remainder, whose rounding can differ in the last bit,
        # so a pixel gets the same bits whichever mode and block shade it.
        for i in range(B):           # fetch: the triangle behind each pixel (scalar: loads by index)
            pid = base + ti.min(i, nb - 1)
            if listed:
                pid = todo[base + ti.min(i, nb - 1)]
            pids[i] = pid
            x, y = pid // HS, pid % HS
            tid = vis.id[x, y]
            if static:
                tid = vis_static.id[x, y]
            if tid != EMPTY_ID:
                p0, p1, p2, n0, n1, n2, uv0, uv1, uv2, flags, color, k, refl = fetch(geom, tid)
                rv = ti.Vector([p0[0], p0[1], p0[2], p1[0], p1[1], p1[2], p2[0], p2[1], p2[2], n0[0], n0[1], n0[2],
                                n1[0], n1[1], n1[2], n2[0], n2[1], n2[2], uv0[0], uv0[1], uv1[0], uv1[1], uv2[0], uv2[1],
                                flags[0], flags[1], flags[2], flags[3], color[0], color[1], color[2],
                                k[0], k[1], k[2], k[3], refl])
                for c in ti.static(range(N_R // 2)):       # (two loops: Taichi warns above 32 unrolled steps)
                    R[c, i], R[c + N_R // 2, i] = rv[c], rv[c + N_R // 2]
                tids[i] = tid
                n_geo += 1
            if n_geo > B:            # never: an exit keeps LLVM from vectorizing this loop (its loads would be gathers)
                break
        n_tex = 0
        if n_geo > 0:
            for i in range(B):       # surface: the point, normals, uv (vectorized)
                pid = pids[i]
                d = pixel_ray(pid // HS, pid % HS, Wf, Hf, right, up, fwd, sx, sy)
                rv = ti.Vector([R[c, i] for c in ti.static(range(N_R))])       # this pixel's column of R
                p, n, ngv, T_alb, k, uv, tt, b1, b2, sgn, textured = surface(
                    d, eye, rv[R_P0:R_P0 + 3], rv[R_P1:R_P1 + 3], rv[R_P2:R_P2 + 3], rv[R_N0:R_N0 + 3],
                    rv[R_N1:R_N1 + 3], rv[R_N2:R_N2 + 3], rv[R_UV0:R_UV0 + 2], rv[R_UV1:R_UV1 + 2],
                    rv[R_UV2:R_UV2 + 2], rv[R_FLAGS:R_FLAGS + 4], rv[R_COLOR:R_COLOR + 3], rv[R_K:R_K + 4], mat_k)
                for c in ti.static(range(3)):
                    G[G_P + c, i], G[G_N + c, i], G[G_NG + c, i] = p[c], n[c], ngv[c]
                    G[G_ALB + c, i], G[G_AMB + c, i], G[G_SPEC + c, i] = T_alb[c], T_alb[c], 1.0
                for c in ti.static(range(4)):
                    G[G_K + c, i] = k[c]
                G[G_REFL, i], G[G_UV, i], G[G_UV + 1, i], G[G_T, i] = rv[R_REFL] * sky_reflect, uv[0], uv[1], tt
                G[G_B1, i], G[G_B2, i], G[G_SGN, i] = b1, b2, sgn
                G[G_TRANS, i] = ti.select(rv[R_FLAGS + 2] > 0.5, translucency, 0.0)
                n_tex += ti.select(textured & (tids[i] >= 0), 1, 0)
        if n_tex > 0:
            for i in range(B):       # material: the cloth's maps (scalar: texture loads by index)
                if tids[i] >= 0 and R[R_FLAGS, i] > 0.5:
                    T_alb, T_amb, T_spec, n = material(
                        geom, tex, tids[i], G[G_B1, i], G[G_B2, i], ti.math.vec2(G[G_UV, i], G[G_UV + 1, i]),
                        vec3(G[G_N, i], G[G_N + 1, i], G[G_N + 2, i]), G[G_SGN, i], td, uv_scale, use_nmap, same_dims)
                    for c in ti.static(range(3)):
                        G[G_ALB + c, i], G[G_AMB + c, i], G[G_SPEC + c, i], G[G_N + c, i] = T_alb[c], T_amb[c], T_spec[c], n[c]
        cr = ti.Vector([0.0] * B)
        cgn = ti.Vector([0.0] * B)
        cb = ti.Vector([0.0] * B)
        fxb = ti.Vector([0] * B)
        tapb = ti.Vector([0] * B)
        thrb = ti.Vector([0.0] * B)
        if n_geo == 0:                   # all sky
            for i in range(B):
                pid = pids[i]
                col = sky_color(pixel_ray(pid // HS, pid % HS, Wf, Hf, right, up, fwd, sx, sy), zenith, horizon)
                cr[i], cgn[i], cb[i] = col[0], col[1], col[2]
                fxb[i], tapb[i], thrb[i] = 1, -1, 0.0
        else:
            for i in range(B):       # the lighting stage (vectorized)
                pid = pids[i]
                d = pixel_ray(pid // HS, pid % HS, Wf, Hf, right, up, fwd, sx, sy)
                gv = ti.Vector([G[c, i] for c in ti.static(range(N_G))])       # this pixel's column of G
                col, fx, tap, thr = light_pixel(
                    lb, sm, tids[i] >= 0, d, gv[G_P:G_P + 3], gv[G_N:G_N + 3], gv[G_NG:G_NG + 3], gv[G_ALB:G_ALB + 3],
                    gv[G_AMB:G_AMB + 3], gv[G_SPEC:G_SPEC + 3], gv[G_K:G_K + 4], gv[G_REFL], gv[G_UV:G_UV + 2], gv[G_T],
                    ambient, ground_amb, gv[G_TRANS], zenith, horizon, shadows_on, pcf_radius, bias_c, bias_s, bias_n,
                    out_mode, far, static,
                    mode == SHADE_DARK, kinds, n_taps)
                cr[i], cgn[i], cb[i] = col[0], col[1], col[2]
                fxb[i], tapb[i], thrb[i] = fx, tap, thr
        for i in range(nb):              # the stores
            pid = pids[i]
            x, y = pid // HS, pid % HS
            col = vec3(cr[i], cgn[i], cb[i])
            if mode == SHADE_STATIC:
                img_static[x, y] = col
                fixed[x, y] = ti.cast(fxb[i], ti.u8)
                tap_static[x, y] = tapb[i]
                thr_static[x, y] = thrb[i]
            elif mode == SHADE_DARK:
                img_dark[x, y] = col
            else:
                image[x, y] = col
