"""Triangle rasterization, parallel over triangles (docs/rendering.md).

- Camera pass: a visibility buffer of two 32-bit fields (VisBuffer), filled in two sweeps over the
  triangles in one launch: the depth sweep does an `atomic_min` of each covered pixel's linear depth bits
  (positive f32 bits compare like ints), the id sweep an `atomic_min` of the triangle id where the
  triangle's depth equals the pixel's. Concurrent triangles never race, the nearest wins and ties go to
  the lower id, with 32-bit atomics only (every backend has them; many Vulkan and Metal devices have no
  64-bit ones). Shading is deferred (render/shading.py) and recomputes everything from the id.
- Shadow pass: the same rasterizer into i32 depth maps.
- Depth is the perspective-correctly interpolated *linear* view depth (metres), so one code path serves
  perspective and orthographic projections (ortho: 1/w = 1, the interpolation is affine).
- Perspective-correct barycentrics: β_i ∝ λ_i / w_i (λ = screen-space barycentrics).
- Near-plane clipping in world space (a triangle crossing the near plane becomes one or two).
- Alpha test (fig. 2.14): masked triangles look up the hole mask at the perspective-correct uv and
  dead cloth quads (cloth.quad_alive == 0) are skipped — in both passes, so holes let light through.
- Static geometry is rasterized once into cached buffers (per camera / light setup); every frame only
  the cloth is rasterized after the buffers are restored from the cache inside the cloth's dirty
  rectangle of the previous frame (one fused "clear" kernel, render/renderer.py).
"""
import numpy as np
import taichi as ti

EMPTY_DEPTH = 0x7F800000          # +inf as i32 bits
EMPTY_ID = 0x7FFFFFFF             # no triangle (sky): larger than every triangle id
EMPTY_KEY = (EMPTY_DEPTH << 32) | EMPTY_ID     # VisBuffer.to_numpy() of an empty pixel
# what a pass writes: the visibility buffer's depth, an i32 shadow depth map, the visibility buffer's id
TARGET_VIS, TARGET_DEPTH, TARGET_VIS_ID = 0, 1, 2

class RasterConfig:
    """How the rasterizer loops over triangles are launched, read when their kernels compile.
    block_dim: threads per work group (0: the backend's default; the app sets a smaller one on a driver that
    gets atomics inside loops wrong in wider groups, app/taichi_tuning/backend_probe.py).
    loop_budget: loop iterations one thread may run (0: no limit; the app sets one below the cap of a driver that
    ends a thread's loops after a fixed number in all). With a budget each triangle is rasterized by several
    threads, one per band of columns (`column_bands`), so that none loops over more pixels than the budget."""
    block_dim = 0
    loop_budget = 0


vec2, vec3, vec4 = ti.math.vec2, ti.math.vec3, ti.math.vec4
mat4 = ti.math.mat4


def _cap(n, lo=64):
    """Capacity rounded up to a power of two, so that later scenes of similar size reuse the fields
    (and the compiled kernels: Taichi specialises kernels per field)."""
    return max(lo, 1 << int(np.ceil(np.log2(max(n, 1)))))


@ti.data_oriented
class VisBuffer:
    """The camera pass's visibility buffer: per pixel the nearest surface's linear depth (f32 bits as i32,
    EMPTY_DEPTH: nothing) and its triangle id (EMPTY_ID: sky). Kernels take the buffer as a template and
    read `.depth` and `.id`."""

    def __init__(self, width, height):
        self.depth = ti.field(ti.i32, shape=(width, height))
        self.id = ti.field(ti.i32, shape=(width, height))

    def to_numpy(self):
        """(W, H) uint64 keys depth_bits << 32 | id: one array that two pixels share iff they see the same
        triangle at the same depth (EMPTY_KEY: sky)."""
        d = self.depth.to_numpy().astype(np.uint32).astype(np.uint64)
        return (d << np.uint64(32)) | self.id.to_numpy().astype(np.uint32).astype(np.uint64)

    @ti.kernel
    def copy_from(self, src: ti.template()):
        """Depth and ids of another VisBuffer of the same size (a kernel)."""
        for x, y in self.depth:
            self.depth[x, y], self.id[x, y] = src.depth[x, y], src.id[x, y]


