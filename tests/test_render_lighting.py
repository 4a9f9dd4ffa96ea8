"""Closed forms for the shading (eq. 2.3–2.10) and normal mapping (eq. 2.11–2.13) on a flat quad:
the renderer's float image must equal eq. 2.10 evaluated in numpy at sampled pixels within 1/255."""
import numpy as np
import pytest

from clothlab.render import mesh as M
from clothlab.render.camera import Camera
from clothlab.render.lights import DirectionalLight, LightRig, PointLight, SpotLight, attenuation
from clothlab.render.material import decode_normal_map, flat_normal_map, plain_material
from render_testutil import get_renderer

W, H = 128, 96
TOL = 1.0 / 255
CAM = Camera((0.3, 2.6, 2.2), (0.0, 0.0, -0.2), fov_deg=50.0)
COLOR = np.array([0.8, 0.6, 0.4])
KA, KD, KS, EXP = 0.5, 0.9, 0.6, 24.0
AMBIENT = np.array([0.1, 0.12, 0.15])


def quad(textured=False):
    # y = 0, u → +x, v → −z, so n = +y, t = +x, b = −z
    return M.quad_mesh((-2.0, 0.0, 2.0), (4.0, 0.0, 0.0), (0.0, 0.0, -4.0), 4,
                       M.Surface(tuple(COLOR), KA, KD, KS, EXP, textured=textured))


def render(lights, textured=False, material=None, **kw):
    r = get_renderer(W, H, shadow_size=1024, sky_reflection=0.0, **kw)
    r.set_meshes([quad(textured)])
    r.set_material(material if material is not None else plain_material())
    r.render(CAM, LightRig(lights, tuple(AMBIENT)))
    return r.image.to_numpy()          # [px, py], py up


def samples(step=7):
    """Pixels whose ray hits the quad, with the hit points."""
    out = []
    for px in range(2, W, step):
        for py in range(2, H, step):
            o, d = CAM.ray(px, H - 1 - py, W, H)    # (field index py counts up, Camera.ray's down)
            if d[1] >= -1e-6:
                continue
            t = -o[1] / d[1]
            p = o + t * d
            if abs(p[0]) < 1.95 and abs(p[2]) < 1.95:
                out.append((px, py, p, -d))
    assert len(out) > 40
    return out


def light_terms(lt, p):
    """(l, a, L) for one light at point p: direction to the light, attenuation (eq. 2.3/2.4, cone), colour."""
    L = np.asarray(lt.color) * lt.intensity
    if isinstance(lt, DirectionalLight):
        d = np.asarray(lt.direction, float)
        return -d / np.linalg.norm(d), 1.0, L
    lp = np.asarray(lt.position) - p
    dist = np.linalg.norm(lp)
    l = lp / dist
    a = attenuation(lt, dist)
    if isinstance(lt, SpotLight):
        axis = np.asarray(lt.direction, float) / np.linalg.norm(lt.direction)
        ci, co = np.cos(np.radians(lt.inner_deg)), np.cos(np.radians(lt.outer_deg))
        x = np.clip((np.dot(-l, axis) - co) / (ci - co), 0, 1)
        a *= x * x * (3 - 2 * x)   # smooth falloff between the cones
    return l, a, L


def eq_2_10(lights, p, v, n, T=COLOR, ka=KA, kd=KD, ks=KS, exp=EXP):
    diff, spec = np.zeros(3), np.zeros(3)
    for lt in lights:
        l, a, L = light_terms(lt, p)
        nl = np.dot(n, l)
        if nl > 0 and a > 0:
            diff += nl * L * a                                              # eq. 2.5
            h = (l + v) / np.linalg.norm(l + v)                             # eq. 2.9
            spec += max(np.dot(n, h), 0) ** exp * L * a                     # eq. 2.8
    return AMBIENT * ka * T + diff * kd * T + spec * ks                      # eq. 2.10


def check(img, lights, n=np.array([0.0, 1.0, 0.0])):
    err = [np.abs(img[px, py] - eq_2_10(lights, p, v, n)).max() for px, py, p, v in samples()]
    assert max(err) <= TOL, f"max deviation {max(err) * 255:.2f}/255"


