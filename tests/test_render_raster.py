"""Rasterizer contracts: the depth test, perspective-correct interpolation, cameras, cloth tangent frames."""
import numpy as np

from clothlab.render import mesh as M
from clothlab.render.camera import Camera, OrthoCamera
from clothlab.render.lights import LightRig
from clothlab.render.material import plain_material
from render_testutil import get_renderer

W, H = 128, 96


def unlit(color):
    """Ambient only with K_A = 1, I_A = 1: the pixel shows T exactly."""
    return M.Surface(color, 1.0, 0.0, 0.0, 1.0)


def ray_tri(o, d, a, b, c):
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.dot(e1, p)
    tv = o - a
    u = np.dot(tv, p) / det
    q = np.cross(tv, e1)
    v = np.dot(d, q) / det
    return np.dot(e2, q) / det, u, v


def tri_mesh(pts, color):
    pts = np.asarray(pts, float)
    n = np.cross(pts[1] - pts[0], pts[2] - pts[0])
    n /= np.linalg.norm(n)
    t = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
    return M.MeshData(pts, np.tile(n, (3, 1)), np.tile(t, (3, 1)), np.zeros((3, 2)), np.array([[0, 1, 2]]),
                      unlit(color), "tri")


def test_nearer_of_two_overlapping_triangles_wins_everywhere():
    cam = Camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), fov_deg=60)
    near_t = np.array([[-1.0, -0.8, 0.3], [1.2, -0.6, 0.5], [0.0, 1.1, 0.1]])      # tilted, in front
    far_t = np.array([[-1.3, 0.9, -0.4], [-0.2, -1.2, -0.2], [1.3, 0.6, -0.6]])
    for order in (0, 1):
        r = get_renderer(W, H, shadows=False, antialias="off")  # per pixel
        meshes = [tri_mesh(near_t, (1.0, 0.0, 0.0)), tri_mesh(far_t, (0.0, 0.0, 1.0))]
        r.set_meshes(meshes if order == 0 else meshes[::-1])
        r.set_material(plain_material())
        r.render(cam, LightRig([], (1.0, 1.0, 1.0)))
        img = r.image.to_numpy()
        both = 0
        for px in range(W):
            for py in range(H):
                o, d = cam.ray(px, H - 1 - py, W, H)    # (field index py counts up)
                hits, unsure = [], False
                for tri, col in ((near_t, 0), (far_t, 2)):
                    t, u, v = ray_tri(o, d, *tri)
                    m = min(u, v, 1 - u - v)
                    if m > 1e-3:
                        hits.append((t, col))
                    unsure |= abs(m) <= 1e-3          # on an edge: either answer is right
                if unsure:
                    continue
                if len(hits) == 2:
                    both += 1
                    nearest = min(hits)[1]
                    assert img[px, py, nearest] == 1.0 and img[px, py, 2 - nearest] == 0.0, (px, py, order)
                elif len(hits) == 1:
                    assert img[px, py, hits[0][1]] == 1.0
        assert both > 300


def test_perspective_correct_uv_on_a_slanted_quad():
    """uv of a quad slanted steeply away from the camera equals the analytic uv of the ray hit;
    screen-space (affine) interpolation would be far off, so the test can fail."""
    cam = Camera((0.0, 0.6, 2.0), (0.0, 0.0, -1.0), fov_deg=60)
    c0, eu, ev = np.array([-1.0, 0.0, 1.0]), np.array([2.0, 0.0, 0.0]), np.array([0.0, 0.0, -6.0])
    r = get_renderer(W, H, shadows=False, output="uv")
    r.set_meshes([M.quad_mesh(c0, eu, ev, 1, unlit((1.0, 1.0, 1.0)))])
    r.set_material(plain_material())
    r.render(cam, LightRig([], (1.0, 1.0, 1.0)))
    img = r.image.to_numpy()
    n = np.cross(eu, ev)
    worst, affine_worst, count = 0.0, 0.0, 0
    # affine reference: screen-space interpolation between the quad's near and far edge
    vp = cam.view_proj(W / H)

    def screen_y(p):
        c = vp @ np.append(p, 1.0)
        return (c[1] / c[3] * 0.5 + 0.5) * H

    y_near, y_far = screen_y(c0 + 0.5 * eu), screen_y(c0 + 0.5 * eu + ev)
    for px in range(0, W, 3):
        for py in range(0, H, 2):
            o, d = cam.ray(px, H - 1 - py, W, H)    # (field index py counts up)
            t = np.dot(c0 - o, n) / np.dot(d, n)
            p = o + t * d - c0
            u, v = np.dot(p, eu) / np.dot(eu, eu), np.dot(p, ev) / np.dot(ev, ev)
            if 0.02 < u < 0.98 and 0.02 < v < 0.98:
                count += 1
                worst = max(worst, abs(img[px, py, 0] - u), abs(img[px, py, 1] - v))
                affine_v = (py + 0.5 - y_near) / (y_far - y_near)
                affine_worst = max(affine_worst, abs(affine_v - v))
    assert count > 200
    assert worst < 2e-3
    assert affine_worst > 0.1