@ti.func
def vis_depth(vis: ti.template(), x, y):
    """Linear view depth (metres) of a visibility-buffer pixel that shows a triangle."""
    return ti.bit_cast(vis.depth[x, y], ti.f32)


@ti.data_oriented
class GeometryBuffers:
    """All triangles of the scene in one set of fields. The cloth (if any) comes first:
    vertices [0, nx·ny) with id i·ny + j, triangles [0, 2(nx−1)(ny−1)), triangle 2q(+1) of quad q.
    Fields have a capacity; counts (n_cloth_tris, n_tris) are passed to the kernels as arguments."""

    MAX_OBJ = 32

    def __init__(self, n_verts, n_tris):
        self.cap_verts, self.cap_tris = _cap(n_verts), _cap(n_tris)
        # A vertex's position, normal and uv side by side in one record, and a triangle's corners with its object
        # (`place` of several fields on one dense node): the shading pass reads them by index per pixel, and
        # one record is one or two cache lines where separate fields cost a line each.
        self.vpos, self.vnrm, self.vuv = ti.Vector.field(3, ti.f32), ti.Vector.field(3, ti.f32), ti.Vector.field(2, ti.f32)
        ti.root.dense(ti.i, self.cap_verts).place(self.vpos, self.vnrm, self.vuv)
        self.vtan = ti.Vector.field(3, ti.f32, shape=self.cap_verts)
        self.vscr = ti.Vector.field(4, ti.f32, shape=self.cap_verts)     # camera projection (raster.project)
        self.tri, self.tri_obj = ti.Vector.field(3, ti.i32), ti.field(ti.i32)
        ti.root.dense(ti.i, self.cap_tris).place(self.tri, self.tri_obj)
        self.obj_color = ti.Vector.field(3, ti.f32, shape=self.MAX_OBJ)
        self.obj_k = ti.Vector.field(4, ti.f32, shape=self.MAX_OBJ)       # K_A, K_D, K_S, exponent
        self.obj_flags = ti.Vector.field(4, ti.f32, shape=self.MAX_OBJ)   # textured, masked, two-sided, checker
        self.obj_reflect = ti.field(ti.f32, shape=self.MAX_OBJ)
        self.n_cloth_tris = self.n_tris = self.n_verts = 0

    @staticmethod
    def sizes(meshes, cloth_shape):
        """(vertices, triangles) the meshes and a cloth of cloth_shape (nx, ny) or None need."""
        nv = sum(len(m.pos) for m in meshes)
        nt = sum(len(m.tris) for m in meshes)
        if cloth_shape is not None:
            nx, ny = cloth_shape
            nv += nx * ny
            nt += 2 * (nx - 1) * (ny - 1)
        return nv, nt

    def fits(self, meshes, cloth_shape):
        """True when the meshes and the cloth fit the fields' capacity (and MAX_OBJ objects)."""
        nv, nt = self.sizes(meshes, cloth_shape)
        return nv <= self.cap_verts and nt <= self.cap_tris and len(meshes) + 1 <= self.MAX_OBJ

    def upload(self, meshes, cloth_shape=None, cloth_surface=None):
        """Copy the meshes (after the cloth's grid of cloth_shape, if any) and their surfaces in -> self."""
        from .mesh import cloth_uv, grid_tris

        pos, nrm, tan, uv, tris, obj, surfaces = [], [], [], [], [], [], []
        nv = 0
        self.cloth_shape = cloth_shape
        if cloth_shape is not None:
            nx, ny = cloth_shape
            pos.append(np.zeros((nx * ny, 3)))
            nrm.append(np.tile([0.0, 1.0, 0.0], (nx * ny, 1)))
            tan.append(np.tile([1.0, 0.0, 0.0], (nx * ny, 1)))
            uv.append(cloth_uv(nx, ny))
            t = grid_tris(nx, ny)
            tris.append(t)
            obj.append(np.zeros(len(t), np.int32))
            surfaces.append(cloth_surface)
            nv = nx * ny
        self.n_cloth_tris = sum(len(t) for t in tris)
        for m in meshes:
            pos.append(m.pos), nrm.append(m.nrm), tan.append(m.tan), uv.append(m.uv)
            tris.append(m.tris + nv)
            obj.append(np.full(len(m.tris), len(surfaces), np.int32))
            surfaces.append(m.surface)
            nv += len(m.pos)
        if not tris:
            raise ValueError("nothing to render: no meshes and no cloth")
        P = np.concatenate(pos).astype(np.float32)
        self.n_verts, self.n_tris = len(P), int(sum(len(t) for t in tris))
        self.bounds = (P.min(0), P.max(0))

        def pad(a, n, dtype):
            full = np.zeros((n,) + a.shape[1:], dtype)
            full[:len(a)] = a
            return full

        nv, nt = self.cap_verts, self.cap_tris
        # one upload kernel for all six fields (a from_numpy per field would build six kernels at start)
        self._upload(pad(P, nv, np.float32), pad(np.concatenate(nrm), nv, np.float32),
                     pad(np.concatenate(tan), nv, np.float32), pad(np.concatenate(uv), nv, np.float32),
                     pad(np.concatenate(tris), nt, np.int32), pad(np.concatenate(obj), nt, np.int32))
        self.surfaces = surfaces
        self.upload_surfaces()
        return self

    def upload_surfaces(self):
        """Copy the objects' Surface parameters into the fields again (after a change of self.surfaces)."""
        s = self.surfaces
        n = self.MAX_OBJ

        def pad(rows, w):
            a = np.zeros((n, w) if w else (n,), np.float32)
            a[:len(rows)] = rows
            return a

        self._upload_surfaces(pad([x.color for x in s], 3), pad([[x.ka, x.kd, x.ks, x.exponent] for x in s], 4),
                              pad([[x.textured, x.masked, x.two_sided, x.checker] for x in s], 4),
                              pad([x.reflect for x in s], 0))

    @ti.kernel
    def _upload(self, pos: ti.types.ndarray(dtype=vec3, ndim=1), nrm: ti.types.ndarray(dtype=vec3, ndim=1),
                tan: ti.types.ndarray(dtype=vec3, ndim=1), uv: ti.types.ndarray(dtype=vec2, ndim=1),
                tri: ti.types.ndarray(dtype=ti.types.vector(3, ti.i32), ndim=1), obj: ti.types.ndarray(dtype=ti.i32, ndim=1)):
        for i in self.vpos:
            self.vpos[i], self.vnrm[i], self.vtan[i], self.vuv[i] = pos[i], nrm[i], tan[i], uv[i]
        for t in self.tri:
            self.tri[t], self.tri_obj[t] = tri[t], obj[t]

    @ti.kernel
    def _upload_surfaces(self, color: ti.types.ndarray(dtype=vec3, ndim=1), k: ti.types.ndarray(dtype=vec4, ndim=1),
                         flags: ti.types.ndarray(dtype=vec4, ndim=1), reflect: ti.types.ndarray(dtype=ti.f32, ndim=1)):
        for o in self.obj_color:
            self.obj_color[o], self.obj_k[o], self.obj_flags[o], self.obj_reflect[o] = color[o], k[o], flags[o], reflect[o]


