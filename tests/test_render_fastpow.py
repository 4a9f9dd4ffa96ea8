"""The shading's polynomial power (render/fastpow.py: x^e for x in [0, 1], the Blinn-Phong lobe of eq. 2.8)
against float64 `x**e`, and the lights that are off: left out of the shading kernel, they change no pixel."""
import numpy as np
import taichi as ti

from clothlab.render.fastpow import pow01
from clothlab.render.lights import DirectionalLight, LightRig
from clothlab.render.material import plain_material
from clothlab.render import mesh as M
from clothlab.render.camera import Camera
from render_testutil import get_renderer

N = 4096


def _pow01(xs, es):
    x = ti.field(ti.f32, shape=len(xs))
    e = ti.field(ti.f32, shape=len(xs))
    out = ti.field(ti.f32, shape=len(xs))
    x.from_numpy(xs.astype(np.float32))
    e.from_numpy(es.astype(np.float32))

    @ti.kernel
    def run():
        for i in x:
            out[i] = pow01(x[i], e[i])

    run()
    return out.to_numpy().astype(np.float64)


def test_pow01_matches_float64_pow():
    rng = np.random.default_rng(3)
    xs = np.concatenate([rng.uniform(0.0, 1.0, N), 1.0 - rng.uniform(0.0, 1e-3, N), rng.uniform(0.0, 1e-3, N)])
    es = np.exp(rng.uniform(np.log(0.5), np.log(512.0), len(xs)))
    xs32, es32 = xs.astype(np.float32).astype(np.float64), es.astype(np.float32).astype(np.float64)
    ref = xs32 ** es32
    got = _pow01(xs, es)
    t = np.abs(es32 * np.log2(np.maximum(xs32, 1e-300)))
    near = t <= 20                                      # results down to 2^-20: what an 8-bit image can show
    assert near.sum() > N
    rel = np.abs(got[near] - ref[near]) / ref[near]
    assert rel.max() < 4e-6, rel.max()
    assert np.all(np.abs(got - ref) <= 2e-5 * ref + 2.0 ** -120)     # smaller results: never far off either


def test_pow01_edge_values():
    xs = np.array([0.0, 0.0, 1.0, 1.0, 0.5, 0.25, 0.7])
    es = np.array([3.0, 0.0, 7.5, 0.0, 1.0, 0.5, 0.0])
    got = _pow01(xs, es)
    assert got[0] == 0.0 and got[1] == 1.0 and got[2] == 1.0 and got[3] == 1.0 and got[6] == 1.0
    assert abs(got[4] - 0.5) < 1e-7 and abs(got[5] - 0.5) < 1e-7


def test_a_light_that_is_off_changes_no_pixel():
    """The moon by day (intensity 0) is not compiled into the shading kernel: the image is bit for bit the one
    without it, and switching it on changes the image."""
    cam = Camera((0.3, 2.6, 2.2), (0.0, 0.0, -0.2), fov_deg=50.0)
    sun = DirectionalLight(direction=(-0.3, -1.0, -0.2), intensity=1.0)
    moon = DirectionalLight(direction=(0.4, -1.0, 0.3), color=(0.6, 0.7, 1.0), intensity=0.0)
    r = get_renderer(64, 48, shadow_size=256)
    r.set_meshes([M.quad_mesh((-2.0, 0.0, 2.0), (4.0, 0.0, 0.0), (0.0, 0.0, -4.0), 4,
                              M.Surface((0.8, 0.6, 0.4), 0.5, 0.9, 0.6, 24.0))])
    r.set_material(plain_material())
    images = []
    for lights in ([sun], [sun, moon], [sun, DirectionalLight(**{**moon.__dict__, "intensity": 0.5})]):
        r.render(cam, LightRig(lights, (0.1, 0.12, 0.15)))
        images.append(r.image.to_numpy().copy())
    assert np.array_equal(images[0], images[1])
    assert not np.array_equal(images[0], images[2])
