"""Synthetic BTF materials with ground truth: tileable procedural height fields rendered in Taichi.

Effects the thesis model (eq. 4.14: P = T (a + n . l)) cannot capture are rendered on purpose:
cast shadows marched through the height field, a Blinn-Phong specular lobe, an interreflection-like
ambient (cavities darker, a coloured bounce), clipping and 8-bit JPEG. Output: a Bonn-layout zip
(one folder per view, 81 lights each, names `nnnnn tlAAA plBBB tvCCC pvDDD.jpg`), normal_gt.npy and
albedo_gt.npy ((H, W, 3) float32; normals in the light frame x = columns right, y = rows up, z = out).
Deterministic per (material, seed, size).
"""
import io
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import taichi as ti

from .stack import light_dir

MATERIALS = ("wool", "polyacryl", "corduroy", "upholstery", "granite")

# the 81 Bonn directions (docs/theory.md chapter 4): theta -> number of phi steps
BONN_RINGS = ((0, 1), (15, 6), (30, 12), (45, 18), (60, 20), (75, 24))


def bonn_angles():
    """[(theta, phi)] of the 81 UBO2003 light/view directions, sorted by (theta, phi)."""
    return [(t, round(k * 360 / n) if n > 1 else 0) for t, n in BONN_RINGS for k in range(n)]


@dataclass
class SynthParams:
    """How `write_bonn` renders a synthetic material: relief_px (height amplitude in pixels at 256^2), shadows
    (cast through the height field), ks and exponent (the Blinn-Phong lobe), spec_flat (the lobe around (0, 0, 1)
    instead of the texel normal), ambient (level A), occlusion (0: no cavity darkening), exposure (image scale),
    jpeg_quality (0: lossless PNG), views (the (tv, pv) views written)."""
    relief_px: float = 6.0        # height amplitude in pixels at size 256 (scaled with the size)
    shadows: bool = True          # cast shadows marched through the height field
    ks: float = 0.1               # specular strength
    exponent: float = 60.0        # Blinn-Phong exponent of the lobe
    spec_flat: bool = False       # lobe around n_s = (0, 0, 1) instead of the texel normal
    ambient: float = 0.15         # ambient level A (times the occlusion term)
    occlusion: float = 1.0        # 0: no cavity darkening, no bounce
    exposure: float = 1.0
    jpeg_quality: int = 92        # 0: lossless 8-bit PNG instead of JPEG
    views: tuple = ((0, 0), (15, 0))


DEFAULTS = {
    "wool": SynthParams(relief_px=7.0, ks=0.10, exponent=60.0, ambient=0.18),
    "polyacryl": SynthParams(relief_px=4.0, ks=0.12, exponent=150.0, ambient=0.15),
    "corduroy": SynthParams(relief_px=9.0, ks=0.06, exponent=20.0, ambient=0.12),
    "upholstery": SynthParams(relief_px=8.0, ks=0.30, exponent=40.0, ambient=0.12),
    "granite": SynthParams(relief_px=2.0, ks=0.30, exponent=120.0, ambient=0.10),
}


# ----------------------------------------------------------------------------- height fields (numpy, periodic)
def smooth_noise(rng, N, sigma_px):
    """White noise low-passed in the Fourier domain: periodic, so the tile repeats seamlessly."""
    f = np.fft.fftfreq(N)
    k2 = f[:, None] ** 2 + f[None, :] ** 2
    spec = np.fft.fft2(rng.standard_normal((N, N))) * np.exp(-2 * (np.pi * sigma_px) ** 2 * k2)
    x = np.real(np.fft.ifft2(spec))
    return (x - x.mean()) / (x.std() + 1e-12)


def _blur(h, sigma_px):
    N = h.shape[0]
    f = np.fft.fftfreq(N)
    k2 = f[:, None] ** 2 + f[None, :] ** 2
    return np.real(np.fft.ifft2(np.fft.fft2(h) * np.exp(-2 * (np.pi * sigma_px) ** 2 * k2)))