def test_directional_light_matches_eq_2_10():
    lights = [DirectionalLight((-0.5, -1.0, -0.3), (1.0, 0.95, 0.9), 0.9)]
    img = render(lights)
    check(img, lights)
    # and it is really lit (the check can fail): the diffuse part is visible
    assert img[W // 2, H // 2].mean() > (AMBIENT * KA * COLOR).mean() + 0.2


@pytest.mark.parametrize("law", ["quadratic", "radius"])
def test_point_light_attenuation_laws(law):
    if law == "quadratic":   # eq. 2.3
        lights = [PointLight((0.4, 1.2, 0.1), (1.0, 0.9, 0.7), 1.5, attenuation=(1.0, 0.3, 0.8))]
    else:                    # eq. 2.4, radius shorter than the quad so a = 0 is reached
        lights = [PointLight((0.4, 1.0, 0.1), (1.0, 0.9, 0.7), 1.2, radius=2.2)]
    img = render(lights)
    check(img, lights)
    if law == "radius":     # beyond the radius only ambient is left
        far = [s for s in samples() if np.linalg.norm(s[2] - lights[0].position) > 2.25]
        assert far
        for px, py, p, v in far:
            assert np.allclose(img[px, py], AMBIENT * KA * COLOR, atol=TOL)


def test_spot_light_inner_band_outside():
    spot = SpotLight((0.2, 2.0, 0.0), (0.0, -1.0, -0.25), inner_deg=14.0, outer_deg=24.0, color=(1.0, 1.0, 0.9),
                     intensity=1.3, attenuation=(1.0, 0.0, 0.05))
    img = render([spot])
    check(img, [spot])
    # samples in each of the three regions exist
    axis = np.asarray(spot.direction) / np.linalg.norm(spot.direction)
    ang = [np.degrees(np.arccos(np.dot(s[2] - spot.position, axis) / np.linalg.norm(s[2] - spot.position)))
           for s in samples(3)]
    ang = np.array(ang)
    assert (ang < 13).sum() > 3 and ((ang > 15) & (ang < 23)).sum() > 3 and (ang > 25).sum() > 3


def test_all_light_types_together_add_up():
    lights = [DirectionalLight((0.3, -1.0, 0.2), (0.6, 0.6, 0.7), 0.7),
              PointLight((-0.6, 0.9, 0.4), (1.0, 0.7, 0.4), 1.0, attenuation=(1.0, 0.5, 0.5)),
              SpotLight((0.5, 1.8, -0.5), (0.0, -1.0, 0.1), 10.0, 30.0, (0.7, 0.9, 1.0), 1.0)]
    check(render(lights), lights)


def test_flat_normal_map_equals_no_normal_mapping():
    lights = [DirectionalLight((-0.5, -1.0, -0.3)), PointLight((0.3, 1.0, 0.2), intensity=0.8)]
    mat = plain_material(COLOR, ka=KA, kd=KD, ks=KS, exponent=EXP, normal=flat_normal_map(8))
    a = render(lights, textured=True, material=mat, normal_map=True)
    b = render(lights, textured=True, material=mat, normal_map=False)
    assert np.abs(a - b).max() < 1e-5
    check(a, lights)


def test_tilted_normal_map_shifts_diffuse_by_cosine():
    ang = np.radians(30.0)
    rgb = np.round((np.array([np.sin(ang), 0.0, np.cos(ang)]) + 1) / 2 * 255).astype(np.uint8)
    nt = decode_normal_map(rgb[None, None])[0, 0]
    nt = nt / np.linalg.norm(nt)
    # tangent frame of the quad: t = +x, b = n × t = −z, n = +y (eq. 2.12)
    n_world = nt[0] * np.array([1.0, 0, 0]) + nt[1] * np.array([0, 0, -1.0]) + nt[2] * np.array([0, 1.0, 0])
    lights = [DirectionalLight((-0.6, -1.0, 0.2), (1.0, 1.0, 1.0), 0.8)]
    nm = np.tile(rgb, (8, 8, 1))
    mat = plain_material(COLOR, ka=0.0, kd=KD, ks=0.0, exponent=EXP, normal=decode_normal_map(nm))
    img = render(lights, textured=True, material=mat)
    flat = render(lights, textured=True, material=mat, normal_map=False)
    l = -np.asarray(lights[0].direction) / np.linalg.norm(lights[0].direction)
    ratio = np.dot(n_world, l) / l[1]
    assert abs(ratio - 1) > 0.15         # the tilt matters for this light
    for px, py, p, v in samples():
        assert np.abs(img[px, py] - flat[px, py] * ratio).max() <= TOL
        assert np.abs(img[px, py] - KD * COLOR * 0.8 * np.dot(n_world, l)).max() <= TOL


def test_directx_green_is_flipped(tmp_path):
    """The same map read as DirectX tilts the normal the other way along b."""
    rgb = np.array([128, 200, 230], np.uint8)
    gl = decode_normal_map(rgb[None, None], "opengl")[0, 0]
    dx = decode_normal_map(rgb[None, None], "directx")[0, 0]
    assert gl[1] > 0 and np.isclose(dx[1], -gl[1]) and gl[0] == dx[0] == 0.0
