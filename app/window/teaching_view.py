"""Teaching views drawn over the rendered image: the cloth's particles, its links coloured by kind, a heat map of
each stretch link's stretch, an arrow for the wind (eq. 3.5), and the first light's shadow map as an inset (depth
seen from the light, near dark, far light; section 2.7). (The renderer's own buffers, normal, uv and depth, are
views too: `RENDERER_VIEWS`, which the renderer draws instead of the colour.)

The rendered frame is copied, dimmed, into this view's own image (the renderer's image, which its incremental
frames reuse, is never touched), then the marks are drawn in kernels: one thread per particle or per link, each
walking its segment's pixels. Where marks overlap, the one with the highest code wins (`ti.atomic_max`), so the
picture does not depend on the order the threads run in. Link kinds follow sim/cloth.py's directions: 0-1
stretch, 2-3 shear, 4-5 bend, 6-7 the extra ring.
"""
import numpy as np
import taichi as ti

OVERLAYS = ("particles", "links", "stretch", "shadow map")
INSET = 0.45                # the shadow map inset's side as a fraction of the image height (top right)
RENDERER_VIEWS = ("normal", "uv", "depth")          # render.settings output modes
VIEWS = ("off",) + OVERLAYS + RENDERER_VIEWS
HEAT_FULL = 0.05            # stretch (l / l0 - 1) drawn fully red in the stretch view
DIM = 0.55                  # the rendered frame under the marks
MAX_SAMPLES = 4096          # pixels walked along one segment at most

# code = (layer << 24) | value; the layers, lowest first
_LINK, _PARTICLE, _ARROW = 1, 2, 3
# link colours by direction d: stretch blue, shear green, bend orange, ring magenta; drawn on top in that order
KIND_RGB = np.array([[0.25, 0.55, 1.0], [0.25, 0.55, 1.0], [0.3, 0.95, 0.35], [0.3, 0.95, 0.35],
                     [1.0, 0.62, 0.15], [1.0, 0.62, 0.15], [0.95, 0.35, 0.95], [0.95, 0.35, 0.95]], np.float32)
KIND_RANK = (7, 6, 5, 4, 3, 2, 1, 0)        # d -> priority where links cross (stretch on top)


@ti.func
def _to_pixel(vp, p, w, h):
    q = vp @ ti.Vector([p[0], p[1], p[2], 1.0])
    ok = q[3] > 1e-6
    x, y = 0.0, 0.0
    if ok:
        x = (q[0] / q[3] + 1.0) * 0.5 * w
        y = (q[1] / q[3] + 1.0) * 0.5 * h
    return ok, x, y


@ti.func
def _segment(key, vp, a, b, w: ti.i32, h: ti.i32, code: ti.i32, radius: ti.i32):
    oka, ax, ay = _to_pixel(vp, a, w, h)
    okb, bx, by = _to_pixel(vp, b, w, h)
    if oka and okb:
        n = ti.min(ti.cast(ti.max(ti.abs(bx - ax), ti.abs(by - ay)), ti.i32) + 1, MAX_SAMPLES)
        for s in range(n + 1):
            t = s / ti.max(n, 1)
            cx = ti.cast(ti.floor(ax + (bx - ax) * t), ti.i32)
            cy = ti.cast(ti.floor(ay + (by - ay) * t), ti.i32)
            for ox, oy in ti.ndrange((-radius, radius + 1), (-radius, radius + 1)):
                px, py = cx + ox, cy + oy
                if 0 <= px < w and 0 <= py < h:
                    ti.atomic_max(key[px, py], code)


