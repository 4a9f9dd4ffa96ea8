"""Render scale (render/upscale.py): bilinear upscaling reproduces what bilinear interpolation must —
an affine image exactly (away from the clamped border), constants everywhere, and the size rule."""
import numpy as np


def test_upscale_reproduces_an_affine_image_and_keeps_constants():
    import taichi as ti

    from clothlab.render.upscale import scaled_size, upscale

    ws, hs, wd, hd = 20, 12, 40, 24
    xs, ys = np.meshgrid(np.arange(ws), np.arange(hs), indexing="ij")
    a = np.stack([0.1 + 0.02 * xs, 0.2 + 0.03 * ys, np.full_like(xs, 0.7, dtype=float)], -1).astype(np.float32)
    src = ti.Vector.field(3, ti.f32, shape=(ws, hs))
    dst = ti.Vector.field(3, ti.f32, shape=(wd, hd))
    src.from_numpy(a)
    upscale(src, dst, ws, hs)
    b = dst.to_numpy()
    # destination pixel x samples the source at u = (x + 0.5) * ws / wd - 0.5
    xd, yd = np.meshgrid(np.arange(wd), np.arange(hd), indexing="ij")
    u = np.clip((xd + 0.5) * ws / wd - 0.5, 0, ws - 1)
    v = np.clip((yd + 0.5) * hs / hd - 0.5, 0, hs - 1)
    np.testing.assert_allclose(b[..., 0], 0.1 + 0.02 * u, atol=1e-6)
    np.testing.assert_allclose(b[..., 1], 0.2 + 0.03 * v, atol=1e-6)
    np.testing.assert_allclose(b[..., 2], 0.7, atol=1e-7)
    assert scaled_size(1280, 720, 0.5) == (640, 360) and scaled_size(64, 64, 0.1) == (16, 16)


def test_corner_to_array_copies_exactly_the_drawn_corner():
    """What the window hands set_image at a render scale: the corner w × h of the renderer's image, nothing else."""
    import taichi as ti

    from clothlab.render.upscale import corner_to_array

    a = np.random.default_rng(1).random((24, 16, 3)).astype(np.float32)
    src = ti.Vector.field(3, ti.f32, shape=a.shape[:2])
    src.from_numpy(a)
    for w, h in ((24, 16), (9, 5)):
        out = np.full((w, h, 3), -1.0, np.float32)
        corner_to_array(src, out)
        assert np.array_equal(out, a[:w, :h])
