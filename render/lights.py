"""Light sources (docs/theory.md eq. 2.3-2.4): directional (sun, moon), point (lantern), spot (flashlight, optional gobo),
the day–night cycle, and `lights_for(scene, settings)` reading a scene's [[light]] tables.

Conventions: a directional light's and a spot's `direction` is where the light *travels* (from the
light into the scene); the shading vector l points from the surface towards the light (l = −direction
for directional lights). Colours are linear RGB; L_diffuse = L_specular = color · intensity.
"""
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import RenderError

TYPE_DIRECTIONAL, TYPE_POINT, TYPE_SPOT = 0, 1, 2


@dataclass
class DirectionalLight:
    """The sun or the moon: direction (x, y, z) the light travels, color (linear RGB) times intensity,
    shadows (an orthographic shadow map), name."""
    direction: tuple = (-0.4, -1.0, -0.3)
    color: tuple = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    shadows: bool = True
    name: str = "directional"
    kind = TYPE_DIRECTIONAL


@dataclass
class PointLight:
    """A lantern at position (x, y, z): color times intensity; attenuation (c, l, q) of eq. 2.3, or radius r of
    eq. 2.4 where set; shadows (a cube map of six faces); name."""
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
    """A flashlight at position, pointing along direction: full intensity inside inner_deg, none outside
    outer_deg (half angles, degrees; smoothstep between, fig. 2.4); color, intensity, attenuation and radius as
    PointLight's; gobo: a projected texture (H, W, 3) in [0, 1] or None; shadows (a perspective map); name."""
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
    """What `Renderer.render` lights the scene with: lights (DirectionalLight, PointLight, SpotLight), ambient
    I_A (eq. 2.10), the sky's colours sky_zenith and sky_horizon, and the hemisphere ambient's sky_ambient and
    ground_ambient (eq. 2.10a; None: both are `ambient`)."""
    lights: list = field(default_factory=list)
    ambient: tuple = (0.25, 0.25, 0.25)     # I_A of eq. 2.10 (the thesis's constant ambient)
    sky_zenith: tuple = (0.30, 0.50, 0.85)
    sky_horizon: tuple = (0.75, 0.85, 0.95)
    sky_ambient: tuple | None = None        # I_sky, I_ground of the hemisphere ambient (eq. 2.10a, render/sky.py);
    ground_ambient: tuple | None = None     # None: both are `ambient` (the thesis's constant)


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


MOON_INTENSITY = 0.4     # a full moon, bright enough that a night render shows the scene (linear colours, no exposure)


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
    moon = DirectionalLight(tuple(to_sun), (0.55, 0.62, 0.9), MOON_INTENSITY * _smoothstep(-0.05, 0.2, -sun_up), True, "moon")
    night_amb, day_amb = (0.03, 0.035, 0.06), (0.22, 0.24, 0.28)
    dusk = 1.0 - abs(2 * _smoothstep(-0.1, 0.3, sun_up) - 1.0)    # peaks around sunrise/sunset
    zen = _mix(_mix((0.01, 0.015, 0.04), (0.30, 0.50, 0.85), day), (0.35, 0.28, 0.40), 0.5 * dusk)
    hor = _mix(_mix((0.04, 0.05, 0.09), (0.75, 0.85, 0.95), day), (0.95, 0.55, 0.30), 0.7 * dusk)
    return LightRig([sun, moon], _mix(night_amb, day_amb, day), zen, hor)