@ti.func
def sample_mask(mask: ti.template(), uv):
    """Nearest texel of the hole mask, texel (col, row-from-bottom) ↔ uv = (col/(W−1), row/(H−1))."""
    w, h = mask.shape
    c = ti.math.clamp(ti.cast(ti.round(uv[0] * (w - 1)), ti.i32), 0, w - 1)
    r = ti.math.clamp(ti.cast(ti.round(uv[1] * (h - 1)), ti.i32), 0, h - 1)
    return mask[c, r]


@ti.func
def edge(a, b, px, py):
    """The edge function of a -> b at (px, py): positive on its left (a ti.func)."""
    return (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0])


@ti.func
def project(vp, drow, p, W, H):
    """World point p seen through view-projection vp on a W × H target: its pixel position (x, y), 1/w
    and its linear depth (drow · p). The camera pass projects every vertex once a frame (vertex stage);
    the shadow pass and the near-plane clip's new points project per triangle."""
    c = vp @ vec4(p, 1.0)
    iw = 1.0 / c[3]
    return vec4((c[0] * iw * 0.5 + 0.5) * W, (c[1] * iw * 0.5 + 0.5) * H, iw, drow.dot(vec4(p, 1.0)))


@ti.func
def project3(vp, drow, a, b, c, n, W, H):
    """project() of the first n of the points a, b, c (the rest stay zero), in a runtime loop: one copy of
    the projection in the kernel instead of n (each copy costs tens of ms of start-up: front end and first
    launch)."""
    P = ti.Matrix([[a[0], a[1], a[2]], [b[0], b[1], b[2]], [c[0], c[1], c[2]]])
    Q = ti.Matrix.zero(ti.f32, 3, 4)
    for k in range(n):
        q = project(vp, drow, vec3(P[k, 0], P[k, 1], P[k, 2]), W, H)
        for m in ti.static(range(4)):
            Q[k, m] = q[m]
    return (vec4(Q[0, 0], Q[0, 1], Q[0, 2], Q[0, 3]), vec4(Q[1, 0], Q[1, 1], Q[1, 2], Q[1, 3]),
            vec4(Q[2, 0], Q[2, 1], Q[2, 2], Q[2, 3]))


