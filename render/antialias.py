"""Anti-aliasing for the deferred renderer: coverage samples at the edges of objects (docs/rendering.md
"Anti-aliasing"), from the shaded image `src` into the output image `dst`.

The visibility buffer holds one triangle per pixel, and the shading pass one colour per pixel. At a pixel on
the border of an object (one of its 8 neighbours shows another object or the sky) the filter casts
SAMPLES × SAMPLES rays through the pixel (a regular grid) and intersects each with the triangles that the pixel
and its 8 neighbours show (Möller–Trumbore, as render/surface.py does for the pixel centre). A sample takes the
colour of the pixel whose triangle it meets nearest, the sky's colour along its ray if it meets none and a
neighbour shows the sky, else the pixel's own; the pixel gets their mean. That is the coverage of a 4×4
supersampled pixel, with the shading of the neighbours standing in for shading every sample, at 9 triangles
per sample. Pixels inside an object are copied: triangle edges within one object have the same shading on
either side (a sampled texture or a self-occluding fold of the cloth keeps its one sample).

The triangle of every pixel comes from the shading pass (`shade` stores it in `tri_px`, the static scene's in
`tri_static`); on an incremental frame `seed` first gives the tiles `classify` looked at their static
triangles, which the pixels it re-shades then overwrite. The filter reaches one pixel around: an incremental
frame filters those tiles and their neighbours, every other pixel of `dst` keeps its colour of an earlier
frame, and the result is the full frame's to the bit (one code path for both).
"""
import taichi as ti

from render.frame_constants import OFFSET, camera
from render.lighting import sky_color
from render.surface import pixel_ray

vec3 = ti.math.vec3

SAMPLES = 4                 # per side of a pixel at an edge: 4 × 4 coverage samples
TILE = 16                   # render/tiles.py TILE: the incremental frame's unit


@ti.func
def hit_t(geom: ti.template(), tid, eye, d):
    """Ray parameter t where eye + t·d meets triangle tid (1e30 if it does not)."""
    ids = geom.tri[tid]
    p0, p1, p2 = geom.vpos[ids[0]], geom.vpos[ids[1]], geom.vpos[ids[2]]
    e1, e2 = p1 - p0, p2 - p0
    pv = d.cross(e2)
    det = e1.dot(pv)
    inv = 1.0 / ti.select(ti.abs(det) > 1e-20, det, 1.0)
    tv = eye - p0
    qv = tv.cross(e1)
    b1 = tv.dot(pv) * inv
    b2 = d.dot(qv) * inv
    t = e2.dot(qv) * inv
    ok = (ti.abs(det) > 1e-20) & (b1 >= 0.0) & (b2 >= 0.0) & (b1 + b2 <= 1.0) & (t > 0.0)
    return ti.select(ok, t, 1e30)


@ti.func
def filter_pixel(src: ti.template(), tri: ti.template(), geom: ti.template(), cst: ti.template(), x, y):
    eye, right, up, fwd, sx, sy, W, H = camera(cst)
    t0 = tri[x, y]
    o0 = ti.select(t0 >= 0, geom.tri_obj[ti.max(t0, 0)], -1)
    cand = ti.Vector([-1] * 9)       # the triangles of the 3×3 (−1: sky), and the pixels showing them
    cx = ti.Vector([0] * 9)
    cy = ti.Vector([0] * 9)
    edge = False
    sky_near = False
    for k in ti.static(range(9)):
        xi = ti.math.clamp(x + k // 3 - 1, 0, W - 1)
        yi = ti.math.clamp(y + k % 3 - 1, 0, H - 1)
        tk = tri[xi, yi]
        ok = ti.select(tk >= 0, geom.tri_obj[ti.max(tk, 0)], -1)
        edge |= ok != o0
        sky_near |= tk < 0
        cand[k], cx[k], cy[k] = tk, xi, yi
    col = src[x, y]
    if edge:
        zenith = vec3([cst[OFFSET["zenith"] + i] for i in ti.static(range(3))])
        horizon = vec3([cst[OFFSET["horizon"] + i] for i in ti.static(range(3))])
        acc = vec3(0.0)
        for s in range(SAMPLES * SAMPLES):
            fx = x + ((s // SAMPLES) + 0.5) / SAMPLES - 0.5
            fy = y + ((s % SAMPLES) + 0.5) / SAMPLES - 0.5
            d = pixel_ray(fx, fy, ti.cast(W, ti.f32), ti.cast(H, ti.f32), right, up, fwd, sx, sy)
            best = 1e30
            c = col
            for k in ti.static(range(9)):
                if cand[k] >= 0:
                    t = hit_t(geom, cand[k], eye, d)
                    if t < best:
                        best, c = t, src[cx[k], cy[k]]
            if best >= 1e30 and sky_near:
                c = sky_color(d, zenith, horizon)
            acc += c
        col = acc / (SAMPLES * SAMPLES)
    return col


@ti.data_oriented
class AntiAlias:
    """The filter's own scratch: which screen tiles an incremental frame filters."""

    def __init__(self, width, height):
        self.nx, self.ny = -(-width // TILE), -(-height // TILE)
        self.mark = ti.field(ti.i32, shape=(self.nx, self.ny))
        self.list = ti.field(ti.i32, shape=self.nx * self.ny)
        self.n = ti.field(ti.i32, shape=())

    @ti.kernel
    def seed(self, tri: ti.template(), tri_static: ti.template(), tiles: ti.template(), tiles_n: ti.template(),
             W: ti.i32, H: ti.i32):
        """The static triangle into `tri` over the tiles[0:tiles_n] (before the incremental shading overwrites
        the pixels it re-shades): what the pixels `classify` copies from the cache show."""
        ny = ti.static(self.ny)
        for k, i in ti.ndrange(tiles_n[None], TILE * TILE):
            t = tiles[k]
            x, y = (t // ny) * TILE + i // TILE, (t % ny) * TILE + i % TILE
            if x < W and y < H:
                tri[x, y] = tri_static[x, y]

    @ti.kernel
    def apply(self, src: ti.template(), dst: ti.template(), tri: ti.template(), geom: ti.template(),
              cst: ti.template(), tiles: ti.template(), tiles_n: ti.template(), W: ti.i32, H: ti.i32, full: ti.i32):
        """dst = the filtered src over the drawn W × H corner (full != 0), or over the tiles[0:tiles_n] (tile
        ids tx·ny + ty, render/tiles.py) and their neighbours only."""
        nx, ny = ti.static(self.nx, self.ny)
        for tx, ty in self.mark:
            self.mark[tx, ty] = full
        self.n[None] = 0
        for k in range(tiles_n[None] * (1 - full)):
            t = tiles[k]
            tx, ty = t // ny, t % ny
            for i, j in ti.static(ti.ndrange((-1, 2), (-1, 2))):
                if 0 <= tx + i < nx and 0 <= ty + j < ny:
                    self.mark[tx + i, ty + j] = 1
        for tx, ty in self.mark:
            if self.mark[tx, ty] != 0 and tx * TILE < W and ty * TILE < H:
                self.list[ti.atomic_add(self.n[None], 1)] = tx * ny + ty
        for k, i in ti.ndrange(nx * ny, TILE * TILE):
            if k < self.n[None]:
                t = self.list[k]
                x, y = (t // ny) * TILE + i // TILE, (t % ny) * TILE + i % TILE
                if x < W and y < H:
                    dst[x, y] = filter_pixel(src, tri, geom, cst, x, y)
