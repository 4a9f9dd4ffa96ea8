"""The renderer's shading held to the plain Blinn-Phong reference (render/reference.py, eq. 2.3-2.10): a 64 x 48
frame of a plain-material plane, and of a finely tessellated sphere (shadows, normal map and sky reflection off),
every pixel whose ray meets the surface compared with the reference at the analytic hit point and normal, within
1/255; sun, point lights (eq. 2.3 and 2.4), a spot, and all together."""
import numpy as np
import pytest

from clothlab.render import mesh as M
from clothlab.render.camera import Camera
from clothlab.render.lights import DirectionalLight, LightRig, PointLight, SpotLight
from clothlab.render.material import plain_material
from clothlab.render.reference import blinn_phong
from render_testutil import get_renderer
from test_render_lighting import AMBIENT, CAM, COLOR, EXP, KA, KD, KS, quad

W, H = 64, 48
TOL = 1.0 / 255
HALF = 1.95                       # the quad spans |x|, |z| <= 2: pixels whose ray lands inside this are covered

SUN = [DirectionalLight((-0.5, -1.0, -0.3), (1.0, 0.95, 0.9), 0.9)]
LIGHTS = {
    "sun": SUN,
    "point-quadratic": [PointLight((0.4, 1.2, 0.1), (1.0, 0.9, 0.7), 1.5, attenuation=(1.0, 0.3, 0.8))],
    "point-radius": [PointLight((0.4, 1.0, 0.1), (1.0, 0.9, 0.7), 1.2, radius=2.2)],
    "spot": [SpotLight((0.2, 2.0, 0.0), (0.0, -1.0, -0.25), inner_deg=14.0, outer_deg=24.0, color=(1.0, 1.0, 0.9),
                       intensity=1.3, attenuation=(1.0, 0.0, 0.05))],
    "all": SUN + [PointLight((-0.6, 0.9, 0.4), (1.0, 0.7, 0.4), 1.0, attenuation=(1.0, 0.5, 0.5)),
                  SpotLight((0.5, 1.8, -0.5), (0.0, -1.0, 0.1), 10.0, 30.0, (0.7, 0.9, 1.0), 1.0)],
}


SPHERE_C, SPHERE_R = np.array([0.0, 0.5, 0.0]), 0.6
SPHERE_CAM = Camera((0.4, 1.2, 2.4), tuple(SPHERE_C), fov_deg=40.0)


def render_frame(lights, mesh=None, cam=CAM):
    """The renderer's linear float image [px, py] (py up) of the plain quad (or `mesh`), and the rig it was lit with."""
    r = get_renderer(W, H, shadows=False, normal_map=False, sky_reflection=0.0, antialias="off", translucency=0.0,
                     ambient_model="constant")     # the thesis's model (eq. 2.10), which the reference writes out
    r.set_meshes([quad() if mesh is None else mesh])
    r.set_material(plain_material())
    rig = LightRig(lights, tuple(AMBIENT))
    r.render(cam, rig)
    return r.image.to_numpy(), rig


def pixel_rays(cam, w, h):
    """(origin, unit directions [px, py, 3]) of the rays through every pixel centre (Camera.ray, for all pixels)."""
    right, up, fwd = cam.basis()
    t = np.tan(np.radians(cam.fov_deg) / 2)
    px, py = np.meshgrid(np.arange(w), np.arange(h), indexing="ij")
    sx = (2.0 * (px + 0.5) / w - 1.0) * t * w / h
    sy = (2.0 * (py + 0.5) / h - 1.0) * t
    d = fwd + sx[..., None] * right + sy[..., None] * up
    return np.asarray(cam.eye, np.float64), d / np.linalg.norm(d, axis=-1, keepdims=True)


def plane_hits():
    """Covered pixels (mask [px, py]) and their hit points (M, 3) on the plane y = 0."""
    o, d = pixel_rays(CAM, W, H)
    down = d[..., 1] < -1e-6
    t = np.where(down, -o[1] / np.where(down, d[..., 1], -1.0), 0.0)
    p = o + t[..., None] * d
    covered = down & (np.abs(p[..., 0]) < HALF) & (np.abs(p[..., 2]) < HALF)
    return covered, p[covered]


