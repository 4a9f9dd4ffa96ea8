"""Screen tiles for the incremental frame: which 16×16 tiles of the image the moving cloth can change.

A static pixel changes between frames only if the cloth covers it (it lies in the cloth's camera dirty
rectangle) or one of its shadow lookups can read a texel the cloth wrote (its light-space position lies
in the cloth's shadow-map dirty rectangle, grown by the PCF reach). When the static image is cached,
`build_light_boxes` records per tile and shadow slot the light-space bounding box of the tile's
*changeable* pixels — those whose static shading made a shadow lookup that saw some light (a lookup that
found every tap occluded by static geometry stays occluded: the cloth only lowers the map's depth).
Per frame `select_tiles` lists the tiles that are active now or were active last frame (those must get
their cached colours back); `shading.classify` looks at those tiles only. Every other pixel still holds
the cached static colour from an earlier frame, so it is not touched at all.
"""
import taichi as ti

from .frame_constants import camera
from .raster import EMPTY_ID, vis_depth
from .shadows import CHANGE_TILE

TILE = 16
INF = 1e30
EYE_PLANE = 1e29               # luv[0] >= this: the pixel is on the light's eye plane (always re-shade)
MAX_SCAN = 256                # map tiles select_tiles scans per screen tile and slot at most
vec3, vec4 = ti.math.vec3, ti.math.vec4


