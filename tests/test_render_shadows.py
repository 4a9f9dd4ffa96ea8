"""Shadow maps vs exact ray casting: a sphere above a plane under a directional light; alpha-tested holes
let light through in the shadow pass and show what is behind in the camera pass."""
import numpy as np
import pytest

from clothlab.render import mesh as M
from clothlab.render.camera import Camera
from clothlab.render.lights import DirectionalLight, LightRig, PointLight, SpotLight
from clothlab.render.material import plain_material
from render_testutil import get_renderer

W, H = 128, 96
AMB = 0.2
CENTER, RADIUS = np.array([0.2, 1.0, -0.1]), 0.5
SUN = np.array([-0.45, -1.0, -0.3])
L = -SUN / np.linalg.norm(SUN)
CAM = Camera((0.9, 4.2, 3.2), (0.4, 0.0, 0.3), fov_deg=50)


def camera_rays(cam):
    """Eye and unit directions (W, H, 3) through all pixel centres, [px, py] with py up (= Camera.ray)."""
    r, u, f = cam.basis()
    t = np.tan(np.radians(cam.fov_deg) / 2)
    px, py = np.meshgrid(np.arange(W), np.arange(H), indexing="ij")
    sx = (2.0 * (px + 0.5) / W - 1.0) * t * W / H
    sy = (2.0 * (py + 0.5) / H - 1.0) * t
    d = f + sx[..., None] * r + sy[..., None] * u
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o, d0 = cam.ray(7, H - 1 - 5, W, H)      # (field index 5 counts up, Camera.ray's rows down)
    assert np.allclose(d[7, 5], d0)
    return np.asarray(o, float), d


def ray_sphere(o, d, c, r):
    """Per ray (d unit, arrays (..., 3)): nearest t > 0 on the sphere (inf if none) and the miss distance
    of the ray's line (closest approach − r; < 0 = the line enters the sphere)."""
    oc = o - c
    b = np.sum(oc * d, -1)
    cc = np.sum(oc * oc, -1)
    disc = b * b - (cc - r * r)
    miss = np.sqrt(np.maximum(cc - b * b, 0.0)) - r
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0) & (t > 1e-9), t, np.inf), miss


def scene(r):
    plane = M.quad_mesh((-3.0, 0.0, 3.0), (6.0, 0.0, 0.0), (0.0, 0.0, -6.0), 8, M.Surface((1.0, 1.0, 1.0), 1.0, 1.0, 0.0))
    sph = M.uv_sphere(CENTER, RADIUS, 48, 96, M.Surface((1.0, 1.0, 1.0), 1.0, 1.0, 0.0))
    r.set_meshes([plane, sph])
    r.set_material(plain_material())


@pytest.mark.parametrize("pcf", [1, 9, 16])
def test_sphere_shadow_matches_ray_casting_without_acne(pcf):
    r = get_renderer(W, H, shadow_size=1024, pcf=pcf, sky_reflection=0.0, antialias="off")  # per pixel
    scene(r)
    r.render(CAM, LightRig([DirectionalLight(tuple(SUN), (1.0, 1.0, 1.0), 1.0)], (AMB, AMB, AMB)))
    img = r.image.to_numpy()[..., 0]
    texel = 2 * max(r.shadow.cameras[0].half_width, r.shadow.cameras[0].half_height) / 1024
    margin = texel * (2.0 + (r.settings.pcf_radius if pcf == 16 else 1.0))
    o, d = camera_rays(CAM)
    ts, _ = ray_sphere(o, d, CENTER, RADIUS)
    tp = np.where(d[..., 1] < 0, -o[1] / np.minimum(d[..., 1], -1e-12), np.inf)
    on_sphere = np.isfinite(ts) & (ts < tp)
    # the sphere's lit side (convex: lit iff N·L > 0) must not be shadowed (self-shadowing acne)
    n = (o + ts[..., None] * d - CENTER) / RADIUS
    nl = np.sum(np.where(on_sphere[..., None], n, 0) * L, -1)
    sphere_lit = on_sphere & (nl > 0.2)
    acne = np.sum(sphere_lit & (img < AMB + 0.5 * nl))
    p = o + np.where(np.isfinite(tp), tp, 0)[..., None] * d
    on_plane = ~on_sphere & np.isfinite(tp) & (np.maximum(abs(p[..., 0]), abs(p[..., 2])) < 2.95)
    hit, miss = ray_sphere(p, np.broadcast_to(L, p.shape), CENTER, RADIUS)
    exact_shadow = np.isfinite(hit)
    shadowed = img < AMB + 0.5 * L[1]                        # halfway between shadow and lit
    n_plane = on_plane.sum()
    differ = np.sum(on_plane & (exact_shadow != shadowed))
    acne += np.sum(on_plane & shadowed & ~exact_shadow & (miss > margin))   # clearly lit, N·L = L_y > 0.2
    assert n_plane > 4000 and sphere_lit.sum() > 200
    assert differ / n_plane <= 0.01, f"{differ}/{n_plane} plane pixels classified differently"
    assert acne == 0
    assert np.sum(on_plane & exact_shadow) > 100          # a real shadow is there (the test can fail)


