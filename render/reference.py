"""A plain reference of the per-pixel Blinn-Phong shading (docs/theory.md eq. 2.3-2.10), to hold the renderer's
shading kernels (render/lighting.py `light_pixel`, render/shading.py) to.

It is not used by the renderer; tests/test_render_reference.py renders a frame and compares every covered pixel
with it. Vectorized numpy over a batch of surface points, in float64, the formulas as docs/theory.md writes them:

    per light:  l = -direction (directional) or (position - p) / |position - p|
                a = 1 (directional), 1 / (c + l d + q d^2) (eq. 2.3) or max(1 - d / r, 0) (eq. 2.4),
                    times a spot's smoothstep of the cone's cosine between the outer and the inner angle
                I_D += max(n . l, 0) L a                                                   (eq. 2.5)
                h = (l + v) / |l + v|,  I_S += max(n . h, 0)^e L a   where n . l > 0      (eq. 2.8, 2.9)
    P = I_A K_A T_amb + I_D K_D T_alb + I_S K_S T_spec                                     (eq. 2.10)

L = colour x intensity, v = the unit vector from the point to the camera. What it leaves out: shadows (s = 1),
a spot's gobo, the sky reflection (Fresnel) and the sky behind the surface; `blinn_phong` refuses a gobo.
"""
import numpy as np

from .lights import DirectionalLight, PointLight, SpotLight


def _unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def light_terms(light, points):
    """(l, a, L) of one light at points (N, 3): unit directions towards the light (N, 3), attenuation (N,) with
    a spot's cone, and the light's colour x intensity (3,)."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    L = np.asarray(light.color, np.float64) * float(light.intensity)
    if isinstance(light, DirectionalLight):
        return np.broadcast_to(-_unit(light.direction), p.shape), np.ones(len(p)), L
    if not isinstance(light, (PointLight, SpotLight)):
        raise ValueError(f"blinn_phong: unknown light {light!r}")
    to_light = np.asarray(light.position, np.float64) - p
    dist = np.linalg.norm(to_light, axis=-1)
    l = to_light / np.maximum(dist, 1e-9)[:, None]
    if light.radius:
        a = np.maximum(1.0 - dist / light.radius, 0.0)                          # eq. 2.4
    else:
        c, lin, q = light.attenuation
        a = 1.0 / (c + lin * dist + q * dist * dist)                            # eq. 2.3
    if isinstance(light, SpotLight):
        if light.gobo is not None:
            raise ValueError("blinn_phong: a spot light's gobo is not part of the reference")
        cos_a = -(l @ _unit(light.direction))
        ci, co = np.cos(np.radians(light.inner_deg)), np.cos(np.radians(light.outer_deg))
        t = np.clip((cos_a - co) / (ci - co), 0.0, 1.0)
        a = a * t * t * (3.0 - 2.0 * t)                                         # the cone's smooth falloff
    return l, a, L


def blinn_phong(points, normals, eye, rig, t_alb, t_amb=None, t_spec=1.0, ka=1.0, kd=1.0, ks=0.0, exponent=32.0):
    """Colour (N, 3), linear RGB, of N surface points (N, 3) with unit normals (N, 3), seen from the camera at
    `eye` and lit by a render.lights.LightRig (its lights and ambient I_A). t_alb, t_amb, t_spec: the texel colours
    (3,) or (N, 3) of eq. 2.10 (t_amb defaults to t_alb, as in plain texture mapping); ka, kd, ks, exponent: the
    material's K_A, K_D, K_S and e. Raises ValueError for a light kind it does not know or a spot with a gobo."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    n = _unit(np.asarray(normals, np.float64).reshape(-1, 3))
    v = _unit(np.asarray(eye, np.float64) - p)
    t_alb = np.asarray(t_alb, np.float64)
    t_amb = t_alb if t_amb is None else np.asarray(t_amb, np.float64)
    diffuse, specular = np.zeros_like(p), np.zeros_like(p)
    for light in rig.lights:
        l, a, L = light_terms(light, p)
        nl = np.sum(n * l, axis=-1)
        on = (nl > 0) & (a > 0)
        h = _unit(l + v)                                                        # eq. 2.9
        nh = np.maximum(np.sum(n * h, axis=-1), 0.0)
        diffuse += np.where(on, nl * a, 0.0)[:, None] * L                       # eq. 2.5
        specular += np.where(on, nh ** exponent * a, 0.0)[:, None] * L          # eq. 2.8
    ambient = np.asarray(rig.ambient, np.float64)
    return ambient * ka * t_amb + diffuse * kd * t_alb + specular * ks * t_spec   # eq. 2.10
