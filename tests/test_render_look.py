"""The look beyond the thesis, each held to its measure: shadows without acne and without peter-panning,
the cloth's far side lit by translucency and the hemisphere ambient (eq. 2.10a, 2.10b; the thesis switch
gives eq. 2.10 back), no black render for lamp-only and night scenes, and anti-aliased edges against a
4×4 supersampled render of the same frame."""
import dataclasses

import numpy as np
import pytest

from clothlab.render import mesh as M
from clothlab.render.camera import Camera
from clothlab.render.lights import DirectionalLight, LightRig
from clothlab.render.material import plain_material
from clothlab.render.settings import RenderSettings
from render_testutil import drape, get_renderer

W, H = 128, 96
TOL = 1.0 / 255


def pixel_rays(cam, w, h):
    """Eye and unit ray directions (w, h, 3), [px, py] with py up (= Camera.ray)."""
    r, u, f = cam.basis()
    t = np.tan(np.radians(cam.fov_deg) / 2)
    px, py = np.meshgrid(np.arange(w), np.arange(h), indexing="ij")
    d = (f + ((2.0 * (px + 0.5) / w - 1.0) * t * w / h)[..., None] * r
         + ((2.0 * (py + 0.5) / h - 1.0) * t)[..., None] * u)
    return np.asarray(cam.eye, float), d / np.linalg.norm(d, axis=-1, keepdims=True)


def sphere_acne(pcf, shadow_size, sun=(-0.8, -0.45, -0.4), **settings):
    """A sphere alone under the sun: (pixels of it where n·l > 0.1, how many of those are shadowed). It is
    convex: nothing can shadow its lit side."""
    center, radius = np.array([0.0, 1.0, 0.0]), 0.6
    sun = np.asarray(sun, float)
    l = -sun / np.linalg.norm(sun)
    cam = Camera((0.4, 1.6, 2.6), tuple(center), fov_deg=40)
    amb = 0.1
    r = get_renderer(W, H, shadow_size=shadow_size, pcf=pcf, sky_reflection=0.0, antialias="off",
                     ambient_model="constant", **settings)
    r.set_meshes([M.uv_sphere(tuple(center), radius, 48, 96, M.Surface((1.0, 1.0, 1.0), 1.0, 1.0, 0.0))])
    r.set_material(plain_material())
    r.render(cam, LightRig([DirectionalLight(tuple(sun), (1.0, 1.0, 1.0), 1.0)], (amb, amb, amb)))
    img = r.image.to_numpy()[..., 0]
    o, d = pixel_rays(cam, W, H)
    oc = o - center
    b = np.sum(oc * d, -1)
    disc = b * b - (np.dot(oc, oc) - radius ** 2)
    t = -b - np.sqrt(np.maximum(disc, 0))
    n = (o + t[..., None] * d - center) / radius
    nl = np.sum(n * l, -1)
    lit = (disc > 0) & (nl > 0.1)
    return lit.sum(), np.sum(lit & (img < amb + 0.5 * nl))


@pytest.mark.parametrize("pcf,shadow_size", [(1, 512), (16, 512), (1, 2048)])
def test_lit_sphere_alone_shows_no_acne(pcf, shadow_size):
    """No shadowed pixel on a lit sphere's side where n·l > 0.1, at the default bias, under a low and a high sun;
    without a bias it is speckled (the test can fail)."""
    for sun in ((-0.8, -0.45, -0.4), (0.3, -1.0, -0.2)):
        n_lit, acne = sphere_acne(pcf, shadow_size, sun)
        assert n_lit > 1000 and acne == 0, f"{acne} acne pixels of {n_lit}"
    assert sphere_acne(pcf, shadow_size, bias_const=0.0, bias_slope=0.0, bias_normal=0.0)[1] > 20


