"""Renderer: ties the passes together. One renderer for the window (GGUI shows `.image` with
`canvas.set_image`) and for offscreen PNGs.

Per frame (`render`), at most these kernel launches:
  1. the camera's matrix and the shading constants into their fields         (_set_frame)
     and the cloth's vertices, normals, tangents from the simulator's fields (mesh.cloth_vertex)
  2. [only when the light setup changed]  static geometry → shadow maps, copied to their cache
  3. [camera changed since the last frame] static geometry and cloth → visibility buffer in one pass, no cache
     (the next frame would move again; steps 4 and 5 then only touch the shadow maps)
     [first frame repeating the camera]   static geometry → visibility buffer, copied to its cache
     (the buffer is cleared in the rasterizer's launch)
  4. fused clear: restore all buffers from their caches inside the cloth's last dirty rectangles, and this
     frame's dirty rectangles (cloth vertex bounds), in one launch
  5. the cloth → every shadow map and the visibility buffer (alpha-tested holes, dead quads skipped), then
     [camera not moved] the 8×8 map tiles it changed (shadows.mark_changed; only the incremental shading
     reads them). Steps 2, 3 and 5 share one rasterizer kernel per target kind (visibility, depth), so a
     process builds two rasterizers, not four.
  6. deferred shading into `.image` (W, H), y up: in full when the shading arguments changed; else
     [once] the static scene into the cache `img_static` (with `fixed`: pixels whose shadow lookups all
     hit static occluders, and each pixel's shadow tap; with one map and one tap also `img_dark`, the
     static scene in shadow) and its light-space boxes per screen tile (tiles.build_light_boxes);
     `select_tiles` (the 16×16 tiles the cloth can change now or could last frame), `classify` over
     those tiles (cached pixels copied, the rest listed) and `shade` over the list only. Pixels of
     the other tiles keep the cached colour an earlier frame wrote.
  7. [antialias on] coverage samples at the edges of surfaces (objects, folds, holes), `shaded` → `.image`
     (render/antialias.py, edges found in the visibility buffer): the whole image on a full frame, the tiles of
     step 6 and a ring of one pixel around them on an incremental one.
Static meshes are uploaded once (set_meshes); nothing goes through numpy per frame. A frame is drawn into the
corner self.size of the fields (set_render_scale), so the render scale changes without reallocating anything.
"""
from pathlib import Path

import numpy as np
import taichi as ti

from . import mesh as M
from .lights import TYPE_POINT, TYPE_SPOT, LightRig
from .cloth_fields import ClothFields
from .material import Material, plain_material
from .normalmap import PackedTextures
from .raster import (EMPTY_DEPTH, EMPTY_ID, TARGET_DEPTH, TARGET_VIS, TARGET_VIS_ID, GeometryBuffers, RasterConfig,
                           VisBuffer, column_bands, project_vertices, raster_triangle)
from .settings import RenderSettings
from .classify import classify
from .frame_constants import N_CONSTANTS, pack_constants
from .lighting import OUTPUT_MODES, light_kinds_code
from .shading import SHADE_DARK, SHADE_FULL, SHADE_LIST, SHADE_STATIC, LightBuffer, shade
from .shadows import ShadowMaps, light_cameras, mark_changed
from .antialias import AntiAlias
from .tiles import ScreenTiles, build_light_boxes, select_tiles

MAX_SLOTS = 16
BIG = 1 << 30