def _yarn(d, radius):
    """Round yarn cross-section: sqrt(1 - (d/r)^2) inside the radius."""
    return np.sqrt(np.clip(1.0 - (d / radius) ** 2, 0.0, None))


def height_and_albedo(material, N, rng):
    """-> (height in [0, 1] (N, N), albedo (N, N, 3)); rows top to bottom, columns left to right."""
    y, x = (np.mgrid[0:N, 0:N] + 0.5) / N
    s = N / 256.0
    if material == "wool":                      # knit: V-shaped loops, 8 x 8 stitches, fuzz
        u, v = x * 8, y * 8
        fu, fv = u % 1.0 - 0.5, v % 1.0
        lean = 0.2 * (fv - 0.5)
        legs = np.maximum(_yarn(np.abs(fu + 0.24 - lean), 0.24), _yarn(np.abs(fu - 0.24 + lean), 0.24))
        h = legs * (0.75 + 0.25 * np.cos(2 * np.pi * fv)) + 0.08 * smooth_noise(rng, N, 1.0 * s + 0.3)
        base = np.array([0.78, 0.72, 0.62])
        alb = base * (0.85 + 0.15 * smooth_noise(rng, N, 6 * s + 0.5))[..., None]
    elif material == "polyacryl":               # plain weave, 16 x 16 crossings
        cx, cy = x * 16, y * 16
        i, j = np.floor(cy), np.floor(cx)
        fx, fy = cx % 1.0 - 0.5, cy % 1.0 - 0.5
        warp = _yarn(np.abs(fx), 0.45) * (0.6 + 0.4 * np.cos(np.pi * (cy - 0.5 + j)))
        weft = _yarn(np.abs(fy), 0.45) * (0.6 - 0.4 * np.cos(np.pi * (cx - 0.5 + i)))
        h = np.maximum(warp, weft) + 0.04 * smooth_noise(rng, N, 0.8 * s + 0.3)
        col = np.where((warp >= weft)[..., None], [0.55, 0.60, 0.75], [0.62, 0.66, 0.80])
        alb = col * (0.9 + 0.1 * smooth_noise(rng, N, 3 * s + 0.5))[..., None]
    elif material == "corduroy":                # ribs (wales) along the rows' direction, pile noise
        fx = (x * 10) % 1.0 - 0.5
        h = np.clip(np.cos(np.pi * fx * 1.15), 0, None) ** 0.6 + 0.12 * smooth_noise(rng, N, 0.8 * s + 0.3)
        base = np.array([0.55, 0.38, 0.22])
        alb = base * (0.75 + 0.25 * np.clip(h, 0, 1))[..., None]
    elif material == "upholstery":              # coarse pile: tufts + strong sheen
        tufts = smooth_noise(rng, N, 5 * s + 0.5)
        h = np.tanh(1.5 * tufts) + 0.25 * smooth_noise(rng, N, 1.2 * s + 0.3)
        base = np.array([0.55, 0.12, 0.14])
        alb = base * (0.8 + 0.2 * smooth_noise(rng, N, 8 * s + 0.5))[..., None]
    elif material == "granite":                 # speckled stone, low relief
        h = smooth_noise(rng, N, 2.5 * s + 0.3) + 0.3 * smooth_noise(rng, N, 0.7 * s + 0.2)
        g = smooth_noise(rng, N, 1.2 * s + 0.3)
        g2 = smooth_noise(rng, N, 1.5 * s + 0.3)
        alb = np.full((N, N, 3), [0.52, 0.50, 0.50])
        alb[g > 0.9] = [0.12, 0.12, 0.13]
        alb[g2 > 1.2] = [0.75, 0.55, 0.50]
        alb = alb * (0.9 + 0.1 * smooth_noise(rng, N, 0.6 * s + 0.2))[..., None]
    else:
        raise ValueError(material)
    h = (h - h.min()) / (h.max() - h.min() + 1e-12)
    return h.astype(np.float32), np.clip(alb, 0, 1).astype(np.float32)


