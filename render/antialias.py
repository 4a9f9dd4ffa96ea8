"""Anti-aliasing for the deferred renderer: coverage samples at the edges of objects (docs/rendering.md
"Anti-aliasing"), from the shaded image `src` into the output image `dst`.

The visibility buffer holds one triangle per pixel, and the shading pass one colour per pixel. At a pixel on
the border of an object (one of its 4 neighbours shows another object or the sky) the filter casts
SAMPLES × SAMPLES rays through the pixel (a regular grid) and intersects each with the distinct triangles that
the pixel and its 8 neighbours show, at most MAX_CAND of them (Möller–Trumbore, as render/surface.py does for the
pixel centre; each triangle is read once per pixel, not once per ray). A sample takes the
colour of the pixel whose triangle it meets nearest, the sky's colour along its ray if it meets none and a
neighbour shows the sky, else the pixel's own; the pixel gets their mean. That is the coverage of a 4×4
supersampled pixel, with the shading of the neighbours standing in for shading every sample. Pixels inside an object are copied: triangle edges within one object have the same shading on
either side (a sampled texture or a self-occluding fold of the cloth keeps its one sample).

The triangle of every pixel comes from the shading pass (`shade` stores it in `tri_px`, the static scene's in
`tri_static`); on an incremental frame `seed` first gives the tiles `classify` looked at their static
triangles, which the pixels it re-shades then overwrite. The filter reaches one pixel around: an incremental
frame filters those tiles and a ring of one pixel around each, every other pixel of `dst` keeps its colour of
an earlier frame, and the result is the full frame's to the bit (one code path for both).
"""
import taichi as ti

from .frame_constants import OFFSET, camera
from .lighting import sky_color
from .surface import pixel_ray

vec3 = ti.math.vec3

SAMPLES = 4                 # per side of a pixel at an edge: 4 × 4 coverage samples
TILE = 16                   # render/tiles.py TILE: the incremental frame's unit


MAX_CAND = 6                # distinct triangles of the 3×3 a pixel's samples are tested against


@ti.func
def is_edge(tri: ti.template(), geom: ti.template(), x, y, W, H):
    """Does a 4-neighbour of (x, y) show another object or the sky? The triangles are compared first (no
    gather inside one triangle), and the objects only where they differ."""
    t0 = tri[x, y]
    tw = tri[ti.max(x - 1, 0), y]
    te = tri[ti.min(x + 1, W - 1), y]
    ts = tri[x, ti.max(y - 1, 0)]
    tn = tri[x, ti.min(y + 1, H - 1)]
    edge = False
    if (tw != t0) | (te != t0) | (ts != t0) | (tn != t0):
        o0 = ti.select(t0 >= 0, geom.tri_obj[ti.max(t0, 0)], -1)
        for tk in ti.static([tw, te, ts, tn]):
            edge |= (tk != t0) & (ti.select(tk >= 0, geom.tri_obj[ti.max(tk, 0)], -1) != o0)
    return edge


