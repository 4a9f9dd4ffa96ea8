"""Render-resolution scale: an image rendered at s× the window's size, upscaled bilinearly to it in one kernel.

Pixel centres map as in any resampling: destination pixel x (centre x + 0.5) samples the source at
u = (x + 0.5)·w_src/w_dst − 0.5, clamped at the borders. At s = 1 nothing is resampled (the window shows the
renderer's image itself), so every image at render scale 1 is exactly what the renderer drew.
"""
import taichi as ti


@ti.kernel
def upscale(src: ti.template(), dst: ti.template()):
    ws, hs = src.shape
    wd, hd = dst.shape
    for x, y in dst:
        u = ti.math.clamp((x + 0.5) * ws / wd - 0.5, 0.0, ws - 1.0)
        v = ti.math.clamp((y + 0.5) * hs / hd - 0.5, 0.0, hs - 1.0)
        x0, y0 = ti.cast(ti.floor(u), ti.i32), ti.cast(ti.floor(v), ti.i32)
        x1, y1 = ti.min(x0 + 1, ws - 1), ti.min(y0 + 1, hs - 1)
        fu, fv = u - x0, v - y0
        dst[x, y] = ((src[x0, y0] * (1 - fu) + src[x1, y0] * fu) * (1 - fv)
                     + (src[x0, y1] * (1 - fu) + src[x1, y1] * fu) * fv)


def scaled_size(width, height, scale):
    """The render size for a window of width × height at render scale `scale` (at least 16 pixels a side)."""
    return max(16, int(round(width * scale))), max(16, int(round(height * scale)))