def normals_from_height(hpx):
    """Unit normals of a height field in pixel units, light frame (x = columns right, y = rows up)."""
    dx = (np.roll(hpx, -1, axis=1) - np.roll(hpx, 1, axis=1)) / 2.0
    dy = (np.roll(hpx, 1, axis=0) - np.roll(hpx, -1, axis=0)) / 2.0   # row above minus row below: y up
    n = np.stack([-dx, -dy, np.ones_like(hpx)], axis=-1)
    return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)


# ----------------------------------------------------------------------------- renderer
A2 = ti.types.ndarray(dtype=ti.f32, ndim=2)
A2v = ti.types.ndarray(dtype=ti.math.vec3, ndim=2)


class HeightFieldRenderer:
    """Device copies of one material; `render(l, v, ...)` fills `img` (kernels compile once per process)."""

    def __init__(self, hpx, normal, albedo, occl):
        N = hpx.shape[0]
        self.N = N
        self.h = ti.ndarray(ti.f32, shape=(N, N))
        self.nrm = ti.ndarray(ti.math.vec3, shape=(N, N))
        self.alb = ti.ndarray(ti.math.vec3, shape=(N, N))
        self.occ = ti.ndarray(ti.f32, shape=(N, N))
        self.img = ti.ndarray(ti.math.vec3, shape=(N, N))
        self.h.from_numpy(hpx)
        self.nrm.from_numpy(normal)
        self.alb.from_numpy(albedo)
        self.occ.from_numpy(occl)
        self.hmax = float(hpx.max())

    def render(self, l, v, p: "SynthParams"):
        """The image under light direction l seen from view direction v with params p -> (N, N, 3) numpy."""
        _render(self.h, self.nrm, self.alb, self.occ, self.img, ti.math.vec3(*l), ti.math.vec3(*v), int(p.shadows),
                float(p.ks), float(p.exponent), float(p.ambient), int(p.spec_flat), float(p.exposure), self.hmax)
        return self.img.to_numpy()


@ti.func
def _height(h: ti.template(), r, c):
    """Bilinear, wrapped (the tile repeats)."""
    N = h.shape[0]
    r0, c0 = ti.floor(r), ti.floor(c)
    fr, fc = r - r0, c - c0
    i0 = ti.cast(r0, ti.i32) % N
    j0 = ti.cast(c0, ti.i32) % N
    i1, j1 = (i0 + 1) % N, (j0 + 1) % N
    return (1 - fr) * ((1 - fc) * h[i0, j0] + fc * h[i0, j1]) + fr * ((1 - fc) * h[i1, j0] + fc * h[i1, j1])


@ti.kernel
def _render(hf: A2, nrm: A2v, alb: A2v, occ: A2, img: A2v, l: ti.math.vec3, v: ti.math.vec3, shadows: ti.i32,
            ks: ti.f32, e: ti.f32, amb: ti.f32, spec_flat: ti.i32, exposure: ti.f32, hmax: ti.f32):
    hv = (l + v).normalized()
    N = hf.shape[0]
    for r, c in ti.ndrange(N, N):
        n = nrm[r, c]
        h0 = hf[r, c]
        vis = 1.0
        if shadows and l[2] < 0.999:
            # march towards the light in horizontal pixel steps (row index grows downwards, y upwards)
            lxy = ti.sqrt(l[0] ** 2 + l[1] ** 2)
            t_end = ti.min((hmax - h0) * lxy / ti.max(l[2], 0.05), 2.0 * N)
            margin = 1e9
            t = 0.7
            while t < t_end + 0.7:
                z = h0 + t * l[2] / lxy
                hh = _height(hf, r - t * l[1] / lxy, c + t * l[0] / lxy)
                margin = ti.min(margin, z - hh)
                t += 0.7
            vis = ti.math.clamp(margin / 0.5 + 0.5, 0.0, 1.0)       # soft edge over half a pixel
        ndl = ti.max(n.dot(l), 0.0)
        ns = n
        if spec_flat:
            ns = ti.math.vec3(0.0, 0.0, 1.0)
        spec = 0.0
        if ndl > 0.0:
            spec = ks * ti.pow(ti.max(ns.dot(hv), 0.0), e) * vis      # Blinn-Phong lobe
        a = alb[r, c]
        o = occ[r, c]
        col = a * (amb * o + 0.6 * amb * (1.0 - o) * a + ndl * vis) + spec   # bounce tinted by the albedo
        img[r, c] = ti.math.clamp(col * exposure, 0.0, 1.0)


