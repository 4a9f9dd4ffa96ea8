"""Shadow mapping (docs/theory.md "Shadow mapping and PCF", fig. 2.11–2.12) with percentage-closer filtering.

- One depth map ("slot") per shadow-casting light: orthographic for directional lights (fitted tightly
  to the scene's bounds), perspective for spot lights (covering the outer cone), and a cube map of six
  perspective faces for point lights (the face is picked per pixel by the major axis of p − light).
- Depth is linear light-space depth in metres (render/raster.py), so the bias is in metres:
  slope-scaled, bias = texel · (bias_const + bias_slope · (1 + r) · tan θ), θ = angle(N, L), r = PCF
  radius in texels (the taps reach r texels away, where a sloped receiver is r·texel·tan θ deeper),
  plus a half-texel normal offset of the receiver. Self-shadowing of the cloth comes for free: the
  cloth is in the maps like everything else (with its holes alpha-tested).
- PCF: 1 tap, 3×3 = 9 taps (texel offsets −1, 0, 1), or a 16-tap Poisson disc of radius `pcf_radius`.
- Maps are only re-rendered when needed: the static geometry's depth is cached per light setup, each
  frame only the cloth is rasterized on top (after the cloth's last dirty rectangle is restored).
"""
import numpy as np
import taichi as ti

from .camera import OrthoCamera, cube_face_cameras, spot_camera
from .lights import TYPE_DIRECTIONAL, TYPE_POINT, TYPE_SPOT

POISSON16 = np.array([
    (-0.94201624, -0.39906216), (0.94558609, -0.76890725), (-0.09418410, -0.92938870), (0.34495938, 0.29387760),
    (-0.91588581, 0.45771432), (-0.81544232, -0.87912464), (-0.38277543, 0.27676845), (0.97484398, 0.75648379),
    (0.44323325, -0.97511554), (0.53742981, -0.47373420), (-0.26496911, -0.41893023), (0.79197514, 0.19090188),
    (-0.24188840, 0.99706507), (-0.81409955, 0.91437590), (0.19984126, 0.78641367), (0.14383161, -0.14100790)],
    np.float32)


CHANGE_TILE = 8


def pcf_offsets():
    """Tap offsets in texels: [0] = 1 tap, [1:10] = 3×3, [10:26] = unit Poisson disc (× radius).
    Each kernel starts with four taps spanning it (when they agree they decide, shadows.shadow_visibility)."""
    g = [(-1, -1), (1, -1), (-1, 1), (1, 1), (0, -1), (-1, 0), (0, 0), (1, 0), (0, 1)]
    far = np.argsort([np.arctan2(p[1], p[0]) for p in POISSON16])          # by angle ...
    radial = np.linalg.norm(POISSON16, axis=1)
    outer = [i for i in far if radial[i] > 0.8]
    first = [outer[int(k * len(outer) / 4)] for k in range(4)]          # ... four spread outer taps first
    rest = [i for i in range(16) if i not in first]
    return np.concatenate([np.zeros((1, 2), np.float32), np.array(g, np.float32), POISSON16[first + rest]])


def light_cameras(light, lo, hi):
    """The light-space cameras of one light (list; empty if it casts no shadow)."""
    if light.kind == TYPE_DIRECTIONAL:
        return [OrthoCamera.fit(light.direction, lo, hi)]
    far = float(np.linalg.norm(np.asarray(hi) - np.asarray(lo)) * 2 + 10)
    if light.kind == TYPE_SPOT:
        return [spot_camera(light.position, light.direction, light.outer_deg, 0.05, far)]
    if light.kind == TYPE_POINT:
        return cube_face_cameras(light.position, 0.05, far)
    return []


