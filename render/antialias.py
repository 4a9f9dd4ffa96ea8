"""Anti-aliasing for the deferred renderer: coverage samples at the edges of surfaces (docs/rendering.md
"Anti-aliasing"), from the shaded image `src` into the output image `dst`.

The visibility buffer holds one triangle per pixel, and the shading pass one colour per pixel. At a pixel on
an edge (`is_edge`: one of its 4 neighbours shows the sky, another object, or the same object at a depth that
jumps, as where the cloth folds over itself or a hole shows the cloth behind) the filter casts
SAMPLES × SAMPLES rays through the pixel (a regular grid) and intersects each with the distinct triangles that
the pixel and its 8 neighbours show, at most MAX_CAND of them (Möller–Trumbore, as render/surface.py does for the
pixel centre, with the hole mask's alpha test where the object is masked, as the rasterizer does; each triangle
is read once per pixel, not once per ray). A sample takes the colour of the pixel whose triangle it meets
nearest, the sky's colour along its ray if it meets none and a neighbour shows the sky, else the pixel's own;
the pixel gets their mean. That is the coverage of a 4×4 supersampled pixel, with the shading of the neighbours
standing in for shading every sample. Other pixels are copied: the normals of a mesh are interpolated across
its triangles and its texture is continuous, so a triangle boundary without a depth jump is no edge of the
shading (a sampled texture keeps its one sample).

The pixels' triangles and depths are the visibility buffer's, which holds the whole frame on an incremental
frame too (the renderer restores it from its cache and draws the cloth). On a full frame the filter runs over
the drawn corner, on an incremental one over the screen tiles (render/tiles.py) `classify` looked at and a ring
of one pixel around each (the filter reads one pixel around: a pixel next to a changed tile may change). Every
other pixel of `dst` keeps its colour of an earlier frame, and the result is the full frame's to the bit (one
code path for both).
"""
import taichi as ti

from .frame_constants import OFFSET, camera
from .lighting import sky_color
from .raster import EMPTY_ID, GeometryBuffers, sample_mask

vec2, vec3 = ti.math.vec2, ti.math.vec3

SAMPLES = 4                 # per side of a pixel at an edge: 4 × 4 coverage samples
TILE = 16                   # render/tiles.py TILE: the incremental frame's unit
MAX_CAND = 6                # distinct triangles of the 3×3 a pixel's samples are tested against
MAX_OBJ = GeometryBuffers.MAX_OBJ
DEPTH_JUMP = 0.01           # within one object, a jump of 1 % of the depth is an edge (is_edge)


@ti.func
def is_edge(vis: ti.template(), geom: ti.template(), starts: ti.template(), x, y, W, H):
    """Does a 4-neighbour of (x, y) show another triangle that is the sky where (x, y) is not (or the reverse), of
    another object, or of the same object behind a fold? An object's triangles are one run of ids, from
    starts[o] to starts[o + 1] (set_objects): one load by index per pixel, not one per neighbour. A fold (the
    cloth in front of itself, a hole's rim over the cloth behind) is a jump in depth: on a plane the inverse
    depth is affine across the screen, so its second difference along x or y is zero at any slope, and more
    than DEPTH_JUMP of 1/d at the pixel is a jump of about that fraction of the depth."""
    t0 = vis.id[x, y]
    lo, hi = 0, EMPTY_ID             # the run of t0's object
    if t0 < starts[1]:               # the cloth's (or the first object's): no load by index
        hi = starts[1]
    elif t0 != EMPTY_ID:
        o0 = geom.tri_obj[t0]
        lo, hi = starts[o0], starts[o0 + 1]
    edge = False
    inv = ti.Vector([0.0] * 4)
    for k in ti.static(range(4)):
        xi = ti.math.clamp(x + ti.static((-1, 1, 0, 0))[k], 0, W - 1)
        yi = ti.math.clamp(y + ti.static((0, 0, -1, 1))[k], 0, H - 1)
        tk = vis.id[xi, yi]
        inv[k] = 1.0 / ti.bit_cast(vis.depth[xi, yi], ti.f32)     # 0 for the sky (+inf)
        edge |= (tk != t0) & ((t0 == EMPTY_ID) | (tk == EMPTY_ID) | (tk < lo) | (tk >= hi))
    if not edge and t0 != EMPTY_ID:
        i0 = 1.0 / ti.bit_cast(vis.depth[x, y], ti.f32)
        fold = ti.max(ti.abs(inv[0] + inv[1] - 2.0 * i0), ti.abs(inv[2] + inv[3] - 2.0 * i0))
        edge = fold > DEPTH_JUMP * i0
    return edge


