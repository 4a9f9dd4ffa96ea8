"""Shadow maps vs exact ray casting: a sphere above a plane under a directional light; alpha-tested holes
let light through in the shadow pass and show what is behind in the camera pass."""
import numpy as np
import pytest

from render import mesh as M
from render.camera import Camera
from render.lights import DirectionalLight, LightRig, PointLight, SpotLight
from render.material import plain_material
from render_testutil import get_renderer

W, H = 160, 120
AMB = 0.2
CENTER, RADIUS = np.array([0.2, 1.0, -0.1]), 0.5
SUN = np.array([-0.45, -1.0, -0.3])
L = -SUN / np.linalg.norm(SUN)
CAM = Camera((0.9, 4.2, 3.2), (0.4, 0.0, 0.3), fov_deg=50)


def ray_sphere(o, d, c, r):
    """Smallest t > 0 of the ray o + t d (d unit) on the sphere, its miss distance (<0 = inside), or None."""
    oc = o - c
    b = np.dot(oc, d)
    disc = b * b - (np.dot(oc, oc) - r * r)
    miss = np.sqrt(max(np.dot(oc, oc) - b * b, 0.0)) - r     # closest approach of the line − r
    if disc < 0:
        return None, miss
    t = -b - np.sqrt(disc)
    return (t if t > 1e-9 else None), miss


def scene(r):
    plane = M.quad_mesh((-3.0, 0.0, 3.0), (6.0, 0.0, 0.0), (0.0, 0.0, -6.0), 8, M.Surface((1.0, 1.0, 1.0), 1.0, 1.0, 0.0))
    sph = M.uv_sphere(CENTER, RADIUS, 48, 96, M.Surface((1.0, 1.0, 1.0), 1.0, 1.0, 0.0))
    r.set_meshes([plane, sph])
    r.set_material(plain_material())


@pytest.mark.parametrize("pcf", [1, 9, 16])
def test_sphere_shadow_matches_ray_casting_without_acne(pcf):
    r = get_renderer(W, H, shadow_size=1024, pcf=pcf, sky_reflection=0.0)
    scene(r)
    r.render(CAM, LightRig([DirectionalLight(tuple(SUN), (1.0, 1.0, 1.0), 1.0)], (AMB, AMB, AMB)))
    img = r.image.to_numpy()[..., 0]
    texel = 2 * max(r.shadow.cameras[0].half_width, r.shadow.cameras[0].half_height) / 1024
    margin = texel * (2.0 + (r.settings.pcf_radius if pcf == 16 else 1.0))
    n_plane = differ = acne = sphere_lit = 0
    for px in range(W):
        for py in range(H):
            o, d = CAM.ray(px, py, W, H)
            ts, _ = ray_sphere(o, d, CENTER, RADIUS)
            tp = -o[1] / d[1] if d[1] < 0 else None
            if ts is not None and (tp is None or ts < tp):          # the sphere is what the pixel shows
                n = (o + ts * d - CENTER) / RADIUS
                if np.dot(n, L) > 0.2:                              # convex: lit iff N·L > 0
                    sphere_lit += 1
                    if img[px, py] < AMB + 0.5 * np.dot(n, L):
                        acne += 1
                continue
            if tp is None:
                continue
            p = o + tp * d
            if max(abs(p[0]), abs(p[2])) > 2.95:
                continue
            n_plane += 1
            hit, miss = ray_sphere(p, L, CENTER, RADIUS)
            exact_shadow = hit is not None
            shadowed = img[px, py] < AMB + 0.5 * L[1]               # halfway between shadow and lit
            differ += exact_shadow != shadowed
            if shadowed and not exact_shadow and miss > margin:     # clearly lit, N·L = L_y > 0.2
                acne += 1
    assert n_plane > 5000 and sphere_lit > 300
    assert differ / n_plane <= 0.01, f"{differ}/{n_plane} plane pixels classified differently"
    assert acne == 0
    # a real shadow is there (the test can fail)
    assert (img < AMB + 0.05).sum() > 300