@ti.data_oriented
class ScreenTiles:
    """The 16×16 tiles of a width × height image and which of them the incremental frame shades (module doc)."""

    def __init__(self, width, height, max_slots):
        self.nx, self.ny = -(-width // TILE), -(-height // TILE)
        self.lbox = ti.Vector.field(4, ti.f32, shape=(max_slots, self.nx, self.ny))   # u0, v0, u1, v1 (texels)
        self.prev = ti.field(ti.i32, shape=(self.nx, self.ny))       # 1: active last frame (or everything: fill(1))
        self.shadow = ti.field(ti.i32, shape=(self.nx, self.ny))     # 1: the cloth's shadow may reach it this frame
        self.list = ti.field(ti.i32, shape=self.nx * self.ny)        # active tiles this frame (tx·ny + ty)
        self.n = ti.field(ti.i32, shape=())
        self.buf = ti.field(ti.i32, shape=self.nx * self.ny * TILE * TILE)   # classify: per-tile scratch
        # map position (u, v) in slot 0 of each changeable cached pixel, so that classify need not project it
        # again every frame (one map, the usual sun-only case); u = -INF: behind the light, +INF: on its eye plane
        self.luv = ti.Vector.field(2, ti.f32, shape=(width, height))
        # `prev` is set by reset(), which the renderer calls when it builds the cache, before any incremental
        # frame reads it (a one-frame render never builds the fill kernel)

    def reset(self):
        """Every tile counts as changed last frame: the next incremental frame looks at the whole image."""
        self.prev.fill(1)


@ti.func
def pixel_point(depth, x, y, W, H, eye, right, up, fwd, sx, sy):
    """World point of a visibility-buffer pixel from its linear depth (render.raster.vis_depth; D·fwd = 1)."""
    D = fwd + ((x + 0.5) / W * 2.0 - 1.0) * sx * right + ((y + 0.5) / H * 2.0 - 1.0) * sy * up
    return eye + depth * D


@ti.kernel
def build_light_boxes(tl: ti.template(), sm: ti.template(), vis_static: ti.template(), fixed: ti.template(),
                      cst: ti.template(), n_slots: ti.i32):
    """Per tile and slot: light-space (texel) bounding box of the tile's changeable static pixels, the same
    projection `shading.shadow_touched` makes per pixel. A point on a slot's eye plane makes the box infinite.
    cst: the frame's constants field (render.frame_constants): the pixel-ray frame and (W, H), the size drawn
    (the render scale's corner of the fields)."""
    S = sm.size
    eye, right, up, fwd, sx, sy, W, H = camera(cst)
    for tx, ty in ti.ndrange(tl.nx, tl.ny):
        for s in range(n_slots):
            tl.lbox[s, tx, ty] = vec4(INF, INF, -INF, -INF)
        for i, j in ti.ndrange(TILE, TILE):
            x, y = tx * TILE + i, ty * TILE + j
            if x < W and y < H:
                if vis_static.id[x, y] != EMPTY_ID and fixed[x, y] == 0:
                    p = pixel_point(vis_depth(vis_static, x, y), x, y, W, H, eye, right, up, fwd, sx, sy)
                    for s in range(n_slots):
                        c = sm.vp[s] @ vec4(p, 1.0)
                        b = tl.lbox[s, tx, ty]
                        uv = ti.math.vec2(-INF, -INF)
                        if c[3] < 1e-3:
                            if c[3] > -1e-3:
                                b = vec4(-INF, -INF, INF, INF)
                                uv = ti.math.vec2(INF, INF)
                        else:
                            u = (c[0] / c[3] * 0.5 + 0.5) * S - 0.5
                            v = (c[1] / c[3] * 0.5 + 0.5) * S - 0.5
                            b = vec4(ti.min(b[0], u), ti.min(b[1], v), ti.max(b[2], u), ti.max(b[3], v))
                            uv = ti.math.vec2(u, v)
                        tl.lbox[s, tx, ty] = b
                        if s == 0:
                            tl.luv[x, y] = uv


@ti.kernel
def select_tiles(tl: ti.template(), sm: ti.template(), dirty: ti.template(), n_slots: ti.i32, margin: ti.f32):
    """List the tiles the cloth can change this frame together with those it could change last frame.
    A tile is active if it meets the cloth's camera rectangle dirty[0], or if its light boxes, grown by the
    PCF reach (one texel of slack over classify's per-pixel test), reach a shadow-map tile the cloth changed
    (shadows.mark_changed, inside the slot's rectangle dirty[1 + s]); `tl.shadow` = 1 only in the second
    case: elsewhere classify skips the per-pixel shadow test."""
    T = CHANGE_TILE
    tl.n[None] = 0
    for tx, ty in ti.ndrange(tl.nx, tl.ny):
        r0 = dirty[0]
        act = r0[0] <= r0[2] and r0[1] <= r0[3] and tx * TILE <= r0[2] and (tx + 1) * TILE - 1 >= r0[0] \
            and ty * TILE <= r0[3] and (ty + 1) * TILE - 1 >= r0[1]
        sh = False
        m = margin + 1.0
        for s in range(n_slots):
            r = dirty[s + 1]
            b = tl.lbox[s, tx, ty]
            if not sh and r[0] <= r[2] and r[1] <= r[3] and b[0] <= b[2] and b[0] <= r[2] + m and b[2] >= r[0] - m \
                    and b[1] <= r[3] + m and b[3] >= r[1] - m:
                # the map tiles under the grown box, clamped to the rectangle (outside it nothing changed)
                x0 = ti.cast(ti.max(ti.floor(b[0] - m), r[0], 0), ti.i32) // T
                x1 = ti.cast(ti.min(ti.floor(b[2] + m) + 1, r[2], sm.size - 1), ti.i32) // T
                y0 = ti.cast(ti.max(ti.floor(b[1] - m), r[1], 0), ti.i32) // T
                y1 = ti.cast(ti.min(ti.floor(b[3] + m) + 1, r[3], sm.size - 1), ti.i32) // T
                if (x1 - x0 + 1) * (y1 - y0 + 1) > MAX_SCAN:
                    sh = True                 # a huge box (grazing view): do not scan, let classify decide
                else:
                    for i in range(x0, x1 + 1):
                        for j in range(y0, y1 + 1):
                            if sm.changed[s, i, j] != 0:
                                sh = True
        act = act or sh
        tl.shadow[tx, ty] = ti.cast(sh, ti.i32)
        if act or tl.prev[tx, ty] != 0:
            tl.list[ti.atomic_add(tl.n[None], 1)] = tx * tl.ny + ty
        tl.prev[tx, ty] = ti.cast(act, ti.i32)
