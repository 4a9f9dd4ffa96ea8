"""Render-resolution scale: an image rendered at s× the window's size, upscaled bilinearly to it.

Pixel centres map as in any resampling: destination pixel x (centre x + 0.5) samples the source at
u = (x + 0.5)·w_src/w_dst − 0.5, clamped at the borders. The source is the corner w_src × h_src of a field as
large as the window (the renderer draws any render scale there, so changing the scale reallocates nothing).
At s = 1 nothing is resampled (the window shows the renderer's image itself), so every image at render
scale 1 is exactly what the renderer drew.
"""
import taichi as ti


@ti.kernel
def upscale(src: ti.template(), dst: ti.template(), ws: ti.i32, hs: ti.i32):
    """dst (its whole size) from the corner ws × hs of src (the renderer draws a render scale there)."""
    wd, hd = dst.shape
    for x, y in dst:
        u = ti.math.clamp((x + 0.5) * ws / wd - 0.5, 0.0, ws - 1.0)
        v = ti.math.clamp((y + 0.5) * hs / hd - 0.5, 0.0, hs - 1.0)
        x0, y0 = ti.cast(ti.floor(u), ti.i32), ti.cast(ti.floor(v), ti.i32)
        x1, y1 = ti.min(x0 + 1, ws - 1), ti.min(y0 + 1, hs - 1)
        fu, fv = u - x0, v - y0
        dst[x, y] = ((src[x0, y0] * (1 - fu) + src[x1, y0] * fu) * (1 - fv)
                     + (src[x0, y1] * (1 - fu) + src[x1, y1] * fu) * fv)


@ti.kernel
def corner_to_array(src: ti.template(), dst: ti.types.ndarray(dtype=ti.math.vec3, ndim=2)):
    """dst (w, h) := the corner w × h of src: the image drawn at a render scale, as its own array (one kernel for
    every size). The window hands it to GGUI's set_image, which samples it bilinearly onto the window (the
    mapping above, done by the presentation instead of a full-size pass here)."""
    for x, y in ti.ndrange(dst.shape[0], dst.shape[1]):
        dst[x, y] = src[x, y]


def scaled_size(width, height, scale):
    """The render size for a window of width × height at render scale `scale` (at least 16 pixels a side)."""
    return max(16, int(round(width * scale))), max(16, int(round(height * scale)))