def test_spot_and_point_lights_cast_shadows():
    """The sphere's shadow from a spot light (perspective map) and a point light (cube map)."""
    top = CENTER + np.array([0.0, 1.6, 0.0])
    for light in (SpotLight(tuple(top), (0.0, -1.0, 0.0), 30.0, 50.0, (1, 1, 1), 1.0),
                  PointLight(tuple(top), (1, 1, 1), 1.0, attenuation=(1.0, 0.0, 0.0))):
        r = get_renderer(W, H, shadow_size=512, pcf=1, sky_reflection=0.0)
        scene(r)
        r.render(CAM, LightRig([light], (AMB, AMB, AMB)))
        img = r.image.to_numpy()[..., 0]
        checked = wrong = 0
        for px in range(0, W, 2):
            for py in range(0, H, 2):
                o, d = CAM.ray(px, py, W, H)
                if d[1] >= 0 or ray_sphere(o, d, CENTER, RADIUS)[0] is not None:
                    continue
                p = o - o[1] / d[1] * d
                if max(abs(p[0]), abs(p[2])) > 1.2:
                    continue
                lv = top - p
                dist = np.linalg.norm(lv)
                hit, miss = ray_sphere(p, lv / dist, CENTER, RADIUS)
                if abs(miss) < 0.03:
                    continue                                        # the penumbra band
                lit_value = AMB + lv[1] / dist
                if light.kind == 2:
                    ang = np.degrees(np.arccos(lv[1] / dist))
                    if ang > 29:
                        continue
                checked += 1
                shadowed = img[px, py] < (AMB + lit_value) / 2
                wrong += shadowed != (hit is not None)
        assert checked > 300
        assert wrong <= 0.01 * checked, (type(light).__name__, wrong, checked)


def hole_mask(n=64):
    m = np.ones((n, n), np.float32)
    m[n // 4: n // 2, n // 4: 3 * n // 4] = 0.0      # a hole (image rows n/4..n/2 = upper half)
    return m


@pytest.mark.parametrize("kind", ["masked-quad", "cloth"])
def test_light_passes_through_alpha_tested_hole(kind):
    """A cloth 1 m above a blue ground with a hole in its mask: (a) the pixels that look through the hole
    show the ground, (b) the ground under the hole (along the light) is lit, around it is in the shadow."""
    sun = np.array([-0.15, -1.0, -0.1])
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
        from sim.cloth import Cloth

        nx = ny = 33
        s, t = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny), indexing="ij")
        x = corner + s[..., None] * eu + t[..., None] * ev
        cloth = Cloth(nx, ny, x.astype(np.float32))
        cloth.set_mask(mask)
        r.set_meshes([ground], cloth=cloth, cloth_surface=red)
    r.set_material(plain_material())
    r.render(cam, LightRig([DirectionalLight(tuple(sun), (1.0, 1.0, 1.0), 1.0)], (AMB, AMB, AMB)))
    img = r.image.to_numpy()

    def in_hole(p, margin=0.06):
        """Is the point of the cloth plane (y = 1) inside the hole of the mask (uv, with a margin)?"""
        u, v = (p[0] - corner[0]) / 2.0, (corner[2] - p[2]) / 2.0
        # mask rows n/4..n/2 from the top = v in (1 − 1/2, 1 − 1/4); cols n/4..3n/4 = u in (1/4, 3/4)
        return 0.25 + margin < u < 0.75 - margin and 0.5 + margin < v < 0.75 - margin

    def on_cloth(p, margin=0.06):
        u, v = (p[0] - corner[0]) / 2.0, (corner[2] - p[2]) / 2.0
        return margin < u < 1 - margin and margin < v < 1 - margin and not in_hole(p, -margin)

    through = lit_under_hole = shadow_around = 0
    lit = AMB + l[1]
    for px in range(W):
        for py in range(H):
            o, d = cam.ray(px, py, W, H)
            pc = o + (1.0 - o[1]) / d[1] * d          # where the ray crosses the cloth plane
            pg = o - o[1] / d[1] * d                  # ... and the ground
            up = pg + (1.0 / l[1]) * l                # where the light ray of the ground point crosses y = 1
            if in_hole(pc):
                through += 1
                assert img[px, py, 0] == 0.0 and img[px, py, 2] > 0, "a hole pixel shows the cloth"
                if in_hole(up):
                    lit_under_hole += 1
                    assert abs(img[px, py, 2] - lit) < 0.02, f"ground under the hole is not lit {px} {py} {img[px, py]} {lit}"
                elif on_cloth(up):
                    shadow_around += 1
                    assert abs(img[px, py, 2] - AMB) < 0.02, "ground in the cloth's shadow is lit"
    assert through > 100 and lit_under_hole > 50 and shadow_around > 10