def test_spot_and_point_lights_cast_shadows():
    """The sphere's shadow from a spot light (perspective map) and a point light (cube map)."""
    top = CENTER + np.array([0.0, 1.6, 0.0])
    o, d = camera_rays(CAM)
    tp = np.where(d[..., 1] < 0, -o[1] / np.minimum(d[..., 1], -1e-12), np.inf)
    p = o + np.where(np.isfinite(tp), tp, 0)[..., None] * d
    lv = top - p
    dist = np.linalg.norm(lv, axis=-1)
    hit, miss = ray_sphere(p, lv / dist[..., None], CENTER, RADIUS)
    exact = np.isfinite(hit)
    lit_value = AMB + lv[..., 1] / dist
    ang = np.degrees(np.arccos(np.clip(lv[..., 1] / dist, -1, 1)))
    ts, _ = ray_sphere(o, d, CENTER, RADIUS)
    base = np.isfinite(tp) & ~np.isfinite(ts) & (np.maximum(abs(p[..., 0]), abs(p[..., 2])) < 1.2) & (abs(miss) > 0.03)
    for light in (SpotLight(tuple(top), (0.0, -1.0, 0.0), 30.0, 50.0, (1, 1, 1), 1.0),
                  PointLight(tuple(top), (1, 1, 1), 1.0, attenuation=(1.0, 0.0, 0.0))):
        r = get_renderer(W, H, shadow_size=1024, pcf=1, sky_reflection=0.0)
        scene(r)
        r.render(CAM, LightRig([light], (AMB, AMB, AMB)))
        img = r.image.to_numpy()[..., 0]
        sel = base & (ang < 29) if light.kind == 2 else base
        shadowed = img < (AMB + lit_value) / 2
        wrong = np.sum(sel & (shadowed != exact))
        assert sel.sum() > 300 and np.sum(sel & exact) > 30
        assert wrong <= 0.01 * sel.sum(), (type(light).__name__, wrong, sel.sum())


def hole_mask(n=64):
    m = np.ones((n, n), np.float32)
    m[n // 4: n // 2, n // 4: 3 * n // 4] = 0.0      # a hole (image rows n/4..n/2 = upper half)
    return m


@pytest.mark.parametrize("kind", ["masked-quad", "cloth"])
def test_light_passes_through_alpha_tested_hole(kind):
    """A cloth 1 m above a blue ground with a hole in its mask: (a) the pixels that look through the hole
    show the ground, (b) the ground under the hole (along the light) is lit, around it is in the shadow."""
    sun = np.array([-0.1, -1.0, -0.5])
    l = -sun / np.linalg.norm(sun)
    cam = Camera((0.3, 3.5, 1.6), (0.0, 0.6, 0.0), fov_deg=50)
    ground = M.quad_mesh((-3.0, 0.0, 3.0), (6.0, 0.0, 0.0), (0.0, 0.0, -6.0), 8,
                         M.Surface((0.0, 0.0, 1.0), 1.0, 1.0, 0.0))
    r = get_renderer(W, H, shadow_size=1024, pcf=1, sky_reflection=0.0)
    mask = hole_mask()
    red = M.Surface((1.0, 0.0, 0.0), 1.0, 1.0, 0.0, masked=True, two_sided=True)
    corner, eu, ev = np.array([-1.0, 1.0, 1.0]), np.array([2.0, 0.0, 0.0]), np.array([0.0, 0.0, -2.0])
    if kind == "masked-quad":
        r.set_meshes([M.quad_mesh(corner, eu, ev, 8, red), ground])
        r.set_mask(mask)
    else:
        from clothlab.app.scene.world_view import cloth_fields
        from clothlab.sim.cloth import Cloth

        nx = ny = 33
        s, t = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny), indexing="ij")
        x = corner + s[..., None] * eu + t[..., None] * ev
        cloth = Cloth(nx, ny, x.astype(np.float32))
        cloth.set_mask(mask)
        r.set_meshes([ground], cloth=cloth_fields(cloth), cloth_surface=red)
    r.set_material(plain_material())
    r.render(cam, LightRig([DirectionalLight(tuple(sun), (1.0, 1.0, 1.0), 1.0)], (AMB, AMB, AMB)))
    img = r.image.to_numpy()

    def uv_of(p):
        return (p[..., 0] - corner[0]) / 2.0, (corner[2] - p[..., 2]) / 2.0

    def in_hole(p, margin=0.06):
        """Is the point of the cloth plane (y = 1) inside the hole of the mask (uv, with a margin)?
        Mask rows n/4..n/2 from the top = v in (1/2, 3/4); columns n/4..3n/4 = u in (1/4, 3/4)."""
        u, v = uv_of(p)
        return (0.25 + margin < u) & (u < 0.75 - margin) & (0.5 + margin < v) & (v < 0.75 - margin)

    def on_cloth(p, margin=0.06):
        u, v = uv_of(p)
        return (margin < u) & (u < 1 - margin) & (margin < v) & (v < 1 - margin) & ~in_hole(p, -margin)

    o, d = camera_rays(cam)
    pc = o + ((1.0 - o[1]) / d[..., 1])[..., None] * d        # where the ray crosses the cloth plane
    pg = o + (-o[1] / d[..., 1])[..., None] * d               # ... and the ground
    up = pg + (1.0 / l[1]) * l                                # where the light ray of that ground point crosses y = 1
    lit = AMB + l[1]
    through = in_hole(pc)
    assert np.all(img[through, 0] == 0.0) and np.all(img[through, 2] > 0), "a hole pixel shows the cloth"
    under = through & in_hole(up)
    assert np.all(abs(img[under, 2] - lit) < 0.02), "ground under the hole is not lit"
    around = through & on_cloth(up)
    assert np.all(abs(img[around, 2] - AMB) < 0.02), "ground in the cloth's shadow is lit"
    assert through.sum() > 100 and under.sum() > 25 and around.sum() > 10
