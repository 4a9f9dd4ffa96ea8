"""The lesson's fit step: a board of a few of the 81 photographs a material was fitted from, then the maps the fit
made of them (chapter 4), drawn over the frame in place of the scene (in the window right of the panel).

The photographs are read back from the capture the fitted folder's report.json names (`fit.loader.load_stack`,
any capture `clothlab fit` reads); a lesson without a fitted material shows the bundled synthetic wool
(app/scene/bundled.py: a cached fit, else the small one fitted once and cached). The board alternates between
the two pages every `period` seconds of simulated time (offscreen: photographs, then maps, in one step). Each
page is composed once per frame size with Pillow and uploaded to a field; a frame of the board is that field.
"""
import json
from pathlib import Path

import numpy as np
import taichi as ti

PHOTOS = ((0, 0), (30, 60), (60, 180), (75, 300))     # light (theta, phi) in degrees of the photographs shown
MAPS = (("diffuse.png", "diffuse T", "eq. 4.14"), ("normal.png", "normal n", "eq. 4.21-4.27"),
        ("ambient.png", "ambient a", "eq. 4.23"), ("specular.png", "specular", "eq. 4.29"))
FALLBACK = ("wool", 32)       # the bundled material and size fitted for a lesson without a fitted material
BACKGROUND = (26, 26, 30)
TEXT = (255, 236, 170)


def fit_folder(material):
    """The fitted folder the board shows: `material` if it is one (normal.png and report.json), else the bundled
    wool at the default look's size if it is cached, else FALLBACK (fitted once, then cached)."""
    if material and material != "plain" and (Path(material) / "report.json").is_file():
        return Path(material)
    from clothlab.app.scene import bundled

    if bundled.is_cached():
        return bundled.default_material()
    return bundled.bundled_material(*FALLBACK)


def photographs(folder, wanted=PHOTOS):
    """[(rgb8 image, label)] of the capture's samples nearest the light directions `wanted`, read from the capture
    the folder's report.json names; [] when it is gone (the maps still show)."""
    from clothlab.fit.errors import FitError
    from clothlab.fit.loader import load_stack

    rep = json.loads((Path(folder) / "report.json").read_text())
    try:
        stack, _ = load_stack(rep["source"], view=tuple(rep.get("view") or (0, 0)))
    except (FitError, OSError, KeyError, ValueError):
        return []
    out, used = [], set()
    for th, ph in wanted:
        d = np.abs(stack.theta - th) * 1000 + np.abs((stack.phi - ph + 180) % 360 - 180)
        k = int(np.argmin(d))
        if k in used:
            continue
        used.add(k)
        img = np.clip(stack.images[k] * 255.0 + 0.5, 0, 255).astype(np.uint8)
        out.append((img, f"light theta {stack.theta[k]:.0f} (phi {stack.phi[k]:.0f})"))
    return out


def fitted_maps(folder):
    """[(rgb8 image, label)] of the fitted maps (MAPS) the folder has; a dark map (ambient, specular: small
    coefficients) is brightened so that its 99th percentile is white, and its label says by how much."""
    from PIL import Image

    out = []
    for name, what, eq in MAPS:
        p = Path(folder) / name
        if not p.is_file():
            continue
        a = np.asarray(Image.open(p).convert("RGB"))
        top = float(np.percentile(a, 99))
        gain = 1
        if 0 < top < 128:
            gain = int(255 // top)
            a = np.clip(a.astype(np.int32) * gain, 0, 255).astype(np.uint8)
        out.append((a, f"{what}{f' x{gain}' if gain > 1 else ''} ({eq})"))
    return out


def _fit_font(text, width, size):
    """The largest label font up to `size` pixels in which `text` is at most `width` wide (8 px at least)."""
    from clothlab.app.lesson.caption import label_font

    while size > 8 and label_font(size).getlength(text) > width:
        size -= 1
    return label_font(size)


def compose(tiles, title, w, h, x0=0):
    """One page: `title` and a row of the tiles (rgb8, label), square, nearest-neighbour scaled (a texel stays a
    block), in the upper part of a (w, h) frame right of column x0 (the lower part keeps clear of the caption);
    -> rgb8 (h, w, 3), image order."""
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (w, h), BACKGROUND)
    d = ImageDraw.Draw(img)
    n = max(1, len(tiles))
    size = max(8, h // 16)
    pad = max(2, size // 2)
    width = w - x0 - 2 * pad
    font = _fit_font(title, width, size)
    d.text((x0 + pad, pad), title, font=font, fill=TEXT)
    small = max(8, int(size * 0.75))
    tile = int(max(4, min((width - pad * (n - 1)) / n, 0.55 * h - 2 * pad - size - 2 * small)))
    y = 2 * pad + size
    for k, (rgb, label) in enumerate(tiles):
        x = x0 + pad + k * (tile + pad)
        img.paste(Image.fromarray(rgb).resize((tile, tile), Image.NEAREST), (x, y))
        lines = label.replace(" (", "\n(").splitlines()          # the name, then its equation
        lf = _fit_font(max(lines, key=len), tile, small)
        for i, line in enumerate(lines):
            d.text((x, y + tile + pad // 2 + i * (lf.size + 1)), line, font=lf, fill=(235, 235, 235))
    return np.asarray(img)


class FitBoard:
    def __init__(self, material, shape, period=4.0):
        """material: the lesson's fitted folder (or "plain"); shape: the frame fields' (W, H); period: simulated
        seconds each page shows."""
        self.folder = fit_folder(material)
        self.pages = (("4 of the 81 photographs, each under one light direction", photographs(self.folder)),
                      ("The maps fitted to all of them, one value per texel", fitted_maps(self.folder)))
        self.period = float(period)
        self.image = ti.Vector.field(3, ti.f32, shape=shape)
        self._key = None
        self._size = self._wh = tuple(shape)       # the fields' size; the size last drawn

    def page(self, t):
        """The page shown t simulated seconds into the step: 0 the photographs, 1 the maps."""
        if not self.pages[0][1]:
            return 1
        return int(t // self.period) % 2

    def render(self, sb, x0=0.0):
        """The board's frame for sandbox sb (its render size, its simulated time), right of the fraction x0 of the
        width; -> this board's field."""
        w, h = sb.renderer.size
        c0 = int(round(x0 * w))
        p = self.page(sb.world.steps / sb.rate)
        key = (w, h, c0, p)
        if key != self._key:
            title, tiles = self.pages[p]
            rgb = compose(tiles, title, w, h, c0).astype(np.float32) / 255.0
            full = np.zeros((*self._size, 3), np.float32)
            full[:w, :h] = rgb[::-1].transpose(1, 0, 2)          # image order -> [x, y], y up
            self.image.from_numpy(full)
            self._key = key
        self._wh = (w, h)
        return self.image

    def rgb8(self):
        from clothlab.app.window.teaching_view import image_rgb8

        return image_rgb8(self.image, self._wh)