def contact_scene(pcf=1, **settings):
    """A cloth leaning on the ground (its low edge 5 mm above it, the collision tolerance, along z = 0, rising
    to 0.6 m at z = −1.2), the sun in front of it, a camera looking under it from behind; the image, each pixel's
    ground pixels, the distance from each along l to the cloth (numpy ray cast; inf: the sun reaches it), the
    ground pixels clear of the shadow by a margin, and l."""
    from clothlab.app.scene.world_view import cloth_fields
    from clothlab.sim.cloth import Cloth

    sun = np.array([0.15, -0.8, -0.6])
    l = -sun / np.linalg.norm(sun)
    cam = Camera((0.4, 0.45, -2.6), (0.0, 0.0, -0.1), fov_deg=45)
    corner, eu, ev = np.array([-1.0, 0.005, 0.0]), np.array([2.0, 0.0, 0.0]), np.array([0.0, 0.595, -1.2])
    n = 17
    s_, t_ = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    x = corner + s_[..., None] * eu + t_[..., None] * ev
    ground = M.quad_mesh((-3.0, 0.0, 3.0), (6.0, 0.0, 0.0), (0.0, 0.0, -6.0), 8, M.Surface((1.0, 1.0, 1.0), 1.0, 1.0, 0.0))
    r = get_renderer(W, H, shadow_size=1024, pcf=pcf, sky_reflection=0.0, antialias="off", ambient_model="constant",
                     translucency=0.0, **settings)
    r.set_meshes([ground], cloth=cloth_fields(Cloth(n, n, x.astype(np.float32))),
                 cloth_surface=M.Surface((0.9, 0.2, 0.2), 1.0, 1.0, 0.0, textured=False, two_sided=True))
    r.set_material(plain_material())
    rig = LightRig([DirectionalLight(tuple(sun), (1.0, 1.0, 1.0), 1.0)], (0.1, 0.1, 0.1))
    r.render(cam, rig)
    img = r.image.to_numpy()[..., 2]                  # blue: the white ground's, the red cloth has little
    o, d = pixel_rays(cam, W, H)
    tg = np.where(d[..., 1] < 0, -o[1] / np.minimum(d[..., 1], -1e-12), np.inf)
    p = o + np.where(np.isfinite(tg), tg, 0)[..., None] * d        # where the pixel's ray meets the ground
    # distance along l from p to the cloth's plane, inside the sheet
    nrm = np.cross(eu, ev)
    tl = np.sum((corner - p) * nrm, -1) / np.dot(l, nrm)
    q = p + tl[..., None] * l - corner
    u, v = q @ eu / np.dot(eu, eu), q @ ev / np.dot(ev, ev)
    inside = (u > 0.02) & (u < 0.98) & (v > 0) & (v < 1)
    # the ground pixels that see the ground (not the cloth in front of them: the cloth plane is farther)
    tc = np.sum((corner - o) * nrm, -1) / np.sum(d * nrm, -1)
    qc = o + tc[..., None] * d - corner
    uc, vc = qc @ eu / np.dot(eu, eu), qc @ ev / np.dot(ev, ev)
    sees_ground = np.isfinite(tg) & ~((tc > 0) & (tc < tg) & (uc > -0.02) & (uc < 1.02) & (vc > -0.02) & (vc < 1.02))
    dist = np.where(inside & (tl > 0), tl, np.inf)
    clear = sees_ground & ~((u > -0.1) & (u < 1.1) & (v > -0.1) & (v < 1.1) & (tl > -0.05))   # far from the shadow
    return img, sees_ground, dist, clear, l


