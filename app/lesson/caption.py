"""A caption drawn into a video frame (Pillow): the lesson's and an input script's `caption` event.

The first line (the step's title) is drawn bold-ish over a dark translucent strip at the bottom; the text is
wrapped to the frame's width and cut with "..." where it would cover more than `max_height` of the frame.
"""
import numpy as np

FONT_FRACTION = 1 / 20      # font size as a fraction of the frame height (at least MIN_FONT pixels)
MIN_FONT = 8


def label_font(size):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:                   # a Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def wrap_to_width(text, font, width):
    """Lines of `text` (its own newlines kept) no wider than `width` pixels in `font`."""
    out = []
    for para in text.splitlines():
        line = ""
        for word in para.split():
            cand = f"{line} {word}" if line else word
            if line and font.getlength(cand) > width:
                out.append(line)
                line = word
            else:
                line = cand
        out.append(line)
    return out


def draw_labels(rgb8, labels, x0=0):
    """A split frame's labels, one at the top left of each half (the halves share the columns right of x0)."""
    if not labels:
        return rgb8
    from PIL import Image, ImageDraw

    h, w = rgb8.shape[:2]
    size = max(MIN_FONT, int(round(h * FONT_FRACTION)))
    font = label_font(size)
    img = Image.fromarray(np.ascontiguousarray(rgb8))
    d = ImageDraw.Draw(img)
    pad = max(2, size // 3)
    for k, text in enumerate(labels[:2]):
        x = x0 + pad + k * ((w - x0) // 2)
        d.rectangle([x - pad // 2, pad // 2, x + font.getlength(text) + pad // 2, pad + size + pad // 2], fill=(12, 12, 16))
        d.text((x, pad), text, font=font, fill=(255, 236, 170))
    return np.asarray(img)


def draw_caption(rgb8, text, max_height=0.42):
    """rgb8 (H, W, 3) uint8 -> a copy with `text` drawn at the bottom ('' leaves the frame as it is)."""
    if not text:
        return rgb8
    from PIL import Image, ImageDraw

    h, w = rgb8.shape[:2]
    size = max(MIN_FONT, int(round(h * FONT_FRACTION)))
    font = label_font(size)
    pad = max(2, size // 3)
    step = size + max(1, size // 4)
    lines = wrap_to_width(text, font, w - 2 * pad)
    fit = max(1, int((max_height * h - 2 * pad) // step))
    if len(lines) > fit:
        lines = lines[:fit]
        lines[-1] = lines[-1].rstrip(" .,;") + " ..."
    top = h - 2 * pad - step * len(lines)
    img = Image.fromarray(np.ascontiguousarray(rgb8)).convert("RGBA")
    strip = Image.new("RGBA", img.size, (0, 0, 0, 0))
    d = ImageDraw.Draw(strip)
    d.rectangle([0, top, w, h], fill=(12, 12, 16, 190))
    for i, line in enumerate(lines):
        y = top + pad + i * step
        colour = (255, 236, 170, 255) if i == 0 else (240, 240, 240, 255)
        d.text((pad, y), line, font=font, fill=colour)
        if i == 0:
            d.text((pad + 1, y), line, font=font, fill=colour)      # the title line: drawn twice, one pixel apart
    return np.asarray(Image.alpha_composite(img, strip).convert("RGB"))
