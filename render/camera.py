"""Cameras: perspective look-at (the view and spot lights) and orthographic (the sun's shadow pass).

Conventions, once for the whole renderer:
- World space is right-handed, y up (docs/ARCHITECTURE.md). Column vectors: p_clip = P @ V @ p_world.
- View space: the camera looks down −z, +x right, +y up (OpenGL style).
- Clip space → NDC: x, y ∈ [−1, 1]; z_ndc ∈ [0, 1] (near → 0, far → 1, D3D style depth range).
- Pixels: (px, py) with px to the right and py **up**, pixel centres at (px + 0.5, py + 0.5);
  screen x = (ndc_x + 1)/2 · W. Render images are fields indexed [px, py] (y up, as GGUI wants).
- `depth_row` is the row r with r · (p, 1) = linear view depth (distance along the view axis). The
  rasterizer stores this linear depth (perspective-correctly interpolated) in its buffers, so
  shadow-map biases are in metres for both projections.
"""
from dataclasses import dataclass

import numpy as np


def _normalize(v):
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if n == 0:
        raise ValueError("zero-length vector")
    return v / n


def look_at(eye, target, up=(0.0, 1.0, 0.0)):
    """World → view matrix (4×4) for a camera at eye looking at target."""
    eye = np.asarray(eye, dtype=np.float64)
    f = _normalize(np.asarray(target, dtype=np.float64) - eye)
    up = np.asarray(up, dtype=np.float64)
    if abs(np.dot(_normalize(up), f)) > 0.999:  # looking along up: pick another up vector
        up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    r = _normalize(np.cross(f, up))
    u = np.cross(r, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = r, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_deg, aspect, near, far):
    """View → clip, vertical field of view, z_ndc ∈ [0, 1], w = −z_view."""
    t = 1.0 / np.tan(np.radians(fov_y_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0] = t / aspect
    m[1, 1] = t
    m[2, 2] = -far / (far - near)
    m[2, 3] = -far * near / (far - near)
    m[3, 2] = -1.0
    return m


def orthographic(half_w, half_h, near, far):
    """View → clip of a box of half extents half_w × half_h (metres) from near to far: z_ndc ∈ [0, 1] (4×4)."""
    m = np.eye(4)
    m[0, 0] = 1.0 / half_w
    m[1, 1] = 1.0 / half_h
    m[2, 2] = -1.0 / (far - near)
    m[2, 3] = -near / (far - near)
    return m


class _LookAt:
    """What every look-at camera shares: the view matrix and its world-space basis (fields eye, target, up)."""

    def view(self):
        # Memoised on the values of (eye, target, up): the renderer asks for it several times a frame.
        k = (tuple(np.asarray(self.eye, float).ravel()), tuple(np.asarray(self.target, float).ravel()),
             tuple(np.asarray(self.up, float).ravel()))
        c = self.__dict__.get("_view_memo")
        if c is None or c[0] != k:
            c = (k, look_at(self.eye, self.target, self.up))
            self.__dict__["_view_memo"] = c
        return c[1].copy()

    def depth_row(self):
        """Row r with r·(p,1) = linear depth in front of the camera."""
        return -self.view()[2]

    def basis(self):
        """(right, up, forward) unit vectors in world space."""
        v = self.view()
        return v[0, :3], v[1, :3], -v[2, :3]


@dataclass
class Camera(_LookAt):
    """Perspective look-at camera: from eye (x, y, z) towards target, up the world direction that is up on
    screen, fov_deg the vertical field of view in degrees, near and far the clip distances in metres."""
    eye: tuple = (0.0, 1.5, 3.0)
    target: tuple = (0.0, 0.5, 0.0)
    up: tuple = (0.0, 1.0, 0.0)
    fov_deg: float = 45.0
    near: float = 0.05
    far: float = 200.0

    orthographic = False

    def proj(self, aspect):
        """View → clip for an image of this aspect (width / height): 4×4 numpy."""
        return perspective(self.fov_deg, aspect, self.near, self.far)

    def view_proj(self, aspect):
        """World → clip (proj @ view) for this aspect: 4×4 numpy."""
        return self.proj(aspect) @ self.view()

    def key(self, aspect=1.0):
        """Hashable state, used by the renderer to know when cached passes are stale."""
        return ("persp", tuple(np.round(self.view_proj(aspect).ravel(), 9)))

    def ray(self, px, py, width, height):
        """(origin, unit direction) of the ray through the centre of pixel (px, py) of a width x height image:
        px counts columns from the left, py rows from the top (the API's one pixel convention, docs/api.md)."""
        r, u, f = self.basis()
        t = np.tan(np.radians(self.fov_deg) / 2)
        sx = (2.0 * (px + 0.5) / width - 1.0) * t * width / height
        sy = (1.0 - 2.0 * (py + 0.5) / height) * t
        d = f + sx * r + sy * u
        return np.asarray(self.eye, dtype=np.float64), d / np.linalg.norm(d)


@dataclass
class OrthoCamera(_LookAt):
    """Orthographic camera (the sun's and moon's shadow pass): from eye towards target, up as Camera's;
    half_width and half_height the half extents of the view in metres, near and far the clip distances."""
    eye: tuple = (0.0, 10.0, 0.0)
    target: tuple = (0.0, 0.0, 0.0)
    up: tuple = (0.0, 1.0, 0.0)
    half_width: float = 5.0
    half_height: float = 5.0
    near: float = 0.0
    far: float = 20.0

    orthographic = True

    def proj(self, aspect=None):
        """View → clip (aspect is ignored: the extents are fixed): 4×4 numpy."""
        return orthographic(self.half_width, self.half_height, self.near, self.far)

    def view_proj(self, aspect=None):
        """World → clip (proj @ view): 4×4 numpy."""
        return self.proj() @ self.view()

    def key(self, aspect=1.0):
        """Hashable state, used by the renderer to know when cached passes are stale."""
        return ("ortho", tuple(np.round(self.view_proj().ravel(), 9)))

    def ray(self, px, py, width, height):
        """(origin, direction) of the ray through pixel (px, py), py from the top, as Camera.ray."""
        r, u, f = self.basis()
        sx = (2.0 * (px + 0.5) / width - 1.0) * self.half_width
        sy = (1.0 - 2.0 * (py + 0.5) / height) * self.half_height
        return np.asarray(self.eye, dtype=np.float64) + sx * r + sy * u, f

    @staticmethod
    def fit(direction, lo, hi, margin=0.02):
        """Tight ortho camera looking along `direction` that sees the whole box [lo, hi]."""
        d = _normalize(direction)
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        c = (lo + hi) / 2
        radius = max(np.linalg.norm(hi - lo) / 2, 1e-3)
        eye = c - d * (radius + 1.0)
        # Up along a scene axis so the square map is aligned with the (usually axis-aligned) scene.
        up = (0.0, 1.0, 0.0) if abs(d[1]) < 0.5 else (0.0, 0.0, -1.0)
        v = look_at(eye, c, up)
        corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        pv = corners @ v.T
        x0, x1 = pv[:, 0].min(), pv[:, 0].max()
        y0, y1 = pv[:, 1].min(), pv[:, 1].max()
        # Recentre the eye on the box's footprint so the frustum is as tight as possible.
        r, u = v[0, :3], v[1, :3]
        eye = eye + r * (x0 + x1) / 2 + u * (y0 + y1) / 2
        hw = max((x1 - x0) / 2, 1e-3) * (1 + margin)
        hh = max((y1 - y0) / 2, 1e-3) * (1 + margin)
        depths = -pv[:, 2]
        return OrthoCamera(tuple(eye), tuple(eye + d), up, hw, hh,
                           max(depths.min() - 0.1, 0.0), depths.max() + 0.1)


def spot_camera(position, direction, outer_deg, near=0.05, far=100.0):
    """Perspective light camera of a spot light (square, covering the outer cone)."""
    p = np.asarray(position, float)
    d = _normalize(direction)
    up = (0.0, 1.0, 0.0) if abs(d[1]) < 0.99 else (0.0, 0.0, 1.0)
    fov = min(2 * outer_deg * 1.05 + 2.0, 170.0)
    return Camera(tuple(p), tuple(p + d), up, fov, near, far)


# Cube-map faces for point-light shadows: (direction, up), the usual GL order +x −x +y −y +z −z.
CUBE_FACES = [((1, 0, 0), (0, -1, 0)), ((-1, 0, 0), (0, -1, 0)), ((0, 1, 0), (0, 0, 1)),
              ((0, -1, 0), (0, 0, -1)), ((0, 0, 1), (0, -1, 0)), ((0, 0, -1), (0, -1, 0))]


def cube_face_cameras(position, near=0.05, far=100.0, fov_deg=92.0):
    """Six 90°(+ a little, so PCF taps at a face edge stay inside) cameras around a point light."""
    p = np.asarray(position, float)
    return [Camera(tuple(p), tuple(p + np.asarray(d, float)), up, fov_deg, near, far) for d, up in CUBE_FACES]
