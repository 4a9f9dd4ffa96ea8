"""Light sources (SPEC §2.4): directional (sun, moon), point (lantern), spot (flashlight, optional gobo),
the day–night cycle, and `lights_for(scene, settings)` reading a scene's [[light]] tables.

Conventions: a directional light's and a spot's `direction` is where the light *travels* (from the
light into the scene); the shading vector l points from the surface towards the light (l = −direction
for directional lights). Colours are linear RGB; L_diffuse = L_specular = color · intensity.
"""
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.errors import UserError

TYPE_DIRECTIONAL, TYPE_POINT, TYPE_SPOT = 0, 1, 2


@dataclass
class DirectionalLight:
    direction: tuple = (-0.4, -1.0, -0.3)
    color: tuple = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    shadows: bool = True
    name: str = "directional"
    kind = TYPE_DIRECTIONAL


@dataclass
class PointLight:
    position: tuple = (0.0, 2.0, 0.0)
    color: tuple = (1.0, 0.85, 0.6)
    intensity: float = 1.0
    attenuation: tuple = (1.0, 0.0, 0.25)   # eq. 2.3: a = 1 / (c + l·d + q·d²)
    radius: float | None = None             # eq. 2.4: a = max(1 − d/r, 0) when set (the thesis' lantern)
    shadows: bool = True                    # cube-map shadows (six perspective faces)
    name: str = "point"
    kind = TYPE_POINT


@dataclass
class SpotLight:
    position: tuple = (0.0, 3.0, 0.0)
    direction: tuple = (0.0, -1.0, 0.0)
    inner_deg: float = 15.0                 # full intensity inside this half angle
    outer_deg: float = 25.0                 # zero outside; smoothstep in between (fig. 2.4)
    color: tuple = (1.0, 1.0, 0.95)
    intensity: float = 1.0
    attenuation: tuple = (1.0, 0.0, 0.0)
    radius: float | None = None
    gobo: np.ndarray | None = None          # projected texture (H, W, 3) in [0, 1], image order
    shadows: bool = True
    name: str = "spot"
    kind = TYPE_SPOT


@dataclass
class LightRig:
    """What `Renderer.render` lights the scene with: the lights plus ambient I_A and the sky colours."""
    lights: list = field(default_factory=list)
    ambient: tuple = (0.25, 0.25, 0.25)     # I_A of eq. 2.10
    sky_zenith: tuple = (0.30, 0.50, 0.85)
    sky_horizon: tuple = (0.75, 0.85, 0.95)


def attenuation(light, d):
    """eq. 2.3 (constant/linear/quadratic) or eq. 2.4 (radius); numpy, for tests and docs."""
    if getattr(light, "radius", None):
        return max(1.0 - d / light.radius, 0.0)
    c, l, q = light.attenuation
    return 1.0 / (c + l * d + q * d * d)


def _smoothstep(e0, e1, x):
    t = min(max((x - e0) / (e1 - e0), 0.0), 1.0)
    return t * t * (3 - 2 * t)


def _mix(a, b, t):
    return tuple(float(x + (y - x) * t) for x, y in zip(a, b))


def day_night(time_of_day: float, tilt_deg: float = 30.0) -> LightRig:
    """Sun and moon for a time of day in hours (sunrise 6 h in +x, noon at 90° − tilt elevation towards +z
    (the side the scene cameras look from),
    sunset 18 h in −x; the moon opposite). Colours warm towards the horizon, the moon is faint and blue."""
    th = 2 * math.pi * (float(time_of_day) - 6.0) / 24.0
    phi = math.radians(tilt_deg)
    to_sun = np.array([math.cos(th), math.sin(th) * math.cos(phi), math.sin(th) * math.sin(phi)])
    sun_up = to_sun[1]
    day = _smoothstep(-0.05, 0.2, sun_up)
    warm = _smoothstep(0.0, 0.5, sun_up)
    sun_color = _mix((1.0, 0.55, 0.3), (1.0, 0.97, 0.92), warm)
    sun = DirectionalLight(tuple(-to_sun), sun_color, 1.0 * day, True, "sun")
    moon = DirectionalLight(tuple(to_sun), (0.55, 0.62, 0.9), 0.22 * _smoothstep(-0.05, 0.2, -sun_up), True, "moon")
    night_amb, day_amb = (0.03, 0.035, 0.06), (0.22, 0.24, 0.28)
    dusk = 1.0 - abs(2 * _smoothstep(-0.1, 0.3, sun_up) - 1.0)    # peaks around sunrise/sunset
    zen = _mix(_mix((0.01, 0.015, 0.04), (0.30, 0.50, 0.85), day), (0.35, 0.28, 0.40), 0.5 * dusk)
    hor = _mix(_mix((0.04, 0.05, 0.09), (0.75, 0.85, 0.95), day), (0.95, 0.55, 0.30), 0.7 * dusk)
    return LightRig([sun, moon], _mix(night_amb, day_amb, day), zen, hor)