@ti.data_oriented
class ShadowMaps:
    """The shadow maps of all shadow-casting lights: n_slots depth maps of size × size texels (module doc),
    with the static geometry's depth cached apart from the cloth's."""

    def __init__(self, size, n_slots):
        self.size = size
        self.n_slots = max(n_slots, 1)
        shape = (self.n_slots, size, size)
        self.depth = ti.field(ti.i32, shape=shape)          # what the shading pass reads
        self.static = ti.field(ti.i32, shape=shape)         # cached depth of the static geometry
        self.nt = -(-size // CHANGE_TILE)
        # 1: some texel of this 8×8 tile differs from the static map (valid inside the slot's dirty rectangle)
        self.changed = ti.field(ti.u8, shape=(self.n_slots, self.nt, self.nt))
        self.vp = ti.Matrix.field(4, 4, ti.f32, shape=self.n_slots)
        self.drow = ti.Vector.field(4, ti.f32, shape=self.n_slots)
        self.par = ti.Vector.field(4, ti.f32, shape=self.n_slots)   # ortho?, texel size (ortho) or per metre, near, -
        self.offsets = ti.Vector.field(2, ti.f32, shape=26)
        self._offsets = pcf_offsets()
        self.cameras = []
        self.key = None

    def set_cameras(self, cameras):
        """Upload the light cameras of all slots; returns True if they changed (maps must be re-rendered)."""
        key = tuple(c.key() for c in cameras)
        if key == self.key:
            return False
        self.key, self.cameras = key, list(cameras)
        n = self.n_slots
        vp = np.tile(np.eye(4, dtype=np.float32), (n, 1, 1))
        dr = np.zeros((n, 4), np.float32)
        par = np.zeros((n, 4), np.float32)
        for s, c in enumerate(cameras):
            vp[s] = c.view_proj(1.0)
            dr[s] = c.depth_row()
            if c.orthographic:
                par[s] = (1.0, 2 * max(c.half_width, c.half_height) / self.size, c.near, 0)
            else:
                par[s] = (0.0, 2 * np.tan(np.radians(c.fov_deg) / 2) / self.size, c.near, 0)
        self._upload(vp, dr, par, self._offsets)      # one kernel, not a from_numpy per field
        return True

    @ti.kernel
    def _upload(self, vp: ti.types.ndarray(dtype=ti.math.mat4, ndim=1), dr: ti.types.ndarray(dtype=ti.math.vec4, ndim=1),
                par: ti.types.ndarray(dtype=ti.math.vec4, ndim=1), offsets: ti.types.ndarray(dtype=ti.math.vec2, ndim=1)):
        for s in self.vp:
            self.vp[s], self.drow[s], self.par[s] = vp[s], dr[s], par[s]
        for k in self.offsets:
            self.offsets[k] = offsets[k]


@ti.func
def shadow_visibility(sm: ti.template(), slot, p, ng, cos_nl, n_taps: ti.template(), radius, bias_c, bias_s, bias_n,
                      use_static):
    """Fraction of PCF taps that see the light at world point p (1 = lit). ng: geometric normal facing
    the light side, cos_nl: N·L of the geometric normal. use_static: read the cached static-only maps.
    n_taps (compile-time): 1, 9 or 16 (`pcf_offsets`). Also returns the texel of the last tap read (iu·S + iv,
    or −1 if p is outside the map) and the depth it was compared with (d − bias): with one tap, that pair
    decides the result (classify re-tests it per frame).
    Written without branches (selects, clamped indices, every tap read) so that the shading loop around it
    vectorizes: a p outside the map reads a clamped texel and discards it."""
    S = sm.size
    par = sm.par[slot]
    dr = sm.drow[slot]
    d_lin = dr.dot(ti.math.vec4(p, 1.0))
    texel = ti.select(par[0] > 0.5, par[1], par[1] * ti.max(d_lin, 1e-4))
    q = p + ng * (bias_n * texel)                              # normal offset
    c = sm.vp[slot] @ ti.math.vec4(q, 1.0)
    cw = ti.select(c[3] > 1e-6, c[3], 1.0)
    u = (c[0] / cw * 0.5 + 0.5) * S - 0.5
    v = (c[1] / cw * 0.5 + 0.5) * S - 0.5
    inside = (c[3] > 1e-6) & (u >= -0.5) & (u <= S - 0.5) & (v >= -0.5) & (v <= S - 0.5)
    d = dr.dot(ti.math.vec4(q, 1.0))
    cn = ti.math.clamp(cos_nl, 0.05, 1.0)
    tan_t = ti.min(ti.sqrt(1.0 - cn * cn) / cn, 10.0)
    bias = texel * (bias_c + bias_s * (1.0 + radius) * tan_t)
    thr = d - bias
    # The taps are ordered so that the first four span the kernel (corners / spread Poisson taps): if they
    # agree, the pixel is fully lit or fully shadowed and the first four decide (the rest count for nothing).
    tap0 = {1: 0, 9: 1, 16: 10}[n_taps]
    lit, lit4, tap, tap4 = 0.0, 0.0, 0, 0
    for k in ti.static(range(n_taps)):
        o = sm.offsets[tap0 + k] * (radius if ti.static(n_taps == 16) else 1.0)
        iu = ti.math.clamp(ti.cast(ti.round(u + o[0]), ti.i32), 0, S - 1)
        iv = ti.math.clamp(ti.cast(ti.round(v + o[1]), ti.i32), 0, S - 1)
        di = ti.select(use_static, sm.static[slot, iu, iv], sm.depth[slot, iu, iv])
        lit += ti.select(thr <= ti.bit_cast(di, ti.f32), 1.0, 0.0)
        tap = iu * S + iv
        if ti.static(k == 3):
            lit4, tap4 = lit, tap
    vis = lit / n_taps
    if ti.static(n_taps > 4):
        early = (lit4 == 0.0) | (lit4 == 4.0)
        vis = ti.select(early, lit4 / 4.0, vis)
        tap = ti.select(early, tap4, tap)
    return ti.select(inside, vis, 1.0), ti.select(inside, tap, -1), ti.select(inside, thr, 0.0)


@ti.func
def cube_face(dv):
    """Cube face index (+x −x +y −y +z −z) of direction dv = p − light position."""
    ax, ay, az = ti.abs(dv[0]), ti.abs(dv[1]), ti.abs(dv[2])
    fy = ti.select(dv[1] > 0, 2, 3)
    fz = ti.select(dv[2] > 0, 4, 5)
    return ti.select((ax >= ay) & (ax >= az), ti.select(dv[0] > 0, 0, 1), ti.select(ay >= az, fy, fz))


@ti.func
def mark_changed(sm: ti.template(), dirty: ti.template(), n_slots):
    """Which 8×8 texel tiles of each slot's dirty rectangle dirty[1 + s] the cloth actually changed
    (depth below the static map's): shading.shadow_touched asks these instead of the whole rectangle.
    Outside the rectangle the maps equal the static ones by construction (renderer._restore)."""
    S = sm.size
    T = CHANGE_TILE
    for s, tx in ti.ndrange(n_slots, sm.nt):
        r = dirty[s + 1]
        if r[0] <= r[2] and r[1] <= r[3] and tx * T <= r[2] and tx * T + T - 1 >= r[0]:
            for ty in range(ti.max(r[1], 0) // T, ti.min(r[3], S - 1) // T + 1):
                ch = 0
                for i, j in ti.ndrange(T, T):
                    x, y = tx * T + i, ty * T + j
                    if x < S and y < S:
                        if sm.depth[s, x, y] != sm.static[s, x, y]:
                            ch = 1
                sm.changed[s, tx, ty] = ti.cast(ch, ti.u8)
