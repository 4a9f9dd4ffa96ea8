"""Render scale (Renderer.set_render_scale): a frame drawn at s× into the corner of the same fields is the
frame of that size (closed-form uv of the pixel rays at the scaled size), its incremental frames equal full
redraws, and going back to scale 1 gives back exactly the scale-1 image. Also the moving-camera frame (static
scene and cloth rasterized in one pass, no cache kept) equals a full redraw, and so do the frames after it."""
import numpy as np

from clothlab.render import mesh as M
from clothlab.render.camera import Camera
from clothlab.render.lights import LightRig
from clothlab.render.material import plain_material
from render_testutil import drape, get_renderer

W, H = 128, 96


def test_a_scaled_frame_is_the_frame_of_the_scaled_size_and_scale_1_comes_back_exactly():
    cam = Camera((0.0, 0.6, 2.0), (0.0, 0.0, -1.0), fov_deg=60)
    c0, eu, ev = np.array([-1.0, 0.0, 1.0]), np.array([2.0, 0.0, 0.0]), np.array([0.0, 0.0, -6.0])
    r = get_renderer(W, H, shadows=False, output="uv")
    r.set_meshes([M.quad_mesh(c0, eu, ev, 1, M.Surface((1.0, 1.0, 1.0), 1.0, 0.0, 0.0, 1.0))])
    r.set_material(plain_material())
    rig = LightRig([], (1.0, 1.0, 1.0))
    r.render(cam, rig)
    full = r.image.to_numpy().copy()
    assert r.set_render_scale(0.5) == (W // 2, H // 2)
    r.render(cam, rig)
    w, h = r.size
    img = r.image.to_numpy()
    assert r.pixels().shape == (h, w, 3)
    n = np.cross(eu, ev)
    count = 0
    for px in range(0, w, 2):
        for py in range(h):
            o, d = cam.ray(px, h - 1 - py, w, h)  # the scaled frame's own pixel rays (field py up)
            t = np.dot(c0 - o, n) / np.dot(d, n)
            p = o + t * d - c0
            u, v = np.dot(p, eu) / np.dot(eu, eu), np.dot(p, ev) / np.dot(ev, ev)
            if 0.02 < u < 0.98 and 0.02 < v < 0.98:
                count += 1
                assert abs(img[px, py, 0] - u) < 2e-3 and abs(img[px, py, 1] - v) < 2e-3, (px, py)
    assert count > 100
    r.set_render_scale(1.0)
    r.render(cam, rig)
    assert np.array_equal(r.image.to_numpy(), full)


def test_incremental_frames_at_a_render_scale_equal_full_redraws():
    world, r, cam, rig = drape(W, H, "sun", 1, settle_steps=10)
    r.set_render_scale(0.625)
    w, h = r.size
    for _ in range(4):                     # full, cache, incremental, incremental
        world.advance(5)
        r.render(cam, rig)
    inc = r.image.to_numpy()[:w, :h].copy()
    assert 0 < r.todo_n[None] < w * h      # the incremental path ran
    r.invalidate_cache()
    r.render(cam, rig)
    assert np.array_equal(inc, r.image.to_numpy()[:w, :h])


def test_moving_camera_frames_and_the_frames_after_them_equal_full_redraws():
    """Three orbit frames (the moved path), then four with the camera still (static cache rebuilt, cache shaded,
    incremental frames), the cloth falling throughout; each frame is then drawn again from scratch."""
    import dataclasses

    world, r, cam, rig = drape(W, H, "sun", 1, settle_steps=10)
    e, t = np.asarray(cam.eye), np.asarray(cam.target)
    v = e - t
    seq = []
    for k in range(7):
        a = 0.03 * min(k + 1, 3)
        c, s = np.cos(a), np.sin(a)
        cam_k = dataclasses.replace(cam, eye=tuple(t + np.array([c * v[0] - s * v[2], v[1], s * v[0] + c * v[2]])))
        world.advance(4)
        r.render(cam_k, rig)
        seq.append((cam_k, world.cloth.x.to_numpy(), r.image.to_numpy().copy(), r.vis.to_numpy().copy()))
    assert 0 < r.todo_n[None] < W * H                    # the last frame was incremental
    for k, (cam_k, x, img, vis) in enumerate(seq):
        world.cloth.x.from_numpy(x)
        r.invalidate_cache()
        r.render(cam_k, rig)
        assert np.array_equal(vis, r.vis.to_numpy()), k
        assert np.array_equal(img, r.image.to_numpy()), k
