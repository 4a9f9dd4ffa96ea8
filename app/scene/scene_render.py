"""A scene file's renderer tables -> render dataclasses: [render] -> RenderSettings, [[light]] -> LightRig,
[camera] -> Camera (or a view framing the cloth when the scene has none).

The one place that reads these tables; errors name the file and field (`UserError`).
"""
import dataclasses
from pathlib import Path

import numpy as np

from clothlab.app.scene.assets import asset_path
from clothlab.app.scene.config import check_keys, get_bool, get_choice, get_number, get_vec
from clothlab.app.errors import UserError
from clothlab.render.camera import Camera
from clothlab.render.lights import (TYPE_DIRECTIONAL, TYPE_POINT, TYPE_SPOT, DirectionalLight, LightRig, PointLight, SpotLight,
                           day_night)
from clothlab.render.settings import AMBIENT_CHOICES, ANTIALIAS_CHOICES, LIGHT_CHOICES, PCF_CHOICES, RenderSettings
from clothlab.render.sky import sky_for


def scene_where(scene):
    """'scene FILE.toml' for error messages (the file the user can open)."""
    p = getattr(scene, "path", None)
    return f"scene {Path(p).name}" if p else f"scene {getattr(scene, 'name', '?')}"


# ----------------------------------------------------------------------------------------------
# [render]

RENDER_KEYS = {"width", "height", "shadows", "shadow_size", "pcf", "pcf_radius", "normal_map", "light",
               "time_of_day", "uv_scale", "bias_const", "bias_slope", "point_shadows", "sky_reflection",
               "ambient", "material", "bias_normal", "translucency", "ambient_model", "antialias"}


def settings_for_scene(scene, base: RenderSettings | None = None) -> RenderSettings:
    """RenderSettings from a scene's [render] table (unknown keys and bad values name the field).
    `ambient` (lights_for below) and `material` (app) are read elsewhere."""
    raw = getattr(scene, "raw", None) or {}
    t = raw.get("render", {})
    where = f"{scene_where(scene)}: [render]"
    if not isinstance(t, dict):
        raise UserError(f"{where} must be a table")
    check_keys(t, RENDER_KEYS, where)
    s = dataclasses.replace(base or RenderSettings())
    ints = {"width": (16, 8192), "height": (16, 8192), "shadow_size": (16, 8192)}
    for k, (lo, hi) in ints.items():
        if k in t:
            setattr(s, k, get_number(t, k, where, lo=lo, hi=hi, integer=True))
    for k in ("shadows", "normal_map", "point_shadows"):
        if k in t:
            setattr(s, k, get_bool(t, k, where))
    if "pcf" in t:
        s.pcf = get_choice(t, "pcf", where, PCF_CHOICES)
    if "light" in t:
        s.light = get_choice(t, "light", where, LIGHT_CHOICES)
    if "ambient_model" in t:
        s.ambient_model = get_choice(t, "ambient_model", where, AMBIENT_CHOICES)
    if "antialias" in t:
        s.antialias = get_choice(t, "antialias", where, ANTIALIAS_CHOICES)
    floats = {"time_of_day": (0.0, 24.0), "uv_scale": (1e-3, 1e3), "pcf_radius": (0.0, 16.0),
              "bias_const": (0.0, 100.0), "bias_slope": (0.0, 100.0), "sky_reflection": (0.0, 1.0),
              "bias_normal": (0.0, 16.0), "translucency": (0.0, 1.0)}
    for k, (lo, hi) in floats.items():
        if k in t:
            setattr(s, k, get_number(t, k, where, lo=lo, hi=hi))
    return s.validate(where)


# ----------------------------------------------------------------------------------------------
# [camera]

CAMERA_KEYS = {"eye", "target", "up", "fov_deg", "near", "far"}