@ti.func
def coverage(src: ti.template(), vis: ti.template(), geom: ti.template(), cst: ti.template(), mask: ti.template(),
             alpha: ti.template(), x, y):
    """The mean colour of the SAMPLES² rays through edge pixel (x, y). alpha (compile-time): the bound hole mask
    applies to masked objects."""
    eye, right, up, fwd, sx, sy, W, H = camera(cst)
    col = src[x, y]
    # the distinct triangles of the 3×3 (at most MAX_CAND): the parts of Möller–Trumbore that do not depend on
    # the ray (below), the colour of a pixel showing it, and for the alpha test whether its object is masked and
    # its corners' uv
    c_n = ti.Matrix.zero(ti.f32, MAX_CAND, 3)
    c_m = ti.Matrix.zero(ti.f32, MAX_CAND, 3)
    c_q = ti.Matrix.zero(ti.f32, MAX_CAND, 3)
    c_t = ti.Vector([0.0] * MAX_CAND)
    c_col = ti.Matrix.zero(ti.f32, MAX_CAND, 3)
    c_uv = ti.Matrix.zero(ti.f32, MAX_CAND, 6)
    c_masked = ti.Vector([0] * MAX_CAND)
    c_id = ti.Vector([-1] * MAX_CAND)
    n_c = 0
    sky_near = False
    for k in ti.static(range(9)):
        xi = ti.math.clamp(x + k // 3 - 1, 0, W - 1)
        yi = ti.math.clamp(y + k % 3 - 1, 0, H - 1)
        tk = vis.id[xi, yi]
        sky_near |= tk == EMPTY_ID
        seen = tk == EMPTY_ID
        for j in ti.static(range(MAX_CAND)):
            seen |= c_id[j] == tk
        if not seen and n_c < MAX_CAND:
            ids = geom.tri[tk]
            p0 = geom.vpos[ids[0]]
            e1, e2 = geom.vpos[ids[1]] - p0, geom.vpos[ids[2]] - p0
            tv = eye - p0
            qv = tv.cross(e1)
            nv, mv, tq = e2.cross(e1), e2.cross(tv), e2.dot(qv)
            cc = src[xi, yi]
            msk = 0
            uv = ti.Vector([0.0] * 6)
            if ti.static(alpha):
                if geom.obj_flags[geom.tri_obj[tk]][1] > 0.5:
                    msk = 1
                    for v in ti.static(range(3)):
                        u = geom.vuv[ids[v]]
                        uv[2 * v], uv[2 * v + 1] = u[0], u[1]
            for j in ti.static(range(MAX_CAND)):
                if j == n_c:
                    c_id[j] = tk
                    c_t[j] = tq
                    c_masked[j] = msk
                    for q in ti.static(range(3)):
                        c_n[j, q], c_m[j, q], c_q[j, q], c_col[j, q] = nv[q], mv[q], qv[q], cc[q]
                    for q in ti.static(range(6)):
                        c_uv[j, q] = uv[q]
            n_c += 1
    zenith = vec3([cst[OFFSET["zenith"] + i] for i in ti.static(range(3))])
    horizon = vec3([cst[OFFSET["horizon"] + i] for i in ti.static(range(3))])
    acc = vec3(0.0)
    for s in range(SAMPLES * SAMPLES):
        fx = x + ((s // SAMPLES) + 0.5) / SAMPLES - 0.5
        fy = y + ((s % SAMPLES) + 0.5) / SAMPLES - 0.5
        d = fwd + ((fx + 0.5) / W * 2.0 - 1.0) * sx * right + ((fy + 0.5) / H * 2.0 - 1.0) * sy * up   # unnormalized
        best = 1e30
        c = col
        for j in ti.static(range(MAX_CAND)):
            # Möller–Trumbore as render/surface.py, with p0 the corner, e1, e2 the edges, T = eye − p0 and
            # Q = T × e1: det = e1·(d × e2) = d·(e2 × e1), b1 = T·(d × e2)/det = d·(e2 × T)/det, b2 = d·Q/det,
            # t = e2·Q/det; only the dot products with d are per ray
            if j < n_c:
                det = d.dot(vec3(c_n[j, 0], c_n[j, 1], c_n[j, 2]))
                ok = ti.abs(det) > 1e-20
                inv = 1.0 / ti.select(ok, det, 1.0)
                b1 = d.dot(vec3(c_m[j, 0], c_m[j, 1], c_m[j, 2])) * inv
                b2 = d.dot(vec3(c_q[j, 0], c_q[j, 1], c_q[j, 2])) * inv
                t = c_t[j] * inv
                hit = ok & (b1 >= 0.0) & (b2 >= 0.0) & (b1 + b2 <= 1.0) & (t > 0.0) & (t < best)
                if ti.static(alpha):                   # a hole of the mask lets the ray through (render/raster.py)
                    if hit and c_masked[j] != 0:
                        b0 = 1.0 - b1 - b2
                        uv = vec2(b0 * c_uv[j, 0] + b1 * c_uv[j, 2] + b2 * c_uv[j, 4],
                                  b0 * c_uv[j, 1] + b1 * c_uv[j, 3] + b2 * c_uv[j, 5])
                        hit = sample_mask(mask, uv) >= 0.5
                best = ti.select(hit, t, best)
                c = ti.select(hit, vec3(c_col[j, 0], c_col[j, 1], c_col[j, 2]), c)
        if best >= 1e30 and sky_near:
            c = sky_color(d.normalized(), zenith, horizon)
        acc += c
    col = acc / (SAMPLES * SAMPLES)
    return col


@ti.data_oriented
class AntiAlias:
    """The filter over an image of the renderer's size, in the screen tiles of render/tiles.py."""

    def __init__(self, width, height):
        self.nx, self.ny = -(-width // TILE), -(-height // TILE)
        self.flag = ti.field(ti.u8, shape=(width, height))     # 1: a 4-neighbour shows another triangle
        self.starts = ti.field(ti.i32, shape=MAX_OBJ + 1)       # each object's first triangle id (set_objects)
        self.listed = ti.field(ti.i32, shape=self.nx * self.ny)  # = stamp: the tile is listed this frame

    def set_objects(self, counts):
        """The number of triangles of each object, in the geometry's order (its triangle ids are one run per
        object, render/raster.py GeometryBuffers.upload)."""
        import numpy as np

        a = np.full(MAX_OBJ + 1, EMPTY_ID, np.int64)
        a[:len(counts)] = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self.starts.from_numpy(a.astype(np.int32))

    @ti.func
    def _copy_and_flag(self, src: ti.template(), dst: ti.template(), vis: ti.template(), x, y, W, H):
        """Copy the pixel and flag it if a 4-neighbour shows another triangle (branch-free: it vectorizes)."""
        dst[x, y] = src[x, y]
        t0 = vis.id[x, y]
        d = ((vis.id[ti.max(x - 1, 0), y] != t0) | (vis.id[ti.min(x + 1, W - 1), y] != t0)
             | (vis.id[x, ti.max(y - 1, 0)] != t0) | (vis.id[x, ti.min(y + 1, H - 1)] != t0))
        self.flag[x, y] = ti.cast(ti.select(d, 1, 0), ti.u8)

    @ti.kernel
    def apply(self, src: ti.template(), dst: ti.template(), vis: ti.template(), geom: ti.template(),
              cst: ti.template(), mask: ti.template(), alpha: ti.template(), tiles: ti.template(),
              tiles_n: ti.template(), full: ti.i32, stamp: ti.i32):
        """dst = the filtered src over the drawn W × H corner (full != 0), or over the tiles[0:tiles_n] (tile
        ids tx·ny + ty, render/tiles.py) and a ring of one pixel around each. One parallel loop over columns
        (each a contiguous run: the whole height on a full frame, a tile's and its ring's on an incremental one;
        on a loaded machine every parallel loop costs a wake-up of the worker threads): the column's pixels are
        copied and flagged where a neighbour shows another triangle, then each flagged pixel that is an edge
        (`is_edge`) gets its coverage samples. The samples read src only, so the order does not matter and a
        pixel gets the same bits whichever frame filters it. A ring pixel that lies in a listed tile is left to
        that tile's columns (`listed` holds this frame's `stamp` for each listed tile); one in an unlisted tile
        between two listed ones is done by both, each writing it copied and then, if it is an edge, its
        samples' mean: its last write is the same value whichever column writes last.
        alpha (compile-time): apply the hole mask `mask` to masked objects' triangles."""
        ny = ti.static(self.ny)
        W = ti.cast(cst[OFFSET["W"]], ti.i32)
        H = ti.cast(cst[OFFSET["H"]], ti.i32)
        n_cols = tiles_n[None] * (TILE + 2)         # a column of a tile and its ring
        if full != 0:
            n_cols = W
        if full == 0:                               # (not a top-level loop: serial, no wake-up)
            for k in range(tiles_n[None]):
                self.listed[tiles[k]] = stamp
        for c in range(n_cols):
            x = c
            ox, oy, i = 0, 0, 1
            if full == 0:
                t = tiles[c // (TILE + 2)]
                i = c % (TILE + 2)
                x = (t // ny) * TILE - 1 + i
                ox, oy = t // ny, t % ny
            if 0 <= x < W:
                for seg in ti.static(range(3)):
                    # a full frame: the column in one segment; an incremental one: the rows of tile (ox, oy) and
                    # the ring's rows above and below, each left to its own tile's columns when that is listed
                    ya, yb, mine = 0, H, seg == 0
                    if full == 0:
                        tx = ox + ti.select(i == 0, -1, ti.select(i == TILE + 1, 1, 0))
                        ty = oy + ti.static(seg - 1)
                        ya = ti.max(ty * TILE, 0)
                        yb = ti.min(ty * TILE + TILE, H)
                        if ti.static(seg != 1):
                            ya = ti.max(oy * TILE - 1 if ti.static(seg == 0) else oy * TILE + TILE, 0)
                            yb = ti.min(ya + 1, H)
                        mine = False
                        if 0 <= ty < ny:                  # (x is in the image, so tx is a tile)
                            mine = (tx == ox and ty == oy) or self.listed[tx * ny + ty] != stamp
                    if mine:
                        for y in range(ya, yb):
                            self._copy_and_flag(src, dst, vis, x, y, W, H)
                        for y in range(ya, yb):
                            if self.flag[x, y] != 0:
                                if is_edge(vis, geom, self.starts, x, y, W, H):
                                    dst[x, y] = coverage(src, vis, geom, cst, mask, alpha, x, y)