@pytest.mark.parametrize("pcf", [1, 16])
def test_contact_shadow_of_a_cloth_on_the_ground_stays_attached(pcf):
    """Where the cloth touches the ground the shadow goes right up to the contact: every ground pixel whose
    ray to the sun meets the cloth between 1.5 and 4 cm away is in shadow (no peter-panning; the map's texel
    is 6 mm), and the ground clear of the shadow is lit (no acne), at the default bias. A bias of 9 texels
    leaves a gap (the test can fail)."""
    img, ground, dist, lit, l = contact_scene(pcf)
    near = ground & (dist > 0.015) & (dist < 0.04)
    assert near.sum() > 30 and lit.sum() > 500, (near.sum(), lit.sum())
    half = 0.1 + 0.5 * l[1]                           # halfway between ambient only and sunlit
    assert np.all(img[near] < half), f"{np.sum(img[near] >= half)} of {near.sum()} contact pixels lit"
    assert np.all(img[lit] > half), f"{np.sum(img[lit] <= half)} acne pixels on the lit ground"
    img, ground, dist, _, l = contact_scene(pcf, bias_const=9.0)
    assert np.mean(img[ground & (dist > 0.015) & (dist < 0.04)] < half) < 0.9     # a large bias detaches it


def two_sided_quad_render(settings, rig):
    cloth = M.Surface((0.8, 0.6, 0.5), 1.0, 1.0, 0.0, two_sided=True)
    quad = M.quad_mesh((-1.5, 1.0, 1.5), (3.0, 0.0, 0.0), (0.0, 0.0, -3.0), 4, cloth)
    r = get_renderer(W, H, shadow_size=512, sky_reflection=0.0, antialias="off", **settings)
    r.set_meshes([quad])
    r.set_material(plain_material())
    px = {}
    for side, eye in (("front", (0.3, 2.6, 1.2)), ("back", (0.3, -0.6, 1.2))):
        r.render(Camera(eye, (0.0, 1.0, 0.0), fov_deg=40), rig)
        px[side] = r.image.to_numpy()[W // 2, H // 2].copy()
    return px


def test_back_face_is_dim_not_black_and_the_thesis_switch_gives_eq_2_10():
    """Sun from above on a two-sided sheet: the side away from the sun gets I_ground (eq. 2.10a) plus τ of the
    diffuse light (eq. 2.10b) and is at least a fifth as bright as the sunny side; with the thesis's model it
    is I_A ⊗ T alone (eq. 2.10), as before."""
    T = np.array([0.8, 0.6, 0.5])
    sun = DirectionalLight((0.2, -1.0, -0.3), (1.0, 1.0, 1.0), 1.0)
    nl = -sun.direction[1] / np.linalg.norm(sun.direction)
    amb, sky, ground = np.array([0.2] * 3), np.array([0.25, 0.3, 0.35]), np.array([0.12, 0.11, 0.1])
    rig = LightRig([sun], tuple(amb), sky_ambient=tuple(sky), ground_ambient=tuple(ground))
    tau = 0.3
    new = two_sided_quad_render({"translucency": tau, "ambient_model": "hemisphere"}, rig)
    assert np.abs(new["front"] - (sky + nl) * T).max() <= TOL                  # n = up: I_A = I_sky
    assert np.abs(new["back"] - (ground + tau * nl) * T).max() <= TOL          # n = down: I_ground + τ n·l
    assert new["back"].mean() >= 0.2 * new["front"].mean()
    th = RenderSettings().thesis()
    old = two_sided_quad_render({"translucency": th.translucency, "ambient_model": th.ambient_model}, rig)
    assert np.abs(old["front"] - (amb + nl) * T).max() <= TOL
    assert np.abs(old["back"] - amb * T).max() <= TOL                          # eq. 2.10: ambient only


@pytest.mark.parametrize("light,hour", [("point", 15.0), ("spot", 15.0), ("sun", 0.5)])
def test_lamp_only_and_night_renders_are_not_black(light, hour):
    """The drape lit by its lantern alone, its flashlight alone, and the moon at night: the objects' mean
    brightness is at least 0.08 (linear), and the sky is no bright day sky over them."""
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.app.scene.scene_render import camera_for, lights_for, settings_for_scene

    world, r, cam, _ = drape(W, H, light, 1, 60)
    st = dataclasses.replace(settings_for_scene(load_scene("drape", res=16)), light=light, time_of_day=hour)
    rig = lights_for(load_scene("drape", res=16), st)
    r.settings = dataclasses.replace(r.settings, time_of_day=hour)
    r.render(cam, rig)
    img = r.image.to_numpy()
    r.settings = dataclasses.replace(r.settings, output="depth")
    r.render(cam, rig)
    dep = r.image.to_numpy()
    r.settings = dataclasses.replace(r.settings, output="color")
    geo = dep[..., 0] == dep[..., 2]
    sky = img[~geo].mean()
    assert geo.sum() > 0.3 * W * H and (~geo).sum() > 0.05 * W * H
    assert img[geo].mean() >= 0.08, f"objects' mean {img[geo].mean():.3f}"
    assert sky < 0.2 and sky < 2.0 * img[geo].mean(), f"sky {sky:.3f} over objects {img[geo].mean():.3f}"


def test_antialiasing_halves_the_edge_error_of_a_4x4_supersampled_frame():
    """The drape at 320×180 against the renderer's own 1280×720 frame box-filtered 4×4: on the pixels an object
    edge crosses (a depth jump > 5 % between neighbouring samples), the mean error with the coverage
    samples is at most half the error of one sample per pixel."""
    w, h = 320, 180
    world, r4, cam, rig = drape(4 * w, 4 * h, "sun", 1, 60)
    r4.settings = dataclasses.replace(r4.settings, antialias="off")
    r4.render(cam, rig)
    ref = r4.pixels().reshape(h, 4, w, 4, 3).mean((1, 3))
    r4.settings = dataclasses.replace(r4.settings, output="depth")
    r4.render(cam, rig)
    dep = r4.pixels()
    r4.settings = dataclasses.replace(r4.settings, output="color", antialias="edges")
    d = np.where(dep[..., 0] == dep[..., 2], dep[..., 0], 10.0)
    jx = np.abs(np.diff(d, axis=1)) > 0.05 * np.minimum(d[:, 1:], d[:, :-1])
    jy = np.abs(np.diff(d, axis=0)) > 0.05 * np.minimum(d[1:], d[:-1])
    jx[:, 3::4] = False
    jy[3::4] = False                                   # jumps inside one 4×4 block only
    j = np.zeros(d.shape, bool)
    j[:, :-1] |= jx
    j[:-1] |= jy
    edge = j.reshape(h, 4, w, 4).any((1, 3)) & (d.reshape(h, 4, w, 4).min((1, 3)) < 10.0 / cam.far)
    assert edge.sum() > 300
    from clothlab.app.scene.world_view import bind_world

    err = {}
    for aa in ("off", "edges"):
        r = get_renderer(w, h, shadow_size=512, pcf=1, light="sun", antialias=aa)
        bind_world(r, world)
        r.render(cam, rig)
        err[aa] = np.abs(r.pixels() - ref).mean(-1)[edge].mean()
    assert err["off"] > 0.01                           # the edges are really jagged without it
    assert err["edges"] <= 0.5 * err["off"], err


@pytest.mark.parametrize("field,value", [("translucency", 1.5), ("ambient_model", "sky"), ("antialias", "msaa"),
                                         ("bias_normal", -1.0)])
def test_bad_look_fields_in_a_scene_are_refused_naming_the_field(field, value):
    from types import SimpleNamespace

    from clothlab.app.errors import UserError
    from clothlab.app.scene.scene_render import settings_for_scene

    scene = SimpleNamespace(raw={"render": {field: value}}, path="look.toml", name="look")
    with pytest.raises(UserError, match=field) as e:
        settings_for_scene(scene)
    assert "look.toml" in str(e.value)
    ok = settings_for_scene(SimpleNamespace(raw={"render": {"translucency": 0.0, "ambient_model": "constant",
                                                            "antialias": "off"}}, path="ok.toml", name="ok"))
    assert (ok.translucency, ok.ambient_model, ok.antialias) == (0.0, "constant", "off")