def camera_for(scene, settings=None) -> Camera:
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
        up = get_vec(t, "up", where, default=(0.0, 1.0, 0.0), nonzero=True)
        view = np.subtract(target, eye)
        if np.linalg.norm(np.cross(view / np.linalg.norm(view), np.divide(up, np.linalg.norm(up)))) < 1e-6:
            raise UserError(f"{where}: field 'up' must not be parallel to target - eye, got {list(up)}")
        near = get_number(t, "near", where, 0.05, 1e-4, 1e3, lo_open=True)
        far = get_number(t, "far", where, 200.0, hi=1e6)
        if far <= near:
            raise UserError(f"{where}: far ({far}) must be larger than near ({near})")
        return Camera(eye, target, up,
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


# ----------------------------------------------------------------------------------------------
# scene [[light]] tables

def _vec(t, k, where, default=None, nonzero=False):
    return get_vec(t, k, where, 3, default, nonzero=nonzero)


def _color(t, k, where, default):
    c = _vec(t, k, where, default)
    if min(c) < 0:
        raise UserError(f"{where}: field {k!r} must be three non-negative numbers, got {list(c)}")
    return c


def _num(t, k, where, default=None, lo=None, hi=None):
    return get_number(t, k, where, default, lo, hi)


def _read_gobo(value, where, base: Path):
    from clothlab.app.scene.config import open_image

    p = Path(value)
    cands = [p] if p.is_absolute() else [base.parent / p, asset_path(p)]
    for c in cands:
        if c.is_file():
            with open_image(c, f"{where}: gobo image") as im:
                return np.asarray(im.convert("RGB"), np.float32) / 255.0
    raise UserError(f"{where}: gobo image {value!r} not found (looked in {', '.join(str(c) for c in cands)})")


def parse_light(t: dict, where: str, base: Path, time_of_day: float):
    """One [[light]] table → a list of lights (type 'sun' expands to the day–night sun and moon)."""
    kind = get_choice(t, "type", where, ("sun", "directional", "point", "spot"))
    common = {"type", "color", "intensity", "shadows", "name"}
    if kind == "sun":
        check_keys(t, {"type", "tilt_deg", "shadows", "name"}, where)
        rig = day_night(time_of_day, _num(t, "tilt_deg", where, 30.0, -89.0, 89.0))
        for light in rig.lights:
            light.shadows = get_bool(t, "shadows", where, True)
        return rig.lights, rig
    color = _color(t, "color", where, (1.0, 1.0, 1.0))
    inten = _num(t, "intensity", where, 1.0, 0.0, 1e4)
    shadows = get_bool(t, "shadows", where, True)
    if kind == "directional":
        check_keys(t, common | {"direction"}, where)
        return [DirectionalLight(_vec(t, "direction", where, nonzero=True), color, inten, shadows, t.get("name", "directional"))], None
    check_keys(t, common | {"position", "attenuation", "radius", "direction", "inner_deg", "outer_deg", "gobo"}, where)
    pos = _vec(t, "position", where)
    att = _vec(t, "attenuation", where, (1.0, 0.0, 0.25 if kind == "point" else 0.0))
    if min(att) < 0 or sum(att) <= 0:
        raise UserError(f"{where}: field 'attenuation' must be three non-negative numbers, not all zero, got {list(att)}")
    radius = _num(t, "radius", where, 0.0, 0.0, 1e4) or None
    if kind == "point":
        return [PointLight(pos, color, inten, att, radius, shadows, t.get("name", "point"))], None
    inner = _num(t, "inner_deg", where, 15.0, 0.0, 89.0)
    outer = _num(t, "outer_deg", where, 25.0, 0.1, 89.0)
    if outer <= inner:
        raise UserError(f"{where}: outer_deg ({outer}) must be larger than inner_deg ({inner})")
    gobo = _read_gobo(t["gobo"], where, base) if "gobo" in t else None
    return [SpotLight(pos, _vec(t, "direction", where, nonzero=True), inner, outer, color, inten, att, radius, gobo, shadows,
                      t.get("name", "spot"))], None


def lights_for(scene, settings) -> LightRig:
    """The LightRig for a scene (its [[light]] tables; the day–night sun if it has none), filtered by
    settings.light (sun | point | spot | all)."""
    raw = getattr(scene, "raw", None) or {}
    src = Path(getattr(scene, "path", "") or ".")
    where0 = scene_where(scene)
    tables = raw.get("light", [{"type": "sun"}])
    if isinstance(tables, dict):
        tables = [tables]
    if not isinstance(tables, list):
        raise UserError(f"{where0}: [[light]] must be an array of tables")
    lights, sky = [], None
    for k, t in enumerate(tables):
        if not isinstance(t, dict):
            raise UserError(f"{where0}: [[light]] #{k + 1} must be a table")
        ls, rig = parse_light(t, f"{where0}: [[light]] #{k + 1}", src, settings.time_of_day)
        lights += ls
        sky = rig or sky
    want = {"sun": (TYPE_DIRECTIONAL,), "point": (TYPE_POINT,), "spot": (TYPE_SPOT,),
            "all": (TYPE_DIRECTIONAL, TYPE_POINT, TYPE_SPOT)}[settings.light]
    chosen = [lt for lt in lights if lt.kind in want]
    if not chosen:
        raise UserError(f"{where0}: no {settings.light} light in its [[light]] tables (use --light with one it has)")
    base = sky or day_night(settings.time_of_day)
    rtab = raw.get("render", {}) if isinstance(raw.get("render", {}), dict) else {}
    amb = _color(rtab, "ambient", f"{where0}: [render]", None) if "ambient" in rtab else None
    return sky_for(chosen, base, amb)     # the sky and the ambient that go with the chosen lights