@ti.func
def column_bands(W, H):
    """Bands of columns each triangle is cut into (RasterConfig.loop_budget): as many as keep one band's pixels of
    a W x H target within the budget; 1 without a budget."""
    nb = 1
    if ti.static(RasterConfig.loop_budget):
        cols = ti.max(1, RasterConfig.loop_budget // ti.max(H, 1))
        nb = (W + cols - 1) // cols
    return nb


@ti.func
def raster_sub(q0, q1, q2, e0, e1, e2, W, H, tid, uv0, uv1, uv2, alpha,
               mask: ti.template(), target: ti.template(), slot, mode: ti.template(),
               dirty: ti.template(), dslot, track, trackf: ti.template(), band, n_bands):
    """Rasterize a triangle whose vertices (all in front of the near plane) project to q_i = (x, y, 1/w,
    depth) (render.raster.project); e_i = barycentrics of vertex i in the original triangle (for clipped
    pieces). mode (compile-time): TARGET_VIS the visibility buffer's depth sweep, TARGET_VIS_ID its id sweep
    (after the depth sweep of the same triangles), TARGET_DEPTH a shadow depth map target[slot]. track != 0:
    grow dirty[dslot] by the triangle's pixel box where trackf asks. Only the columns of band `band` of
    `n_bands` (column_bands) are drawn: all of them with one band."""
    s0, s1, s2 = vec2(q0[0], q0[1]), vec2(q1[0], q1[1]), vec2(q2[0], q2[1])
    iw0, iw1, iw2 = q0[2], q1[2], q2[2]
    d0, d1, d2 = q0[3], q1[3], q2[3]
    # The pixel box first: most triangles of a fine mesh seen from afar cover no pixel centre at all.
    x0 = ti.max(ti.cast(ti.ceil(ti.min(s0[0], s1[0], s2[0]) - 0.5), ti.i32), 0)
    x1 = ti.min(ti.cast(ti.floor(ti.max(s0[0], s1[0], s2[0]) - 0.5), ti.i32), W - 1)
    y0 = ti.max(ti.cast(ti.ceil(ti.min(s0[1], s1[1], s2[1]) - 0.5), ti.i32), 0)
    y1 = ti.min(ti.cast(ti.floor(ti.max(s0[1], s1[1], s2[1]) - 0.5), ti.i32), H - 1)
    area = 0.0
    if x0 <= x1 and y0 <= y1:
        area = edge(s0, s1, s2[0], s2[1])
    if ti.abs(area) > 1e-12:
        inv_area = 1.0 / area
        if track != 0:   # per triangle, only for buffers whose vertex bound does not hold (trackf)
            if trackf[dslot] != 0:
                ti.atomic_min(dirty[dslot][0], x0)
                ti.atomic_min(dirty[dslot][1], y0)
                ti.atomic_max(dirty[dslot][2], x1)
                ti.atomic_max(dirty[dslot][3], y1)
        # Edge functions are affine in the pixel position: step them instead of re-evaluating. Columns
        # outside, rows inside: y is the contiguous index of the buffers ([x, y] and [slot, x, y]).
        a0y = (s2[0] - s1[0]) * inv_area
        a1y = (s0[0] - s2[0]) * inv_area
        cx0, cx1 = x0, x1
        if n_bands > 1:
            cols = (W + n_bands - 1) // n_bands
            cx0, cx1 = ti.max(x0, band * cols), ti.min(x1, band * cols + cols - 1)
        for px in range(cx0, cx1 + 1):
            fx = px + 0.5
            fy = y0 + 0.5
            l0 = edge(s1, s2, fx, fy) * inv_area
            l1 = edge(s2, s0, fx, fy) * inv_area
            for py in range(y0, y1 + 1):
                # l0 and l1 step by constants, so (floating point rounding being monotone) once one of them
                # is negative and falling it stays negative: the rest of the column is outside.
                if (l0 < 0.0 and a0y < 0.0) or (l1 < 0.0 and a1y < 0.0):
                    break
                l2 = 1.0 - l0 - l1
                if l0 >= 0.0 and l1 >= 0.0 and l2 >= 0.0:
                    r0, r1, r2 = l0 * iw0, l1 * iw1, l2 * iw2
                    qs = 1.0 / (r0 + r1 + r2)
                    b0, b1, b2 = r0 * qs, r1 * qs, r2 * qs          # perspective-correct
                    depth = b0 * d0 + b1 * d1 + b2 * d2
                    keep = True
                    if alpha:
                        bo = b0 * e0 + b1 * e1 + b2 * e2           # barycentrics in the original triangle
                        uv = bo[0] * uv0 + bo[1] * uv1 + bo[2] * uv2
                        keep = sample_mask(mask, uv) >= 0.5
                    if keep:
                        # A plain read first skips the atomic where the pixel already holds something nearer:
                        # values only fall during a pass, so a stale read is never too small.
                        di = ti.bit_cast(depth, ti.i32)
                        if ti.static(mode == TARGET_VIS):
                            if di < target.depth[px, py]:
                                ti.atomic_min(target.depth[px, py], di)
                        elif ti.static(mode == TARGET_VIS_ID):
                            # the same arithmetic as the depth sweep gives the same bits: equal = nearest
                            if di == target.depth[px, py]:
                                ti.atomic_min(target.id[px, py], tid)
                        else:
                            if di < target[slot, px, py]:
                                ti.atomic_min(target[slot, px, py], di)
                l0 += a0y
                l1 += a1y


@ti.func
def raster_triangle(geom: ti.template(), t, n_cloth, vp, drow, near, W, H, quad_alive: ti.template(), cloth_ny,
                    mask: ti.template(), has_mask, target: ti.template(), slot, mode: ti.template(),
                    dirty: ti.template(), dslot, track, trackf: ti.template(), pre: ti.template(), band, n_bands):
    """Cull dead cloth quads, clip against the near plane (depth ≥ near), rasterize the pieces (their columns of
    band `band` of `n_bands`, raster_sub).
    pre (compile-time): the vertices' projections are in geom.vscr (the camera pass, project_vertices);
    otherwise each triangle projects its own (the shadow pass: one map per slot)."""
    alive = 1
    if t < n_cloth:
        q = t // 2
        alive = quad_alive[q // (cloth_ny - 1), q % (cloth_ny - 1)]
    if alive != 0:
        ids = geom.tri[t]
        q0, q1, q2 = vec4(0.0), vec4(0.0), vec4(0.0)
        if ti.static(pre):
            q0, q1, q2 = geom.vscr[ids[0]], geom.vscr[ids[1]], geom.vscr[ids[2]]
        else:
            q0, q1, q2 = project3(vp, drow, geom.vpos[ids[0]], geom.vpos[ids[1]], geom.vpos[ids[2]], 3, W, H)
        d0, d1, d2 = q0[3], q1[3], q2[3]
        i0, i1, i2 = d0 >= near, d1 >= near, d2 >= near
        n_in = ti.cast(i0, ti.i32) + ti.cast(i1, ti.i32) + ti.cast(i2, ti.i32)
        ob = geom.tri_obj[t]
        alpha = has_mask != 0 and geom.obj_flags[ob][1] > 0.5
        uv0, uv1, uv2 = vec2(0.0), vec2(0.0), vec2(0.0)
        if alpha:
            uv0, uv1, uv2 = geom.vuv[ids[0]], geom.vuv[ids[1]], geom.vuv[ids[2]]
        E0, E1, E2 = vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0), vec3(0.0, 0.0, 1.0)
        # Up to two pieces: (qA, Q1, Q2) and (qA, R1, R2), with barycentrics (eA, f1, f2), (eA, g1, g2).
        # Unclipped (n_in = 3, nearly every triangle): the triangle itself. One raster_sub call site keeps
        # the kernels small (compile time).
        qA, eA = q0, E0
        Q1, Q2, f1, f2 = q1, q2, E1, E2
        R1, R2, g1, g2 = q1, q2, E1, E2
        n_pieces = 1
        if n_in == 0:
            n_pieces = 0
        elif n_in < 3:
            # Clip in world space: rotate (keeping the winding) so that A is the single inside vertex
            # (n_in = 1) or C the single outside vertex (n_in = 2); the two new points N1, N2 lie on the
            # near plane: AB and AC (n_in = 1, piece (A, N1, N2)) or BC and AC (n_in = 2, pieces (A, B, N1)
            # and (A, N1, N2)).
            p0, p1, p2 = geom.vpos[ids[0]], geom.vpos[ids[1]], geom.vpos[ids[2]]
            A, B, C = p0, p1, p2
            qB, eB, eC = q1, E1, E2
            dA, dB, dC = d0, d1, d2
            if (n_in == 1 and i1) or (n_in == 2 and not i0):
                A, B, C, qA, qB, eA, eB, eC, dA, dB, dC = p1, p2, p0, q1, q2, E1, E2, E0, d1, d2, d0
            elif (n_in == 1 and i2) or (n_in == 2 and not i1):
                A, B, C, qA, qB, eA, eB, eC, dA, dB, dC = p2, p0, p1, q2, q0, E2, E0, E1, d2, d0, d1
            ta = (near - dA) / (dC - dA)
            N2, k2 = A + ta * (C - A), eA + ta * (eC - eA)
            N1, k1 = A, eA
            if n_in == 1:
                tb = (near - dA) / (dB - dA)
                N1, k1 = A + tb * (B - A), eA + tb * (eB - eA)
            else:
                tb = (near - dB) / (dC - dB)
                N1, k1 = B + tb * (C - B), eB + tb * (eC - eB)
            qN1, qN2, _q = project3(vp, drow, N1, N2, N2, 2, W, H)
            Q1, Q2, f1, f2 = qN1, qN2, k1, k2
            if n_in == 2:
                Q1, Q2, f1, f2 = qB, qN1, eB, k1
                R1, R2, g1, g2 = qN1, qN2, k1, k2
                n_pieces = 2
        for piece in range(n_pieces):
            S1, S2, h1, h2 = Q1, Q2, f1, f2
            if piece == 1:
                S1, S2, h1, h2 = R1, R2, g1, g2
            raster_sub(qA, S1, S2, eA, h1, h2, W, H, t, uv0, uv1, uv2, alpha, mask, target, slot,
                       mode, dirty, dslot, track, trackf, band, n_bands)


@ti.func
def project_vertices(geom: ti.template(), vp, drow, nv, W, H):
    """The vertex stage of the camera pass: vertices [0, nv) projected once into geom.vscr (each is shared
    by ~6 triangles, which would otherwise project it each)."""
    for v in range(nv):
        geom.vscr[v] = project(vp, drow, geom.vpos[v], W, H)