def _encode(img, quality):
    from PIL import Image

    u8 = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    buf = io.BytesIO()
    if quality:
        Image.fromarray(u8).save(buf, format="JPEG", quality=int(quality), subsampling=0)
    else:
        Image.fromarray(u8).save(buf, format="PNG")
    return buf.getvalue()


def synthesize(material, N=256, seed=0, params: SynthParams = None):
    """-> dict(height, normal_gt, albedo_gt, images={(tv, pv): [(theta, phi, encoded bytes)]}, ext)."""
    if material not in MATERIALS:
        raise ValueError(f"unknown material {material!r}")
    p = params or DEFAULTS[material]
    rng = np.random.default_rng([seed, MATERIALS.index(material), N])
    h01, albedo = height_and_albedo(material, N, rng)
    hpx = (h01 * p.relief_px * N / 256.0).astype(np.float32)
    normal = normals_from_height(hpx)
    cav = (hpx - _blur(hpx, 4.0 * N / 256.0 + 0.5)) / max(p.relief_px * N / 256.0, 1e-6)
    occl = np.clip(1.0 + 2.0 * p.occlusion * np.minimum(cav, 0.0), 0.2, 1.0).astype(np.float32)
    rend = HeightFieldRenderer(hpx, normal, albedo, occl)
    images = {}
    for tv, pv in p.views:
        v = light_dir(tv, pv)
        out = []
        for th, ph in bonn_angles():
            out.append((th, ph, _encode(rend.render(light_dir(th, ph), v, p), p.jpeg_quality)))
        images[(tv, pv)] = out
    return dict(height=hpx, normal_gt=normal, albedo_gt=albedo, occlusion=occl, images=images,
                ext="jpg" if p.jpeg_quality else "png", params=p)


def write_bonn(out_dir, material, N=256, seed=0, params=None, sep=" ", flat=False):
    """A synthetic BTF of `material` (one of MATERIALS: wool, corduroy, ...) with N x N texels, in the Bonn layout:
    UBO_<MAT><N>.zip (81 photographs per view) + normal_gt.npy + albedo_gt.npy (the ground truth) in out_dir
    (created). seed: the material's random relief. Returns the zip's path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res = synthesize(material, N, seed, params)
    zpath = out_dir / f"UBO_{material.upper()}{N}.zip"
    tmp = zpath.with_suffix(".zip.part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as zf:
        idx = 0
        for (tv, pv), imgs in res["images"].items():
            folder = "" if flat else f"{material}_tv{tv:03d}_pv{pv:03d}/"
            for th, ph, data in imgs:
                name = sep.join([f"{idx:05d}", f"tl{th:03d}", f"pl{ph:03d}", f"tv{tv:03d}", f"pv{pv:03d}"])
                zf.writestr(f"{folder}{name}.{res['ext']}", data)
                idx += 1
    tmp.replace(zpath)
    np.save(out_dir / "normal_gt.npy", res["normal_gt"])
    np.save(out_dir / "albedo_gt.npy", res["albedo_gt"])
    return zpath


def params_for(material, **overrides):
    """The material's SynthParams (DEFAULTS; a KeyError for an unknown name) with these fields replaced."""
    return replace(DEFAULTS[material], **overrides)
