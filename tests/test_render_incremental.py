"""Incremental shading (render/shading.py classify + shade mode 2) must draw exactly what full shading
draws: static pixels are copied from the cached static image only where the moving cloth cannot change
them (not covering them, its shadow-map texels out of their PCF reach), and the buffers restored from
the static caches inside the cloth's dirty rectangles hold no trace of the cloth's earlier positions."""
import numpy as np

from render_testutil import drape

W, H = 128, 96


def _drape(light, pcf, settle_steps):
    """The drape scene (16² cloth) after settle_steps, and a renderer with its camera and lights."""
    return drape(W, H, light, pcf, settle_steps)


def test_incremental_frames_equal_full_frames(light="all", pcf=16):
    """Sun (orthographic map), spot (perspective) and point light (cube faces) together."""
    world, r, cam, rig = _drape(light, pcf, settle_steps=30)
    for _ in range(3):                     # frame 1 full, frame 2 builds the cache, then incremental
        world.advance(4)                   # the cloth falls: its pixels and its shadows move
        r.render(cam, rig)
    inc = r.image.to_numpy()
    n_shaded = r.todo_n[None]
    r.invalidate_cache()
    r.render(cam, rig)                     # the same frame from scratch: every buffer re-made, shaded in full
    full = r.image.to_numpy()
    assert 0 < n_shaded < W * H            # the incremental path ran: some pixels came from the cache
    assert np.array_equal(inc, full)


def test_many_incremental_frames_leave_no_trace(light="sun", pcf=1):
    """Eight incremental frames while the cloth falls across the image: tiles the cloth (or its shadow)
    left are given back their cached colours, so the last frame still equals a full redraw, and most
    of the image was not looked at (render/tiles.py)."""
    world, r, cam, rig = _drape(light, pcf, settle_steps=10)
    first = None
    for k in range(10):
        world.advance(6)
        r.render(cam, rig)
        if k == 2:
            first = r.vis.to_numpy()
    assert (r.vis.to_numpy() != first).sum() > 50      # the cloth really moved over pixels
    n_tiles = r.tiles.n[None]
    inc = r.image.to_numpy()
    r.invalidate_cache()
    r.render(cam, rig)
    assert 0 < n_tiles < r.tiles.nx * r.tiles.ny
    assert np.array_equal(inc, r.image.to_numpy())