# ----------------------------------------------------------------------------------------------
# scene [[light]] tables

def _vec(t, k, where, default=None):
    from app.config import get_vec
    return get_vec(t, k, where, 3, default)


def _num(t, k, where, default=None, lo=None, hi=None):
    from app.config import get_number
    return get_number(t, k, where, default, lo, hi)


def _read_gobo(value, where, base: Path):
    from PIL import Image

    p = Path(value)
    cands = [p] if p.is_absolute() else [base.parent / p, Path(__file__).resolve().parents[1] / "assets" / p]
    for c in cands:
        if c.is_file():
            try:
                with Image.open(c) as im:
                    return np.asarray(im.convert("RGB"), np.float32) / 255.0
            except OSError as e:
                raise UserError(f"{where}: gobo image {c} cannot be read ({e})") from None
    raise UserError(f"{where}: gobo image {value!r} not found (looked in {', '.join(str(c) for c in cands)})")


def parse_light(t: dict, where: str, base: Path, time_of_day: float):
    """One [[light]] table → a list of lights (type 'sun' expands to the day–night sun and moon)."""
    from app.config import check_keys, get_bool, get_choice

    kind = get_choice(t, "type", where, ("sun", "directional", "point", "spot"))
    common = {"type", "color", "intensity", "shadows", "name"}
    if kind == "sun":
        check_keys(t, {"type", "tilt_deg", "shadows", "name"}, where)
        rig = day_night(time_of_day, _num(t, "tilt_deg", where, 30.0, -89.0, 89.0))
        for light in rig.lights:
            light.shadows = get_bool(t, "shadows", where, True)
        return rig.lights, rig
    color = _vec(t, "color", where, (1.0, 1.0, 1.0))
    inten = _num(t, "intensity", where, 1.0, 0.0)
    shadows = get_bool(t, "shadows", where, True)
    if kind == "directional":
        check_keys(t, common | {"direction"}, where)
        return [DirectionalLight(_vec(t, "direction", where), color, inten, shadows, t.get("name", "directional"))], None
    check_keys(t, common | {"position", "attenuation", "radius", "direction", "inner_deg", "outer_deg", "gobo"}, where)
    pos = _vec(t, "position", where)
    att = _vec(t, "attenuation", where, (1.0, 0.0, 0.25 if kind == "point" else 0.0))
    if min(att) < 0 or sum(att) <= 0:
        raise UserError(f"{where}: field 'attenuation' must be three non-negative numbers, not all zero, got {list(att)}")
    radius = _num(t, "radius", where, 0.0, 0.0) or None
    if kind == "point":
        return [PointLight(pos, color, inten, att, radius, shadows, t.get("name", "point"))], None
    inner = _num(t, "inner_deg", where, 15.0, 0.0, 89.0)
    outer = _num(t, "outer_deg", where, 25.0, 0.1, 89.0)
    if outer <= inner:
        raise UserError(f"{where}: outer_deg ({outer}) must be larger than inner_deg ({inner})")
    gobo = _read_gobo(t["gobo"], where, base) if "gobo" in t else None
    return [SpotLight(pos, _vec(t, "direction", where), inner, outer, color, inten, att, radius, gobo, shadows,
                      t.get("name", "spot"))], None


def lights_for(scene, settings) -> LightRig:
    """The LightRig for a scene (its [[light]] tables; the day–night sun if it has none), filtered by
    settings.light (sun | point | spot | all)."""
    raw = getattr(scene, "raw", None) or {}
    from render.settings import scene_where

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
    amb = base.ambient if any(lt.kind == TYPE_DIRECTIONAL for lt in chosen) else (0.05, 0.05, 0.06)
    rtab = raw.get("render", {}) if isinstance(raw.get("render", {}), dict) else {}
    if "ambient" in rtab:
        amb = _vec(rtab, "ambient", f"{where0}: [render]")
    return LightRig(chosen, amb, base.sky_zenith, base.sky_horizon)