def test_sub_pixel_triangles_cover_every_pixel_centre_of_their_surface():
    """A quad cut into triangles far smaller than a pixel (the terrain seen from afar): the vertex stage and
    the rasterizer's early pixel-box reject may drop only triangles that cover no pixel centre, so every
    pixel of the surface shows it, at the analytic uv of its ray (a hole would show the sky)."""
    cam = Camera((0.0, 1.2, 2.4), (0.0, 0.0, -0.5), fov_deg=50)
    c0, eu, ev = np.array([-1.0, 0.0, 1.0]), np.array([2.0, 0.0, 0.0]), np.array([0.0, 0.0, -3.0])
    r = get_renderer(W, H, shadows=False, output="uv")
    r.set_meshes([M.quad_mesh(c0, eu, ev, 300, unlit((1.0, 1.0, 1.0)))])     # 180 000 triangles on 128x96
    r.set_material(plain_material())
    r.render(cam, LightRig([], (1.0, 1.0, 1.0)))
    img = r.image.to_numpy()
    n = np.cross(eu, ev)
    count = 0
    for px in range(W):
        for py in range(H):
            o, d = cam.ray(px, H - 1 - py, W, H)    # (field index py counts up)
            t = np.dot(c0 - o, n) / np.dot(d, n)
            q = o + t * d - c0
            u, v = np.dot(q, eu) / np.dot(eu, eu), np.dot(q, ev) / np.dot(ev, ev)
            if t > 0 and 0.01 < u < 0.99 and 0.01 < v < 0.99:
                count += 1
                assert abs(img[px, py, 0] - u) < 2e-3 and abs(img[px, py, 1] - v) < 2e-3, (px, py)
    assert count > 3000


def test_camera_ray_hits_the_pixel_it_projects_to():
    for cam in (Camera((1.0, 2.0, 3.0), (0.0, 0.5, 0.0), fov_deg=40),
                OrthoCamera((0.0, 5.0, 1.0), (0.0, 0.0, 0.0), half_width=2.0, half_height=1.5, near=0.1, far=10)):
        vp = cam.view_proj(W / H)
        for px, py in ((0, 0), (W - 1, H - 1), (17, 50)):
            o, d = cam.ray(px, H - 1 - py, W, H)    # (field index py counts up)
            p = o + 2.7 * d
            c = vp @ np.append(p, 1.0)
            sx, sy = (c[0] / c[3] * 0.5 + 0.5) * W, (c[1] / c[3] * 0.5 + 0.5) * H
            assert abs(sx - (px + 0.5)) < 1e-6 and abs(sy - (py + 0.5)) < 1e-6
            # linear depth row = distance along the view axis
            assert np.isclose(cam.depth_row() @ np.append(p, 1.0), 2.7 * np.dot(d, cam.basis()[2]))


def test_near_plane_clipping_keeps_the_visible_part():
    """A ground quad reaching behind the camera is clipped, not dropped or smeared."""
    cam = Camera((0.0, 0.5, 0.0), (0.0, 0.3, -2.0), fov_deg=60, near=0.1)
    r = get_renderer(W, H, shadows=False, output="uv")
    r.set_meshes([M.quad_mesh((-5.0, 0.0, 5.0), (10.0, 0.0, 0.0), (0.0, 0.0, -10.0), 1, unlit((1.0, 1.0, 1.0)))])
    r.set_material(plain_material())
    r.render(cam, LightRig([], (1.0, 1.0, 1.0)))
    img = r.image.to_numpy()
    for px in range(0, W, 5):
        for py in range(0, H, 5):
            o, d = cam.ray(px, H - 1 - py, W, H)    # (field index py counts up)
            if d[1] < -1e-3:
                p = o - o[1] / d[1] * d
                if abs(p[0]) < 4.9 and abs(p[2]) < 4.9:
                    u, v = (p[0] + 5) / 10, (5 - p[2]) / 10
                    assert abs(img[px, py, 0] - u) < 2e-3 and abs(img[px, py, 1] - v) < 2e-3


def test_tangent_frames_orthonormal_on_deformed_cloth():
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.sim.world import World

    world = World(load_scene("drape", res=16))
    world.advance(120)                              # draped over the sphere: curved
    r = get_renderer(W, H, shadows=False)
    from clothlab.app.scene.world_view import bind_world
    bind_world(r, world)
    r.render(Camera((0, 2, 3), (0, 0.5, 0)), LightRig([], (1.0, 1.0, 1.0)))
    nx, ny = world.cloth.x.shape
    n = r.geom.vnrm.to_numpy()[: nx * ny]
    t = r.geom.vtan.to_numpy()[: nx * ny]
    b = np.cross(n, t)                               # eq. 2.12
    assert np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-5)
    assert np.allclose(np.linalg.norm(t, axis=1), 1, atol=1e-5)
    assert np.abs(np.sum(n * t, axis=1)).max() < 1e-5
    assert np.allclose(np.linalg.norm(b, axis=1), 1, atol=1e-5)
    x = world.cloth.x.to_numpy()
    du = np.gradient(x, axis=0).reshape(-1, 3)
    dv = np.gradient(x, axis=1).reshape(-1, 3)
    nu = np.cross(du, dv)
    nu /= np.linalg.norm(nu, axis=1, keepdims=True)
    assert np.min(np.sum(n * nu, axis=1)) > 0.999                      # n ∝ ∂p/∂u × ∂p/∂v
    assert np.min(np.sum(t * du, axis=1) / np.linalg.norm(du, axis=1)) > 0.9   # t along ∂p/∂u
    assert np.min(np.sum(b * dv, axis=1)) > 0                            # b on the ∂p/∂v side
    assert n[:, 1].min() < 0.5                                           # really deformed
