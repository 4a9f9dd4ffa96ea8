"""Interactive camera: orbit around the target, fly with WASD/QE, reset; never under the ground.

As in the thesis the eye's height follows the terrain: flying keeps the height *above the ground*
(so walking over a hill lifts the camera), and no move can put the eye below ground + clearance.
"""
import math

import numpy as np

CLEARANCE = 0.15   # metres between the eye and the ground/terrain under it


def ground_height_fn(colliders):
    """Height of the ground under (x, z) in world space, from the Plane / Terrain colliders (None = no ground)."""
    planes = [c for c in colliders if type(c).__name__ == "Plane"]
    terrains = [c for c in colliders if type(c).__name__ == "Terrain"]

    def height(x, z):
        h = -math.inf
        for p in planes:
            h = max(h, float(p.y))
        for t in terrains:
            try:
                v = float(t.height_at(x, z))
            except (ValueError, IndexError):
                continue
            if math.isfinite(v):
                h = max(h, v)
        return h

    return height


class CameraRig:
    def __init__(self, camera, ground=None):
        self.camera = camera
        self.ground = ground or (lambda x, z: -math.inf)
        self._home = (np.array(camera.eye, float), np.array(camera.target, float))
        self.clamp()

    # the Camera object is shared with the renderer / picking; only its eye and target change
    @property
    def eye(self):
        return np.array(self.camera.eye, float)

    @property
    def target(self):
        return np.array(self.camera.target, float)

    def _set(self, eye, target):
        self.camera.eye = tuple(float(c) for c in eye)
        self.camera.target = tuple(float(c) for c in target)

    def floor(self, x, z):
        return self.ground(x, z) + CLEARANCE

    def clamp(self):
        e = self.eye
        f = self.floor(e[0], e[2])
        if e[1] < f:
            e[1] = f
            self._set(e, self.target)

    def reset(self):
        self._set(*self._home)
        self.clamp()

    def orbit(self, d_azimuth, d_elevation):
        """Rotate the eye around the target (radians); elevation kept inside (-89°, 89°)."""
        e, t = self.eye, self.target
        v = e - t
        r = float(np.linalg.norm(v))
        if r < 1e-9:
            return
        az = math.atan2(v[2], v[0]) + d_azimuth
        el = math.asin(max(-1.0, min(1.0, v[1] / r))) + d_elevation
        el = max(math.radians(-89), min(math.radians(89), el))
        v = r * np.array([math.cos(el) * math.cos(az), math.sin(el), math.cos(el) * math.sin(az)])
        self._set(t + v, t)
        self.clamp()

    def zoom(self, factor):
        e, t = self.eye, self.target
        self._set(t + (e - t) * factor, t)
        self.clamp()

    def fly(self, forward, right, up):
        """Move eye and target together (metres): forward/right in the horizontal plane, up = height above ground."""
        e, t = self.eye, self.target
        f = t - e
        f[1] = 0.0
        n = np.linalg.norm(f)
        f = f / n if n > 1e-9 else np.array([0.0, 0.0, -1.0])
        r = np.cross(f, [0.0, 1.0, 0.0])
        above = e[1] - self.ground(e[0], e[2]) if math.isfinite(self.ground(e[0], e[2])) else None
        move = forward * f + right * r
        e2 = e + move
        if above is not None:
            # height follows the terrain: keep the height above ground while walking
            e2[1] = self.ground(e2[0], e2[2]) + above
        e2[1] += up
        t2 = t + (e2 - e)
        self._set(e2, t2)
        self.clamp()
