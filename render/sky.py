"""The sky and the ambient light that go with the lights that are on (docs/theory.md eq. 2.10a).

The hemisphere ambient of eq. 2.10a needs two colours: I_sky, what the sky sends to a surface facing up, and
I_ground, what the lit ground bounces to a surface facing down. Both follow the rig:

- I_sky is a fraction `SKY_AMBIENT` of the sky's mean colour (zenith and horizon), never below the
  night floor `NIGHT_AMBIENT` (moon- and starlit air);
- I_ground is the ground's albedo `GROUND_ALBEDO` times the light falling on it: the sky's ambient plus every
  directional light's L·max(l_y, 0) plus, for point and spot lights, `LOCAL_BOUNCE` · L (a lamp lights only
  the ground near it).

`sky_for` picks the sky itself: the day–night sky when a sun or moon is among the lights, else (a lamp or a
flashlight alone) the night sky: a scene lit by a lamp only reads as night, not as a day sky over a dark
ground. The rig keeps the thesis's constant ambient in `LightRig.ambient` for RenderSettings.ambient_model
"constant".
"""
import numpy as np

from .lights import TYPE_DIRECTIONAL, LightRig

SKY_AMBIENT = 0.35                      # I_sky = this · the sky's mean colour
NIGHT_AMBIENT = (0.06, 0.07, 0.10)      # I_sky at least this (moon- and starlit air)
GROUND_ALBEDO = 0.3                     # what the ground bounces of the light that falls on it
LOCAL_BOUNCE = 0.15                     # a point or spot light's share of the ground's light, per unit of L
NIGHT_ZENITH = (0.01, 0.015, 0.04)      # the sky with no sun (day_night's night colours)
NIGHT_HORIZON = (0.04, 0.05, 0.09)
LAMP_AMBIENT = (0.05, 0.05, 0.06)       # the constant ambient of a rig lit by lamps only (ambient_model constant)


def hemisphere(lights, zenith, horizon):
    """(I_sky, I_ground) of eq. 2.10a for a sky of these colours over the ground lit by `lights`."""
    sky = np.maximum(SKY_AMBIENT * 0.5 * (np.asarray(zenith, float) + np.asarray(horizon, float)), NIGHT_AMBIENT)
    on_ground = sky.copy()
    for lt in lights:
        L = np.asarray(lt.color, float) * lt.intensity
        if lt.kind == TYPE_DIRECTIONAL:
            d = np.asarray(lt.direction, float)
            on_ground += L * max(-d[1] / np.linalg.norm(d), 0.0)
        else:
            on_ground += L * LOCAL_BOUNCE
    return tuple(float(c) for c in sky), tuple(float(c) for c in GROUND_ALBEDO * on_ground)


def sky_for(lights, day: LightRig, ambient=None) -> LightRig:
    """The rig of `lights` under the day–night state `day` (render.lights.day_night): its sky if a directional
    light is on, else the night sky; the hemisphere ambient from those lights. `ambient`: a colour that
    replaces both (the scene's own constant ambient), None: the hemisphere."""
    sunlit = any(lt.kind == TYPE_DIRECTIONAL for lt in lights)
    zen, hor = (day.sky_zenith, day.sky_horizon) if sunlit else (NIGHT_ZENITH, NIGHT_HORIZON)
    const = day.ambient if sunlit else LAMP_AMBIENT
    if ambient is not None:
        return LightRig(list(lights), tuple(ambient), zen, hor)
    sky, ground = hemisphere(lights, zen, hor)
    return LightRig(list(lights), const, zen, hor, sky, ground)