@ti.func
def coverage(src: ti.template(), tri: ti.template(), geom: ti.template(), cst: ti.template(), x, y):
    """The mean colour of the SAMPLES² rays through edge pixel (x, y)."""
    eye, right, up, fwd, sx, sy, W, H = camera(cst)
    col = src[x, y]
    # the distinct triangles of the 3×3 (at most MAX_CAND): corner, edges and the colour of a pixel showing it
    c_p0 = ti.Matrix.zero(ti.f32, MAX_CAND, 3)
    c_e1 = ti.Matrix.zero(ti.f32, MAX_CAND, 3)
    c_e2 = ti.Matrix.zero(ti.f32, MAX_CAND, 3)
    c_col = ti.Matrix.zero(ti.f32, MAX_CAND, 3)
    c_id = ti.Vector([-1] * MAX_CAND)
    n_c = 0
    sky_near = False
    for k in ti.static(range(9)):
        xi = ti.math.clamp(x + k // 3 - 1, 0, W - 1)
        yi = ti.math.clamp(y + k % 3 - 1, 0, H - 1)
        tk = tri[xi, yi]
        sky_near |= tk < 0
        seen = tk < 0
        for j in ti.static(range(MAX_CAND)):
            seen |= c_id[j] == tk
        if not seen and n_c < MAX_CAND:
            ids = geom.tri[tk]
            p0 = geom.vpos[ids[0]]
            e1, e2 = geom.vpos[ids[1]] - p0, geom.vpos[ids[2]] - p0
            cc = src[xi, yi]
            for j in ti.static(range(MAX_CAND)):
                if j == n_c:
                    c_id[j] = tk
                    for q in ti.static(range(3)):
                        c_p0[j, q], c_e1[j, q], c_e2[j, q], c_col[j, q] = p0[q], e1[q], e2[q], cc[q]
            n_c += 1
    zenith = vec3([cst[OFFSET["zenith"] + i] for i in ti.static(range(3))])
    horizon = vec3([cst[OFFSET["horizon"] + i] for i in ti.static(range(3))])
    acc = vec3(0.0)
    for s in range(SAMPLES * SAMPLES):
        fx = x + ((s // SAMPLES) + 0.5) / SAMPLES - 0.5
        fy = y + ((s % SAMPLES) + 0.5) / SAMPLES - 0.5
        d = pixel_ray(fx, fy, ti.cast(W, ti.f32), ti.cast(H, ti.f32), right, up, fwd, sx, sy)
        best = 1e30
        c = col
        for j in ti.static(range(MAX_CAND)):          # Möller–Trumbore, as render/surface.py
            e1 = vec3(c_e1[j, 0], c_e1[j, 1], c_e1[j, 2])
            e2 = vec3(c_e2[j, 0], c_e2[j, 1], c_e2[j, 2])
            pv = d.cross(e2)
            det = e1.dot(pv)
            ok = ti.abs(det) > 1e-20
            inv = 1.0 / ti.select(ok, det, 1.0)
            tv = eye - vec3(c_p0[j, 0], c_p0[j, 1], c_p0[j, 2])
            qv = tv.cross(e1)
            b1 = tv.dot(pv) * inv
            b2 = d.dot(qv) * inv
            t = e2.dot(qv) * inv
            hit = ok & (c_id[j] >= 0) & (b1 >= 0.0) & (b2 >= 0.0) & (b1 + b2 <= 1.0) & (t > 0.0) & (t < best)
            best = ti.select(hit, t, best)
            c = ti.select(hit, vec3(c_col[j, 0], c_col[j, 1], c_col[j, 2]), c)
        if best >= 1e30 and sky_near:
            c = sky_color(d, zenith, horizon)
        acc += c
    col = acc / (SAMPLES * SAMPLES)
    return col


@ti.data_oriented
class AntiAlias:
    """The filter over an image of the renderer's size, in the screen tiles of render/tiles.py, and its list of
    edge pixels."""

    def __init__(self, width, height):
        self.nx, self.ny = -(-width // TILE), -(-height // TILE)
        self.edges = ti.field(ti.i32, shape=self.nx * self.ny * (TILE + 2) * (TILE + 2))   # x·H + y
        self.n_edges = ti.field(ti.i32, shape=())
        self.flag = ti.field(ti.u8, shape=(width, height))     # 1: a 4-neighbour shows another triangle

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

    @ti.func
    def _copy_and_flag(self, src: ti.template(), dst: ti.template(), tri: ti.template(), x, y, W, H):
        """Copy the pixel and flag it if a 4-neighbour shows another triangle (branch-free: it vectorizes)."""
        dst[x, y] = src[x, y]
        t0 = tri[x, y]
        d = ((tri[ti.max(x - 1, 0), y] != t0) | (tri[ti.min(x + 1, W - 1), y] != t0)
             | (tri[x, ti.max(y - 1, 0)] != t0) | (tri[x, ti.min(y + 1, H - 1)] != t0))
        self.flag[x, y] = ti.cast(ti.select(d, 1, 0), ti.u8)

    @ti.func
    def _list(self, tri: ti.template(), geom: ti.template(), x, y, W, H):
        if self.flag[x, y] != 0:
            if is_edge(tri, geom, x, y, W, H):
                self.edges[ti.atomic_add(self.n_edges[None], 1)] = x * H + y

    @ti.kernel
    def apply(self, src: ti.template(), dst: ti.template(), tri: ti.template(), geom: ti.template(),
              cst: ti.template(), tiles: ti.template(), tiles_n: ti.template(), W: ti.i32, H: ti.i32, full: ti.i32):
        """dst = the filtered src over the drawn W × H corner (full != 0), or over the tiles[0:tiles_n] (tile
        ids tx·ny + ty, render/tiles.py) and a ring of one pixel around each (the filter reads one pixel
        around: a pixel next to a changed tile may change; a ring pixel between two listed tiles is done twice,
        with the same result). First the pixels are copied and flagged where a neighbour shows another triangle,
        then the flagged ones whose neighbour is another object listed (columns, each a contiguous run), then
        the list gets its coverage samples, in one loop for both kinds of frame (reading
        src only: the order does not matter), so a pixel gets the same bits whichever frame filters it."""
        ny = ti.static(self.ny)
        self.n_edges[None] = 0
        for x in range(W * full):
            for y in range(H):
                self._copy_and_flag(src, dst, tri, x, y, W, H)
        for x in range(W * full):
            for y in range(H):
                self._list(tri, geom, x, y, W, H)
        for c in range(tiles_n[None] * (1 - full) * (TILE + 2)):      # a column of a tile and its ring
            t = tiles[c // (TILE + 2)]
            x = (t // ny) * TILE - 1 + c % (TILE + 2)
            y0 = ti.max((t % ny) * TILE - 1, 0)
            y1 = ti.min((t % ny) * TILE + TILE + 1, H)
            if 0 <= x < W:
                for y in range(y0, y1):
                    self._copy_and_flag(src, dst, tri, x, y, W, H)
        for c in range(tiles_n[None] * (1 - full) * (TILE + 2)):
            t = tiles[c // (TILE + 2)]
            x = (t // ny) * TILE - 1 + c % (TILE + 2)
            y0 = ti.max((t % ny) * TILE - 1, 0)
            y1 = ti.min((t % ny) * TILE + TILE + 1, H)
            if 0 <= x < W:
                for y in range(y0, y1):
                    self._list(tri, geom, x, y, W, H)
        for k in range(self.n_edges[None]):
            x, y = self.edges[k] // H, self.edges[k] % H
            dst[x, y] = coverage(src, tri, geom, cst, x, y)