@ti.data_oriented
class TeachingView:
    def __init__(self, width, height):
        self.image = ti.Vector.field(3, ti.f32, shape=(width, height))
        self.key = ti.field(ti.i32, shape=(width, height))
        self.vp = ti.Matrix.field(4, 4, ti.f32, shape=())
        self.arrow = ti.Vector.field(3, ti.f32, shape=6)       # 3 segments: shaft and two barbs
        self.kind_rgb = ti.Vector.field(3, ti.f32, shape=8)
        self.kind_rgb.from_numpy(KIND_RGB)
        self.kind_rank = ti.field(ti.i32, shape=8)
        self.kind_rank.from_numpy(np.array(KIND_RANK, np.int32))

    def draw(self, view, src, cloth, camera, size, wind=None, shadow_depth=None):
        """The view `view` (OVERLAYS) of the rendered `src` field, in its corner `size` = (w, h); wind = (strength,
        direction) draws the arrow; shadow_depth: the first shadow map's depths (S, S) for the shadow map view.
        -> this view's image field (same shape as src)."""
        w, h = int(size[0]), int(size[1])
        self.vp[None] = camera.view_proj(w / h).astype(np.float32)
        radius = 1 if h >= 480 else 0           # 3-pixel lines and dots from 480 rows up, single pixels below
        self._clear(src, w, h, 1.0 if view == "shadow map" else DIM)
        if view == "shadow map":
            if shadow_depth is not None:
                self._inset(shadow_inset(shadow_depth, max(8, int(INSET * h))), w, h)
            return self.image
        c = cloth
        ndir = 8 if c.extra_ring else 6
        if view == "links":
            self._links(c.x, c.rest, c.link_on, c.dirs, ndir, w, h, radius, 0)
        elif view == "stretch":
            self._links(c.x, c.rest, c.link_on, c.dirs, 2, w, h, radius, 1)
        elif view == "particles":
            self._particles(c.x, c.active, w, h, radius)
        strength = 0.0 if wind is None else float(wind[0])
        if strength > 0:
            self._arrow_points(c, wind)
            self._arrow(w, h, radius + 1)
        self._resolve(w, h)
        return self.image

    def _arrow_points(self, c, wind):
        x = c.x.to_numpy().reshape(-1, 3)
        x = x[np.isfinite(x).all(1)]
        centre = x.mean(0) if len(x) else np.zeros(3)
        d = np.asarray(wind[1], float)
        d = d / max(np.linalg.norm(d), 1e-9)
        length = min(1.0, 0.3 + 0.03 * float(wind[0]))
        tip = centre + d * length
        side = np.cross(d, [0.0, 1.0, 0.0])
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1.0, 0.0, 0.0])
        barbs = [tip - 0.25 * length * (d - 0.5 * s) for s in (side, -side)]
        pts = [centre - d * 0.0, tip, tip, barbs[0], tip, barbs[1]]
        self.arrow.from_numpy(np.array(pts, np.float32))

    @ti.kernel
    def _clear(self, src: ti.template(), w: ti.i32, h: ti.i32, dim: ti.f32):
        for x, y in ti.ndrange(w, h):
            self.image[x, y] = src[x, y] * dim
            self.key[x, y] = -1

    @ti.kernel
    def _inset(self, grey: ti.types.ndarray(dtype=ti.f32, ndim=2), w: ti.i32, h: ti.i32):
        s = grey.shape[0]
        for a, b in ti.ndrange(s, s):
            x, y = w - s + a, h - s + b
            if 0 <= x < w and 0 <= y < h:
                g = grey[a, b]
                self.image[x, y] = ti.Vector([g, g, g])
                if a == 0 or b == 0:
                    self.image[x, y] = ti.Vector([1.0, 1.0, 1.0])      # its frame

    @ti.kernel
    def _links(self, xs: ti.template(), rest: ti.template(), on: ti.template(), dirs: ti.template(), ndir: ti.i32,
               w: ti.i32, h: ti.i32, radius: ti.i32, heat: ti.i32):
        nx, ny = xs.shape[0], xs.shape[1]
        for d, i, j in ti.ndrange(ndir, nx, ny):
            o = dirs[d]
            ii, jj = i + o[0], j + o[1]
            if on[d, i, j] == 1 and 0 <= ii < nx and 0 <= jj < ny and rest[d, i, j] > 0.0:
                a, b = xs[i, j], xs[ii, jj]
                value = self.kind_rank[d] * 8 + d
                if heat == 1:
                    s = ti.abs((b - a).norm() / rest[d, i, j] - 1.0)
                    value = ti.cast(ti.min(s / HEAT_FULL, 1.0) * 4095.0, ti.i32) * 8 + d
                _segment(self.key, self.vp[None], a, b, w, h, (_LINK << 24) | (heat << 23) | value, radius)

    @ti.kernel
    def _particles(self, xs: ti.template(), active: ti.template(), w: ti.i32, h: ti.i32, radius: ti.i32):
        for i, j in xs:
            if active[i, j] == 1:
                p = xs[i, j]
                _segment(self.key, self.vp[None], p, p, w, h, _PARTICLE << 24, radius)

    @ti.kernel
    def _arrow(self, w: ti.i32, h: ti.i32, radius: ti.i32):
        for s in range(3):
            _segment(self.key, self.vp[None], self.arrow[2 * s], self.arrow[2 * s + 1], w, h, _ARROW << 24, radius)

    @ti.kernel
    def _resolve(self, w: ti.i32, h: ti.i32):
        for x, y in ti.ndrange(w, h):
            k = self.key[x, y]
            if k >= 0:
                layer = k >> 24
                rgb = ti.Vector([1.0, 1.0, 1.0])                      # particles: white
                if layer == _ARROW:
                    rgb = ti.Vector([0.2, 1.0, 1.0])                  # the wind: cyan
                elif layer == _LINK:
                    if (k >> 23) & 1 == 1:                            # stretch heat: blue 0 -> green -> red HEAT_FULL
                        t = ((k & 0x7FFFFF) >> 3) / 4095.0
                        rgb = ti.Vector([ti.min(1.0, 2.0 * t), 1.0 - ti.abs(2.0 * t - 1.0), ti.max(0.0, 1.0 - 2.0 * t)])
                    else:
                        rgb = self.kind_rgb[k & 7]
                self.image[x, y] = rgb


def shadow_inset(depth, s):
    """An (S, S) shadow map's light-space depths -> an (s, s) grey image [u, v] (nearest texel): the covered depths
    stretched to 0.1 (near) .. 0.9 (far), texels nothing covers white."""
    d = np.asarray(depth, np.float32)
    idx = np.minimum((np.arange(s) + 0.5) * d.shape[0] / s, d.shape[0] - 1).astype(int)
    d = d[np.ix_(idx, idx)]
    hit = np.isfinite(d) & (np.abs(d) < 1e20)
    out = np.ones((s, s), np.float32)
    if hit.any():
        lo, hi = float(d[hit].min()), float(d[hit].max())
        out[hit] = 0.1 + 0.8 * (d[hit] - lo) / max(hi - lo, 1e-9)
    return np.ascontiguousarray(out)


def image_rgb8(field, size):
    """A view's image field as (h, w, 3) uint8 in image order (row 0 = top), quantised as the renderer's PNGs."""
    w, h = size
    a = field.to_numpy()[:w, :h].transpose(1, 0, 2)[::-1]
    return np.clip(a * 255.0 + 0.5, 0, 255).astype(np.uint8)
