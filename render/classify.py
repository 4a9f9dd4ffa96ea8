"""The incremental frame's per-pixel test (renderer step 6): which pixels of the tiles
`tiles.select_tiles` listed keep their cached colour, and which must be shaded again (`shading.shade`
in mode SHADE_LIST).

A static pixel keeps its cached colour when it shows the same static triangle (or sky) as the cache and
none of its shadow lookups can read a shadow-map texel the cloth changed this frame: the same numbers,
since it would shade the same triangle against the same depth texels.
"""
import taichi as ti

from .frame_constants import camera
from .raster import EMPTY_ID, vis_depth
from .shadows import CHANGE_TILE
from .tiles import EYE_PLANE, TILE, pixel_point

vec3, vec4 = ti.math.vec3, ti.math.vec4


@ti.func
def shadow_touched(sm: ti.template(), dirty: ti.template(), p, n_slots, margin):
    """Could a shadow lookup at p read a texel the cloth changed this frame? Conservative: p projected into
    every used slot, its PCF reach (`margin` texels: PCF radius, rounding, the normal offset) tested against
    that slot's dirty rectangle (the cloth's bounding box in the map) and then against the 8×8 tiles inside
    it that the cloth really changed (shadows.mark_changed)."""
    S = sm.size
    hit = False
    for s in range(n_slots):
        rect = dirty[s + 1]
        if rect[0] <= rect[2] and not hit:
            c = sm.vp[s] @ vec4(p, 1.0)
            if c[3] < 1e-3:
                hit = c[3] > -1e-3            # at the light's eye plane: let the exact path decide
            else:
                u = (c[0] / c[3] * 0.5 + 0.5) * S - 0.5
                v = (c[1] / c[3] * 0.5 + 0.5) * S - 0.5
                hit = reach_changed(sm, rect, s, u, v, margin)
    return hit


@ti.func
def reach_changed(sm: ti.template(), rect, s, u, v, margin):
    """Does the PCF reach of map position (u, v) (texels) meet a tile of slot s the cloth changed?"""
    S = sm.size
    T = CHANGE_TILE
    hit = False
    if u >= rect[0] - margin and u <= rect[2] + margin and v >= rect[1] - margin and v <= rect[3] + margin:
        # tiles of the reach, clamped to the rectangle's tiles (outside it nothing changed)
        x0 = ti.max(ti.cast(ti.floor(u - margin), ti.i32), rect[0], 0) // T
        x1 = ti.min(ti.cast(ti.floor(u + margin), ti.i32) + 1, rect[2], S - 1) // T
        y0 = ti.max(ti.cast(ti.floor(v - margin), ti.i32), rect[1], 0) // T
        y1 = ti.min(ti.cast(ti.floor(v + margin), ti.i32) + 1, rect[3], S - 1) // T
        for tx in range(x0, x1 + 1):
            for ty in range(y0, y1 + 1):
                if sm.changed[s, tx, ty] != 0:
                    hit = True
    return hit


@ti.kernel
def classify(sm: ti.template(), vis: ti.template(), vis_static: ti.template(), image: ti.template(),
             img_static: ti.template(), fixed: ti.template(), dirty: ti.template(), tl: ti.template(),
             todo: ti.template(), todo_n: ti.template(), cst: ti.template(),
             shadows_on: ti.i32, n_slots: ti.i32, margin: ti.f32, tap_static: ti.template(), thr_static: ti.template(),
             img_dark: ti.template(), n_taps: ti.i32):
    """Incremental frame, step 1, over the tiles `tiles.select_tiles` listed: a pixel showing the same static
    triangle (or sky) as the cache, whose shadow lookups cannot reach the cloth's dirty shadow-map rectangles
    (or all found static occluders when it was cached: `fixed`), gets the cached colour — the same numbers,
    since it would shade the same triangle against the same depth texels. The others are appended to `todo`
    (pixel id x·HS + y) for `shade` mode 2. Parallel over tiles; one atomic per tile reserves its slice.
    cst: the frame's constants field (render.frame_constants), read for the pixel-ray frame; (W, H) is the size
    drawn (the render scale's corner of the fields), pixel ids are x·HS + y."""
    HS = image.shape[1]
    eye, right, up, fwd, sx, sy, W, H = camera(cst)
    todo_n[None] = 0
    for k in range(tl.n[None]):
        t = tl.list[k]
        tx, ty = t // tl.ny, t % tl.ny
        base0 = t * TILE * TILE
        test_shadow = shadows_on != 0 and tl.shadow[tx, ty] != 0
        n = 0
        for i in range(TILE):
            x = tx * TILE + i
            for j in range(TILE):
                y = ty * TILE + j
                if x < W and y < H:
                    tid = vis.id[x, y]
                    reuse = False
                    dark = False
                    if tid == vis_static.id[x, y] and vis.depth[x, y] == vis_static.depth[x, y]:
                        reuse = True
                        if tid != EMPTY_ID and test_shadow and fixed[x, y] == 0:
                            if n_slots == 1 and n_taps == 1:
                                # one map, one tap: the cached pixel was lit by the texel it read (else it would be
                                # `fixed`); it keeps its cached colour iff that texel is still as far, else it
                                # is in the cloth's shadow: the cached dark colour
                                tap = tap_static[x, y]
                                if tap >= 0:
                                    dm = ti.bit_cast(sm.depth[0, tap // sm.size, tap % sm.size], ti.f32)
                                    dark = thr_static[x, y] > dm
                            elif n_slots == 1:          # one map: its position was kept with the cache
                                uv = tl.luv[x, y]
                                reuse = uv[0] < EYE_PLANE and not reach_changed(sm, dirty[1], 0, uv[0], uv[1], margin)
                            else:
                                p = pixel_point(vis_depth(vis, x, y), x, y, W, H, eye, right, up, fwd, sx, sy)
                                reuse = not shadow_touched(sm, dirty, p, n_slots, margin)
                    if dark:
                        image[x, y] = img_dark[x, y]
                    elif reuse:
                        image[x, y] = img_static[x, y]
                    else:
                        tl.buf[base0 + n] = x * HS + y
                        n += 1
        base = ti.atomic_add(todo_n[None], n)
        for i in range(n):
            todo[base + i] = tl.buf[base0 + i]