def sphere_hits():
    """Pixels whose ray meets the sphere with cos > 0.15 to the normal (mask [px, py]; the grazing silhouette
    pixels, partly covered, are left out), the analytic hit points (M, 3) and normals (M, 3)."""
    o, d = pixel_rays(SPHERE_CAM, W, H)
    oc = o - SPHERE_C
    b = d @ oc
    disc = b * b - (oc @ oc - SPHERE_R ** 2)
    p = o + (-b - np.sqrt(np.maximum(disc, 0.0)))[..., None] * d
    n = (p - SPHERE_C) / SPHERE_R
    covered = (disc > 0) & (-(d * n).sum(-1) > 0.15)
    return covered, p[covered], n[covered]


def reference_image(rig, points, normals=None, eye=CAM.eye, **material):
    m = dict(dict(ka=KA, kd=KD, ks=KS, exponent=EXP), **material)
    n = np.tile([0.0, 1.0, 0.0], (len(points), 1)) if normals is None else normals
    return blinn_phong(points, n, eye, rig, COLOR, t_spec=1.0, **m)


def test_pixel_rays_are_the_cameras():
    o, d = pixel_rays(CAM, W, H)
    for px, py in ((0, 0), (W - 1, 7), (31, H - 1), (40, 20)):
        o1, d1 = CAM.ray(px, H - 1 - py, W, H)    # (the field index py counts up, Camera.ray's down)
        assert np.allclose(o, o1) and np.allclose(d[px, py], d1, atol=1e-12)


@pytest.mark.parametrize("name", list(LIGHTS))
def test_every_covered_pixel_equals_the_reference(name):
    img, rig = render_frame(LIGHTS[name])
    covered, points = plane_hits()
    assert covered.sum() > 0.4 * W * H
    ref = reference_image(rig, points)
    err = np.abs(img[covered] - ref).max()
    assert err <= TOL, f"{name}: max deviation {err * 255:.2f}/255"
    # it is lit (so the comparison is not of two ambient images): some pixel is well above ambient
    assert ref.max() > (AMBIENT * KA * COLOR).max() + 0.1


@pytest.mark.parametrize("name", ["sun", "point-radius", "spot", "all"])
def test_every_covered_sphere_pixel_equals_the_reference(name):
    """A UV sphere of 128 x 256 quads: its flat triangles and interpolated normals are within 1/255 of the round
    sphere (the error falls with the square of the quad size: about 7/255 at the default 32 x 64 for the spot)."""
    sphere = M.uv_sphere(tuple(SPHERE_C), SPHERE_R, 128, 256, M.Surface(tuple(COLOR), KA, KD, KS, EXP))
    img, rig = render_frame(LIGHTS[name], sphere, SPHERE_CAM)
    covered, points, normals = sphere_hits()
    assert covered.sum() > 0.2 * W * H
    ref = reference_image(rig, points, normals, SPHERE_CAM.eye)
    err = np.abs(img[covered] - ref).max()
    assert err <= TOL, f"{name}: max deviation {err * 255:.2f}/255"
    assert ref.max() > (AMBIENT * KA * COLOR).max() + 0.1


@pytest.mark.parametrize("change", [dict(exponent=EXP / 2), dict(kd=KD * 0.9), dict(ka=0.0)])
def test_a_changed_reference_is_caught(change):
    """The comparison can fail: a reference with another exponent, diffuse or ambient coefficient is off by more
    than 1/255 somewhere in the frame."""
    img, rig = render_frame(LIGHTS["all"])
    covered, points = plane_hits()
    ref = reference_image(rig, points, **change)
    assert np.abs(img[covered] - ref).max() > 2 * TOL


def test_reference_refuses_a_gobo():
    spot = SpotLight(gobo=np.ones((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match="gobo"):
        blinn_phong(np.zeros((1, 3)), [[0.0, 1.0, 0.0]], CAM.eye, LightRig([spot]), COLOR)