@ti.data_oriented
class Renderer:
    """The per-pixel renderer: meshes and a cloth given as Taichi fields in, a lit image out. It knows nothing
    of the simulator: `set_meshes(meshes, cloth=ClothFields(x, quad_alive, hole_mask))` binds plain meshes
    (clothlab.render.mesh) and the cloth's fields by reference, so every `render(camera, lights)` draws their
    current state. `set_material(material)` picks the cloth's look (clothlab.render.material). The frame is
    in `image` (a Taichi field (W, H) indexed [x, y], y up, what GGUI's canvas shows) and `pixels()` (numpy
    (H, W, 3), row 0 at the top); `save_png(path)` writes it. Renderer(settings): a RenderSettings, refused
    (RenderError) if out of range.
    """
    min_shadow_slots = 1      # shadow-map slots allocated at least (re-allocating means recompiling kernels)

    def __init__(self, settings: RenderSettings | None = None):
        self.settings = (settings or RenderSettings()).validate()
        W, H = self.settings.width, self.settings.height
        self.image = ti.Vector.field(3, ti.f32, shape=(W, H))
        self.shaded = ti.Vector.field(3, ti.f32, shape=(W, H))   # the shading's image before anti-aliasing
        self.aa = AntiAlias(W, H)
        self._aa_full = True          # the next anti-aliased frame filters the whole image
        # The fields have the settings' size; a frame is drawn into the corner (w, h) = self.size of them
        # (set_render_scale): changing the render scale reallocates nothing and recompiles nothing.
        self.size = (W, H)
        self._vis_cached = False     # vis_static holds the static scene for the camera key _cam_key
        self._maps_fresh = False     # the shadow maps were re-rendered whole this frame (nothing of them to restore)
        self.vis = VisBuffer(W, H)           # depth and triangle id per pixel (render/raster.py)
        self.vis_static = VisBuffer(W, H)
        self.img_static = ti.Vector.field(3, ti.f32, shape=(W, H))    # the static scene shaded (SHADE_STATIC)
        self._static_version = 0     # bumped whenever anything the static shading depends on is re-made
        self._shade_key = None       # shade arguments of the last frame ...
        self._cache_ok = False       # ... and whether img_static was shaded with them
        self.fixed = ti.field(ti.u8, shape=(W, H))      # 1: the cached pixel's shadow lookups all hit static occluders
        self.tap_static = ti.field(ti.i32, shape=(W, H))    # ... else its last shadow tap's texel and depth
        self.thr_static = ti.field(ti.f32, shape=(W, H))
        self.img_dark = ti.Vector.field(3, ti.f32, shape=(W, H))      # the static scene, all lookups occluded (SHADE_DARK)
        self.tiles = ScreenTiles(W, H, MAX_SLOTS)       # which tiles the moving cloth can change (render/tiles.py)
        self.todo = ti.field(ti.i32, shape=W * H)                       # pixels to re-shade (x·H + y)
        self.todo_n = ti.field(ti.i32, shape=())
        self.dirty = ti.Vector.field(4, ti.i32, shape=MAX_SLOTS + 1)   # [0] camera, [1 + s] shadow slot s
        self.trackf = ti.field(ti.i32, shape=MAX_SLOTS + 1)            # 1: grow dirty[k] per triangle
        self._mask1 = ti.field(ti.f32, shape=(1, 1))
        self._alive1 = ti.field(ti.i32, shape=(1, 1))
        self._own_mask = None
        self.lights = LightBuffer()
        self.shadow = ShadowMaps(16, 1)
        # this frame's camera and shading constants (_set_frame), read by the kernels: as kernel arguments the
        # 4×4 matrix, the depth row and shade's 25 values cost Python time at every launch that took them,
        # several times the launch itself
        self.cam_vp = ti.Matrix.field(4, 4, ti.f32, shape=())
        self.cam_drow = ti.Vector.field(4, ti.f32, shape=())
        self.cam_near = ti.field(ti.f32, shape=())
        self.shade_cst = ti.field(ti.f32, shape=N_CONSTANTS)
        self._init_constants()        # after the last field: fields declared between launches are allocated together
        self.geom = None
        self.cloth = None
        self._cam_key = None
        self._static_shadow_key = None
        self._cloth_bounds = None
        self._slot_lights = []
        self.set_material(plain_material())
        self._reset_dirty()

    # ------------------------------------------------------------------ scene binding
    def set_meshes(self, meshes, cloth: ClothFields | None = None, cloth_surface=None):
        """Static meshes (render.mesh.MeshData list) plus optionally a cloth (render.cloth_fields.ClothFields)."""
        shape = None
        if cloth is not None:
            shape = tuple(cloth.x.shape)
            cloth_surface = cloth_surface or M.Surface((0.8, 0.8, 0.8), 1.0, 1.0, 1.0, 32.0, textured=True,
                                                       masked=True, two_sided=True)
        self.cloth = cloth
        if self.geom is None or not self.geom.fits(meshes, shape):
            self.geom = GeometryBuffers(*GeometryBuffers.sizes(meshes, shape))
        self.geom.upload(meshes, shape, cloth_surface)
        self.aa.set_objects(([self.geom.n_cloth_tris] if cloth is not None else []) + [len(m.tris) for m in meshes])
        self._geom_version = getattr(self, "_geom_version", 0) + 1
        lo, hi = self.geom.bounds
        if cloth is not None:               # (its vertices reach the geometry buffers in every frame's _set_frame)
            x = cloth.x.to_numpy().reshape(-1, 3)
            c_lo, c_hi = x.min(0), x.max(0)
            ext = float(np.linalg.norm(c_hi - c_lo)) * 0.75 + 0.05   # room for the cloth to move
            static = [m.pos for m in meshes]
            s_lo = np.min([p.min(0) for p in static], 0) if static else c_lo
            s_hi = np.max([p.max(0) for p in static], 0) if static else c_hi
            lo = np.minimum(s_lo, c_lo - ext)
            hi = np.maximum(s_hi, c_hi + ext)
            # A huge ground plane would waste the shadow map: clip the shadowed region to near the action.
            span = max(np.max(c_hi - c_lo) * 3.0, 4.0)
            mid = (c_lo + c_hi) / 2
            lo[[0, 2]] = np.maximum(lo[[0, 2]], mid[[0, 2]] - span)
            hi[[0, 2]] = np.minimum(hi[[0, 2]], mid[[0, 2]] + span)
        self.shadow_bounds = (np.asarray(lo, float), np.asarray(hi, float))
        self._cam_key = None
        self._static_shadow_key = None
        self.shadow.key = None

    def set_cloth_mask(self, hole_mask):
        """A new hole-mask field for the bound cloth (or None: no alpha test), e.g. after holes are toggled."""
        self.cloth.hole_mask = hole_mask
        self._cam_key = None
        self._static_shadow_key = None
        self.shadow.key = None

    def set_shadow_bounds(self, lo, hi):
        """Region the directional shadow maps cover (default: the scene's bounds)."""
        self.shadow_bounds = (np.asarray(lo, float), np.asarray(hi, float))
        self.shadow.key = None

    def set_mask(self, mask):
        """Hole mask (H, W) image order, 1 = surface, for masked static meshes when no cloth mask is bound."""
        a = np.ascontiguousarray(np.asarray(mask, np.float32)[::-1].T)
        if self._own_mask is None or self._own_mask.shape != a.shape:
            self._own_mask = ti.field(ti.f32, shape=a.shape)
        self._own_mask.from_numpy(a)
        self._cam_key = None
        self.shadow.key = None

    def set_material(self, material: Material):
        """The cloth's material; its maps are uploaded when a frame first needs them (one upload, not one per
        material set before the first frame)."""
        self.material = material
        if not hasattr(self, "textures"):
            self.textures = PackedTextures()    # albedo, ambient, specular, normal in one field
        self._material_uploaded = False
        self._static_version = getattr(self, "_static_version", 0) + 1

    def _upload_material(self):
        m = self.material
        nm = m.normal if m.normal is not None else np.array([[[0.0, 0.0, 1.0]]], np.float32)
        self.textures.upload((m.albedo, m.ambient, m.specular, nm))
        self._material_uploaded = True

    def set_render_scale(self, scale):
        """Draw the next frames at scale × the settings' size (0 < scale <= 1; render.upscale.scaled_size) into
        the corner of the same fields; the camera keeps the settings' aspect ratio. Returns the size."""
        from .upscale import scaled_size

        st = self.settings
        w, h = scaled_size(st.width, st.height, min(float(scale), 1.0))
        self.size = (min(w, st.width), min(h, st.height))
        return self.size

    # ------------------------------------------------------------------ kernels
    # The shadow maps (slot, x, y) by columns, a thread each: a thread per texel of seven 4096² maps would be more
    # work groups than a Vulkan dispatch may have (65535 along x, lavapipe's and many devices' limit).
    @ti.kernel
    def _clear_depth(self, f: ti.template()):
        for s, x in ti.ndrange(f.shape[0], f.shape[1]):
            for y in range(f.shape[2]):
                f[s, x, y] = EMPTY_DEPTH

    @ti.kernel
    def _copy(self, dst: ti.template(), src: ti.template()):
        for s, x in ti.ndrange(dst.shape[0], dst.shape[1]):
            for y in range(dst.shape[2]):
                dst[s, x, y] = src[s, x, y]

    # One rasterizer kernel per target kind, for the static geometry (once per camera / light setup, into the
    # live buffer, then copied to the cache) and for the cloth (every frame): half the kernels to build at start.
    @ti.kernel
    def _raster_vis(self, geom: ti.template(), vis: ti.template(), mask: ti.template(), has_mask: ti.i32,
                    alive: ti.template(), ny: ti.i32, t0: ti.i32, t1: ti.i32, n_cloth: ti.i32, track: ti.i32, W: ti.i32,
                    H: ti.i32, clear: ti.i32, nv: ti.i32, sweep: ti.template()):
        """Triangles [t0, t1) into the visibility buffer (W × H drawn): sweep TARGET_VIS, the depth sweep, after
        clearing the buffer there if `clear` and projecting vertices [0, nv) (those the triangles use); sweep
        TARGET_VIS_ID, the id sweep of the same triangles (render/raster.py; its own kernel: SPIR-V code
        generation fails on the rasterizer twice in one kernel). The cloth's ids are the lowest, so where a
        cloth triangle lowered the depth of a pixel restored from the static cache, its id also beats the static
        one there. One launch per sweep: each costs Python time."""
        if ti.static(sweep == TARGET_VIS):
            for x in range(W * clear):      # columns in parallel, each a contiguous run (an ndrange with runtime
                for y in range(H):          # bounds divides per element: several times slower here)
                    vis.depth[x, y] = EMPTY_DEPTH
                    vis.id[x, y] = EMPTY_ID
            project_vertices(geom, self.cam_vp[None], self.cam_drow[None], nv, W, H)
        if ti.static(RasterConfig.loop_budget):          # a thread per triangle and band of columns
            nb = column_bands(W, H)
            ti.loop_config(block_dim=RasterConfig.block_dim or 128)     # (0: Taichi's default work group)
            for t, b in ti.ndrange((t0, t1), nb):
                raster_triangle(geom, t, n_cloth, self.cam_vp[None], self.cam_drow[None], self.cam_near[None], W, H,
                                alive, ny, mask, has_mask, vis, 0, sweep, self.dirty, 0, track, self.trackf, True,
                                b, nb)
        elif ti.static(RasterConfig.block_dim):
            ti.loop_config(block_dim=RasterConfig.block_dim)
            for t in range(t0, t1):
                raster_triangle(geom, t, n_cloth, self.cam_vp[None], self.cam_drow[None], self.cam_near[None], W, H,
                                alive, ny, mask, has_mask, vis, 0, sweep, self.dirty, 0, track, self.trackf, True, 0, 1)
        else:
            for t in range(t0, t1):
                raster_triangle(geom, t, n_cloth, self.cam_vp[None], self.cam_drow[None], self.cam_near[None], W, H,
                                alive, ny, mask, has_mask, vis, 0, sweep, self.dirty, 0, track, self.trackf, True, 0, 1)

    def _draw_vis(self, g, mask, has, alive, ny, t0, t1, track, W, H, clear, nv):
        """_raster_vis's two sweeps of triangles [t0, t1) (the id sweep tracks no dirty rectangle)."""
        self._raster_vis(g, self.vis, mask, has, alive, ny, t0, t1, g.n_cloth_tris, track, W, H, clear, nv, TARGET_VIS)
        self._raster_vis(g, self.vis, mask, has, alive, ny, t0, t1, g.n_cloth_tris, 0, W, H, 0, 0, TARGET_VIS_ID)

    @ti.kernel
    def _set_frame(self, a: ti.types.ndarray(dtype=ti.f32, ndim=1), x: ti.template(), nx: ti.i32, ny: ti.i32,
                   geom: ti.template()):
        """a = the view-projection matrix (16, row-major), the depth row (4), the near distance, then the
        shading constants (render.frame_constants.pack_constants); and the cloth's nx × ny vertices from its
        particle field x into geom (none: nx = 0). One launch: each costs Python time."""
        for i, j in ti.ndrange(nx, ny):
            M.cloth_vertex(x, i, j, nx, ny, geom.vpos, geom.vnrm, geom.vtan)
        self.cam_vp[None] = ti.Matrix([[a[4 * i + j] for j in ti.static(range(4))] for i in ti.static(range(4))])
        self.cam_drow[None] = ti.Vector([a[16 + i] for i in ti.static(range(4))])
        self.cam_near[None] = a[20]
        ti.loop_config(serialize=True)       # a few dozen numbers: no worker wake-up
        for i in range(N_CONSTANTS):
            self.shade_cst[i] = a[21 + i]

    @ti.kernel
    def _raster_shadow(self, geom: ti.template(), sm: ti.template(), n_slots: ti.i32, mask: ti.template(),
                       has_mask: ti.i32, alive: ti.template(), ny: ti.i32, t0: ti.i32, t1: ti.i32, n_cloth: ti.i32,
                       track: ti.i32):
        S = sm.size
        if ti.static(RasterConfig.loop_budget):          # a thread per triangle and band of columns
            nb = column_bands(S, S)
            ti.loop_config(block_dim=RasterConfig.block_dim or 128)
            for s, t, b in ti.ndrange(n_slots, (t0, t1), nb):
                raster_triangle(geom, t, n_cloth, sm.vp[s], sm.drow[s], sm.par[s][2], S, S, alive, ny, mask, has_mask,
                                sm.depth, s, TARGET_DEPTH, self.dirty, s + 1, track, self.trackf, False, b, nb)
        elif ti.static(RasterConfig.block_dim):
            ti.loop_config(block_dim=RasterConfig.block_dim)
            for s, t in ti.ndrange(n_slots, (t0, t1)):
                raster_triangle(geom, t, n_cloth, sm.vp[s], sm.drow[s], sm.par[s][2], S, S, alive, ny, mask, has_mask,
                                sm.depth, s, TARGET_DEPTH, self.dirty, s + 1, track, self.trackf, False, 0, 1)
        else:
            for s, t in ti.ndrange(n_slots, (t0, t1)):
                raster_triangle(geom, t, n_cloth, sm.vp[s], sm.drow[s], sm.par[s][2], S, S, alive, ny, mask, has_mask,
                                sm.depth, s, TARGET_DEPTH, self.dirty, s + 1, track, self.trackf, False, 0, 1)

    @ti.kernel
    def _restore(self, vis: ti.template(), vis_static: ti.template(), sm: ti.template(), n_slots: ti.i32,
                 vis_clean: ti.i32, geom: ti.template(), W: ti.i32, H: ti.i32, nv: ti.i32):
        """The fused clear: every buffer gets its cached static content back inside its dirty rectangle (the
        visibility buffer's only if not vis_clean: it was just drawn whole), then this frame's dirty rectangles
        from the nv cloth vertices (none: nv = 0). One launch: each costs Python time."""
        WF, HF = vis.depth.shape
        S = sm.size
        for s, c in ti.ndrange(n_slots + 1, ti.max(WF, S)):   # columns: the inner loop runs along y (contiguous)
            rect = self.dirty[s]
            if c >= rect[0] and c <= rect[2]:
                if s == 0:
                    if c < WF and vis_clean == 0:
                        for y in range(ti.max(rect[1], 0), ti.min(rect[3], HF - 1) + 1):
                            vis.depth[c, y], vis.id[c, y] = vis_static.depth[c, y], vis_static.id[c, y]
                elif c < S:
                    for y in range(ti.max(rect[1], 0), ti.min(rect[3], S - 1) + 1):
                        sm.depth[s - 1, c, y] = sm.static[s - 1, c, y]
        self._cloth_rects_body(geom, sm, n_slots, W, H, nv)

    @ti.kernel
    def _mark_changed(self, sm: ti.template(), n_slots: ti.i32):
        mark_changed(sm, self.dirty, n_slots)

    @ti.func
    def _cloth_rects_body(self, geom: ti.template(), sm: ti.template(), n_slots, W, H, nv):
        """Dirty rectangles of this frame: the pixel bounding box of all cloth vertices in the camera [0]
        and in every shadow map [1 + s] (a superset of the covered pixels), one pass per buffer over the
        vertices instead of four atomics per triangle. Where a vertex is in front of the near plane
        (e.g. a cube face of a point light) clipping breaks the vertex bound: trackf[k] = 1 makes the
        rasterizer grow that rectangle per triangle instead. No vertices (nv = 0): every rectangle empty."""
        S = sm.size
        ti.loop_config(serialize=True)        # one item per buffer (see _set_dirty)
        for s in range(n_slots + 1):
            M = self.cam_vp[None]
            dr = self.cam_drow[None]
            nr = self.cam_near[None]
            w, h = W, H
            if s > 0:
                M, dr, nr, w, h = sm.vp[s - 1], sm.drow[s - 1], sm.par[s - 1][2], S, S
            x0, y0, x1, y1 = BIG, BIG, -1, -1
            full = False
            for i in range(nv):
                p = ti.math.vec4(geom.vpos[i], 1.0)
                if dr.dot(p) < nr:
                    full = True
                else:
                    c = M @ p
                    sx = (c[0] / c[3] * 0.5 + 0.5) * w
                    sy = (c[1] / c[3] * 0.5 + 0.5) * h
                    x0 = ti.min(x0, ti.cast(ti.ceil(sx - 0.5), ti.i32))
                    x1 = ti.max(x1, ti.cast(ti.floor(sx - 0.5), ti.i32))
                    y0 = ti.min(y0, ti.cast(ti.ceil(sy - 0.5), ti.i32))
                    y1 = ti.max(y1, ti.cast(ti.floor(sy - 0.5), ti.i32))
            self.trackf[s] = 0
            if full:
                x0, y0, x1, y1 = BIG, BIG, -1, -1
                self.trackf[s] = 1
            self.dirty[s] = ti.Vector([x0, y0, x1, y1])

    # ------------------------------------------------------------------ frame
    def _reset_dirty(self):
        self._set_dirty(0, MAX_SLOTS + 1, 0)

    @ti.kernel
    def _set_dirty(self, s0: ti.i32, s1: ti.i32, full: ti.i32):
        """Dirty rectangles [s0, s1) (0: the camera, 1 + s: shadow slot s): the whole buffer, or empty.
        Serial: a parallel loop over a handful of items costs a wake-up of the worker threads, which on a
        loaded machine can take milliseconds, for microseconds of work."""
        ti.loop_config(serialize=True)
        for s in range(s0, s1):
            if full != 0:
                self.dirty[s] = ti.Vector([0, 0, BIG, BIG])
            else:
                self.dirty[s] = ti.Vector([BIG, BIG, -1, -1])

    @ti.kernel
    def _init_constants(self):
        self._mask1[0, 0] = 1.0
        self._alive1[0, 0] = 1

    def _bindings(self):
        cl = self.cloth
        if cl is not None:
            mask = cl.hole_mask
            has = mask is not None
            return (mask if has else self._mask1), int(has), cl.quad_alive, int(cl.x.shape[1])
        if self._own_mask is not None:
            return self._own_mask, 1, self._alive1, 2
        return self._mask1, 0, self._alive1, 2

    def _light_cameras(self, lt, lo, hi):
        """shadows.light_cameras, memoised on what the cameras depend on (the fit is numpy work every frame)."""
        k = (lt.kind, *(np.asarray(getattr(lt, a, 0.0), float).tobytes() for a in ("direction", "position", "outer_deg")),
             lo.tobytes(), hi.tobytes())
        memo = self.__dict__.setdefault("_light_cam_memo", {})
        if k not in memo:
            if len(memo) > 64:
                memo.clear()
            memo[k] = light_cameras(lt, lo, hi)
        return memo[k]

    def _setup_shadows(self, lights):
        """Assign shadow-map slots to lights; (re)allocate and re-render the static maps if needed."""
        st = self.settings
        slots, cams = [], []
        lo, hi = self.shadow_bounds
        for lt in lights:
            want = st.shadows and lt.shadows and lt.intensity > 0 and (lt.kind != TYPE_POINT or st.point_shadows)
            if want:
                cs = self._light_cameras(lt, lo, hi)
                if len(cams) + len(cs) > MAX_SLOTS:
                    want = False
            if want:
                slots.append(len(cams))
                cams += cs
            else:
                slots.append(-1)
        n = len(cams)
        if n and (self.shadow.size != st.shadow_size or self.shadow.n_slots < n):   # grow only
            self.shadow = ShadowMaps(st.shadow_size, max(n, self.min_shadow_slots))
        changed = self.shadow.set_cameras(cams) if n else False
        mask, has, alive, ny = self._bindings()
        key = (self.shadow.key, id(self.shadow), id(mask), self._geom_version)
        if n and (changed or key != self._static_shadow_key):
            g = self.geom
            self._clear_depth(self.shadow.depth)
            self._raster_shadow(g, self.shadow, n, mask, has, alive, ny, g.n_cloth_tris, g.n_tris, g.n_cloth_tris, 0)
            self._copy(self.shadow.static, self.shadow.depth)
            self._set_dirty(1, n + 1, 0)      # the maps equal their cache everywhere: nothing to restore
            self._static_shadow_key = key
            self._static_version += 1
            self._maps_fresh = True
        return slots, n, cams

    def render(self, camera, lights):
        """Render one frame of the bound scene seen by `camera`, lit by a LightRig (or a list of lights)."""
        if self.geom is None:
            raise RuntimeError("Renderer.render: call set_meshes() first")
        rig = lights if isinstance(lights, LightRig) else LightRig(list(lights))
        if not self._material_uploaded:
            self._upload_material()
        st = self.settings
        W, H = self.size
        aspect = st.width / st.height      # at any render scale the view of the settings' size
        slots, n_slots, cams = self._setup_shadows(rig.lights)   # (static triangles only: no cloth vertex yet)
        mask, has, alive, ny = self._bindings()
        vp = camera.view_proj(aspect).astype(np.float32)
        drow = camera.depth_row().astype(np.float32)
        r, u, f = camera.basis()
        th = np.tan(np.radians(getattr(camera, "fov_deg", 45.0)) / 2)
        m = self.material
        taps, rad = {1: (1, 0.0), 9: (9, 1.0), 16: (16, st.pcf_radius)}[st.pcf]
        out = OUTPUT_MODES[st.output]
        tx = self.textures
        dims = list(tx.dims)
        shadows_on = int(st.shadows and n_slots > 0)
        amb_sky = amb_ground = rig.ambient                 # eq. 2.10a; the thesis's constant when they are equal
        if st.ambient_model == "hemisphere" and rig.sky_ambient is not None:
            amb_sky, amb_ground = rig.sky_ambient, rig.ground_ambient
        args = (dims, camera.eye, r, u, f, th * aspect, th, amb_sky, rig.sky_zenith,
                rig.sky_horizon, (m.k_ambient, m.k_diffuse, m.k_specular, m.exponent), st.uv_scale,
                int(st.normal_map and m.normal is not None), shadows_on, rad,
                st.bias_const, st.bias_slope, st.sky_reflection, out, camera.far, W, H,
                amb_ground, st.translucency, st.bias_normal)
        # the frame's camera and shading constants reach the kernels through fields, set by one launch
        # no cloth: any 2-D vec3 field stands in for its particles, and nx = 0 reads none of it
        cx = self.cloth.x if self.cloth is not None else self.img_static
        nx, ny_c = cx.shape if self.cloth is not None else (0, 0)
        self._set_frame(np.concatenate([vp.ravel(), drow, [camera.near], pack_constants(args)]).astype(np.float32),
                        cx, nx, ny_c, self.geom)
        ckey = (camera.key(aspect), id(mask), id(self.geom), self._geom_version, self.size)
        g = self.geom
        # A camera that differs from the last frame's (an orbit, a fly): every triangle, static and cloth, goes into
        # `vis` in one pass and no static cache is kept (the next frame would move again). The first frame that
        # repeats the camera rasterizes the static scene into the cache and, from then on, only the cloth.
        moved = ckey != self._cam_key
        whole = moved or not self._vis_cached
        if whole:
            t0 = 0 if moved else g.n_cloth_tris
            self._draw_vis(g, mask, has, alive, ny, t0, g.n_tris, 0, W, H, 1, g.n_verts)
            if not moved:
                self.vis_static.copy_from(self.vis)
            if moved:                         # (a repeat frame's shading cache is not valid yet either way)
                self._static_version += 1
            self._cam_key, self._vis_cached = ckey, not moved
        # the caches back inside last frame's dirty rectangles (not the visibility buffer just drawn whole), and
        # this frame's rectangles around the cloth
        nv = g.cloth_shape[0] * g.cloth_shape[1] if self.cloth is not None else 0
        if moved and (n_slots == 0 or self._maps_fresh):
            # every buffer was just drawn whole (the first frame, a new light): nothing to restore, and the next
            # frame restores them whole once instead of this frame tracking rectangles (one kernel less to
            # compile before the first frame)
            self._set_dirty(0, n_slots + 1, 1)
        else:
            self._restore(self.vis, self.vis_static, self.shadow, n_slots, int(whole), g, W, H, nv)
        self._maps_fresh = False
        if self.cloth is not None:
            # the cloth's part of the frame: the cloth into every shadow map and into the visibility buffer
            # (already there on a moved frame), then the shadow-map tiles it changed
            sm = self.shadow
            nct = g.n_cloth_tris
            if n_slots:
                self._raster_shadow(g, sm, n_slots, mask, has, alive, ny, 0, nct, nct, 1)
            if not moved:
                self._draw_vis(g, mask, has, alive, ny, 0, nct, 1, W, H, 0, nv)
            if n_slots and not moved:
                # which map tiles the cloth changed: only SHADE_LIST reads them, and a moved frame is always
                # shaded in full (its camera key bumped the static version), so it skips the pass
                self._mark_changed(sm, n_slots)
        spot_vps = [None] * len(rig.lights)
        for k, lt in enumerate(rig.lights):
            if lt.kind == TYPE_SPOT and getattr(lt, "gobo", None) is not None:
                spot_vps[k] = light_cameras(lt, *self.shadow_bounds)[0].view_proj(1.0)
        # a light that is off (the moon by day) adds nothing: the shading kernel is compiled and run without it
        on = [k for k, lt in enumerate(rig.lights) if lt.intensity * float(np.sum(lt.color)) > 0]
        self.lights.upload([rig.lights[k] for k in on], [slots[k] for k in on], [spot_vps[k] for k in on],
                           self.shadow.n_slots)
        lk = light_kinds_code([rig.lights[k] for k in on])      # shade unrolls its light loop per kind
        # Static pixels are shaded once into img_static and copied while nothing they depend on changes
        # (SHADE_LIST re-shades only the cloth and the pixels its shadow can reach). A frame whose
        # arguments changed (a moving camera, the day-night cycle) is shaded directly (SHADE_FULL); the cache
        # is built on the first frame that repeats them.
        key = (np.asarray(args[0], np.float64).tobytes(), tuple(np.asarray(a, np.float64).tobytes() for a in args[1:]),
               self.lights._key, self._static_version, id(self.shadow), id(self.geom), id(self.textures.field),
               n_slots, tuple(slots), st.antialias != "off" and st.output == "color")
        mode = SHADE_LIST
        if key != self._shade_key:
            self._shade_key, self._cache_ok, mode = key, False, SHADE_FULL
        # texels: PCF reach + tap rounding + the normal offset + slack
        margin = rad + 2.5 + st.bias_normal
        aa = st.antialias != "off" and st.output == "color"
        target = self.shaded if aa else self.image      # the anti-aliasing filters shaded into image
        fields = (self.geom, self.lights, self.shadow, self.vis, target, tx.field)
        extra = (self.vis_static, self.img_static, self.fixed, self.tap_static, self.thr_static, self.img_dark,
                 self.todo, self.todo_n)
        same = tx.same_dims()
        cst = self.shade_cst
        if mode == SHADE_LIST and not self._cache_ok:
            shade(*fields, cst, *extra, SHADE_STATIC, same, lk, taps)
            if n_slots == 1 and taps == 1 and shadows_on:
                shade(*fields, cst, *extra, SHADE_DARK, same, lk, taps)
            build_light_boxes(self.tiles, self.shadow, self.vis_static, self.fixed, cst, n_slots)
            self.tiles.reset()
            self._cache_ok = True
        if mode == SHADE_LIST:
            select_tiles(self.tiles, self.shadow, self.dirty, n_slots, margin)
            classify(self.shadow, self.vis, self.vis_static, target, self.img_static, self.fixed, self.dirty,
                     self.tiles, self.todo, self.todo_n, cst, shadows_on, n_slots, margin, self.tap_static,
                     self.thr_static, self.img_dark, taps)
        shade(*fields, cst, *extra, mode, same, lk, taps)
        if aa:
            # a full frame (or the first after a frame without the filter) filters the whole image; an
            # incremental one the tiles classify looked at and their neighbours (render/antialias.py)
            full = mode != SHADE_LIST or self._aa_full
            self._aa_stamp = (getattr(self, "_aa_stamp", 0) + 1) % (1 << 30)
            self.aa.apply(self.shaded, self.image, self.vis, self.geom, cst, mask, bool(has), self.tiles.list,
                          self.tiles.n, int(full), self._aa_stamp)
        self._aa_full = not aa
        return self.image

    def invalidate_cache(self):
        """Forget every cache (static visibility buffer and shadow maps, static shading): the next frame
        is rasterized and shaded in full (e.g. after writing to the static meshes' fields directly)."""
        self._shade_key, self._cache_ok = None, False
        self._cam_key = self._static_shadow_key = None

    # ------------------------------------------------------------------ output
    def pixels(self):
        """The image as a (h, w, 3) float array in image order (row 0 = top), (w, h) = self.size."""
        w, h = self.size
        return self.image.to_numpy()[:w, :h].transpose(1, 0, 2)[::-1]

    def save_png(self, path):
        """8-bit PNG (linear values clipped to [0, 1]), written plainly to `path` (its folder must exist).
        A library write kept minimal: the app hands it a temporary and renames it (app/offscreen/atomic.py)."""
        from PIL import Image

        path = Path(path)
        a = np.clip(self.pixels() * 255.0 + 0.5, 0, 255).astype(np.uint8)
        Image.fromarray(a).save(path, format="PNG")
        return path
