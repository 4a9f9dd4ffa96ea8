"""A scene's [camera] table → Camera (or a view framing the cloth when the scene has none)."""
import numpy as np

from render.camera import Camera
from render.settings import scene_where

CAMERA_KEYS = {"eye", "target", "up", "fov_deg", "near", "far"}


def camera_for(scene, settings=None) -> Camera:
    from app.config import check_keys, get_number, get_vec
    from app.errors import UserError

    raw = getattr(scene, "raw", None) or {}
    t = raw.get("camera")
    where = f"{scene_where(scene)}: [camera]"
    if t is not None:
        if not isinstance(t, dict):
            raise UserError(f"{where} must be a table")
        check_keys(t, CAMERA_KEYS, where)
        eye = get_vec(t, "eye", where)
        target = get_vec(t, "target", where, default=(0.0, 0.8, 0.0))
        if np.allclose(eye, target):
            raise UserError(f"{where}: eye and target must differ")
        near = get_number(t, "near", where, 0.05, 1e-4, lo_open=True)
        far = get_number(t, "far", where, 200.0)
        if far <= near:
            raise UserError(f"{where}: far ({far}) must be larger than near ({near})")
        return Camera(eye, target, get_vec(t, "up", where, default=(0.0, 1.0, 0.0)),
                      get_number(t, "fov_deg", where, 45.0, 5.0, 150.0), near, far)
    c = np.asarray(scene.cloth.center, float)
    size = max(scene.cloth.size)
    if scene.cloth.plane == "xz":       # lying cloth (drape): from the front and above
        target = c - [0.0, 0.35 * size, 0.0]
        eye = target + np.array([0.0, 0.75, 1.9]) * size
    else:                               # hanging cloth: straight on, a little above
        target = c
        eye = target + np.array([0.0, 0.25, 2.1]) * size
    return Camera(tuple(eye), tuple(target), fov_deg=45.0)
