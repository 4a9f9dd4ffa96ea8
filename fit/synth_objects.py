"""Synthetic glossy, curved objects with ground truth: where the thesis least squares fails (docs/fitting.md).

Objects (height fields in pixel units over an N x N tile, light frame x = columns right, y = rows up, z = out):
  sphere  a spherical cap (largest tilt 70 degrees) on a flat ground, which it shadows;
  bumps   a periodic field of smooth bumps (tilts up to ~45 degrees) that shadow each other at low light.
Shading (fit.synth's renderer): P = albedo (ambient + max(n . l, 0) vis) + ks max(n . h, 0)^exponent vis, vis the
cast-shadow visibility marched through the height field, ks = peak x the mean albedo (peak specular over the
diffuse peak). Lights: Bonn's 81 directions, or a generic hemisphere of `count` directions (Fibonacci spiral down to
`max_theta`). Output: a lights.json stack (8/16-bit PNG, RGB or grey, optional per-light intensities) with
normal_gt.npy and albedo_gt.npy. Deterministic per (object, seed, size, parameters).
"""
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .stack import light_dir
from .synth import HeightFieldRenderer, SynthParams, smooth_noise, bonn_angles

OBJECTS = ("sphere", "bumps")
LIGHT_SETS = ("hemi50", "bonn81")
SPHERE_MAX_TILT_DEG = 70.0
ALBEDO = np.array([0.21, 0.18, 0.15])      # diffuse colour (dark enough that a 4x highlight does not saturate)


@dataclass
class ObjectParams:
    """How a glossy synthetic object is rendered: exponent (Blinn-Phong, 10-200), peak (specular / diffuse
    peak, 0-4), shadows (cast), ambient (level), lights (LIGHT_SETS: "hemi50" or "bonn81"), count and max_theta
    (the hemisphere set's lights and lowest elevation, degrees from the zenith), bits (8 or 16), grey (one-channel
    PNGs), intensities (per-light intensities in lights.json), relief (the bumps' height scale)."""
    exponent: float = 50.0        # Blinn-Phong exponent (10-200)
    peak: float = 1.0             # peak specular / peak diffuse (0-4)
    shadows: bool = True          # cast shadows
    ambient: float = 0.0          # ambient level (times the albedo)
    lights: str = "hemi50"        # LIGHT_SETS
    count: int = 50               # hemi: number of lights
    max_theta: float = 75.0       # hemi: lowest light, degrees from the zenith
    bits: int = 16                # 8 | 16
    grey: bool = False            # one-channel PNGs (a grey albedo)
    intensities: bool = False     # per-light intensities in lights.json (0.6-1.0), applied to the images
    relief: float = 1.0           # bumps: height scale (1: 99 % of the tilts <= 45 degrees); more relief, more shadow


def hemisphere(count, max_theta_deg=75.0):
    """`count` unit directions spread evenly over the cap theta <= max_theta (Fibonacci spiral), (count, 3)."""
    k = np.arange(count) + 0.5
    zmin = np.cos(np.radians(max_theta_deg))
    z = 1.0 - k / count * (1.0 - zmin)
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def light_set(p: ObjectParams):
    """(count, 3) unit light directions of p.lights; an unknown set is refused (ValueError)."""
    if p.lights == "bonn81":
        return np.array([light_dir(t, ph) for t, ph in bonn_angles()])
    if p.lights == "hemi50":
        return hemisphere(p.count, p.max_theta)
    raise ValueError(f"unknown light set {p.lights!r} (choose from {', '.join(LIGHT_SETS)})")


def object_height(name, N, seed=0, relief=1.0):
    """-> (height in pixels (N, N), unit normals (N, N, 3)) with exact normals for the sphere."""
    y, x = np.mgrid[0:N, 0:N] + 0.5
    if name == "sphere":
        R = 0.36 * N / np.sin(np.radians(SPHERE_MAX_TILT_DEG))
        dx, dy = x - N / 2, -(y - N / 2)                  # y up
        r2 = dx * dx + dy * dy
        cap = r2 < (R * np.sin(np.radians(SPHERE_MAX_TILT_DEG))) ** 2
        hz = np.sqrt(np.maximum(R * R - r2, 0.0))
        h = np.where(cap, hz - R * np.cos(np.radians(SPHERE_MAX_TILT_DEG)), 0.0)
        n = np.where(cap[..., None], np.stack([dx, dy, hz], axis=-1) / R, [0.0, 0.0, 1.0])
        return h.astype(np.float32), (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)
    if name == "bumps":
        rng = np.random.default_rng([seed, 7, N])
        h = smooth_noise(rng, N, 0.07 * N)
        h = h - h.min()
        dx = (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1)) / 2.0
        dy = (np.roll(h, 1, axis=0) - np.roll(h, -1, axis=0)) / 2.0
        g = np.percentile(np.hypot(dx, dy), 99.0)          # scaled so that 99 % of the tilts are <= 45 degrees
        h, dx, dy = h * relief / g, dx * relief / g, dy * relief / g
        n = np.stack([-dx, -dy, np.ones_like(h)], axis=-1)
        return h.astype(np.float32), (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)
    raise ValueError(f"unknown object {name!r} (choose from {', '.join(OBJECTS)})")


def render_object(name, N=128, seed=0, p: ObjectParams = None):
    """-> dict(images (S, N, N, 3) float in [0, 1], lights (S, 3), intensity (S,), normal_gt, albedo_gt)."""
    p = p or ObjectParams()
    h, normal = object_height(name, N, seed, p.relief)
    alb = np.repeat(ALBEDO.mean(), 3) if p.grey else ALBEDO
    albedo = np.broadcast_to(alb, (N, N, 3)).astype(np.float32).copy()
    rend = HeightFieldRenderer(h, normal, albedo, np.ones((N, N), np.float32))
    lights = light_set(p)
    rng = np.random.default_rng([seed, 11, len(lights)])
    inten = rng.uniform(0.6, 1.0, len(lights)) if p.intensities else np.ones(len(lights))
    sp = SynthParams(shadows=p.shadows, ks=float(p.peak * alb.mean()), exponent=float(p.exponent),
                     ambient=float(p.ambient), occlusion=0.0, spec_flat=False)
    images = []
    for l, e in zip(lights, inten):
        sp.exposure = float(e)
        images.append(rend.render(l, (0.0, 0.0, 1.0), sp))
    return dict(images=np.stack(images), lights=lights, intensity=inten, normal_gt=normal, albedo_gt=albedo,
                height=h, params=p)


def write_object_stack(out_dir, name, N=128, seed=0, p: ObjectParams = None):
    """Write img_XXX.png + lights.json + normal_gt.npy + albedo_gt.npy into out_dir; -> out_dir / 'lights.json'."""
    import cv2

    p = p or ObjectParams()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res = render_object(name, N, seed, p)
    scale = 65535.0 if p.bits == 16 else 255.0
    entries = []
    for k, (img, l, e) in enumerate(zip(res["images"], res["lights"], res["intensity"])):
        arr = np.rint(np.clip(img, 0.0, 1.0) * scale).astype(np.uint16 if p.bits == 16 else np.uint8)
        arr = arr[:, :, 0] if p.grey else arr[:, :, ::-1]          # OpenCV writes BGR
        fname = f"img_{k:03d}.png"
        ok, buf = cv2.imencode(".png", arr)      # encoded in memory, written by Python: any bytes in the path
        if not ok:
            raise OSError(f"{out_dir / fname}: cannot be encoded as PNG")
        (out_dir / fname).write_bytes(buf.tobytes())
        entry = {"file": fname, "direction": [float(x) for x in l]}
        if p.intensities:
            entry["intensity"] = float(e)
        entries.append(entry)
    (out_dir / "lights.json").write_text(json.dumps({"images": entries}, indent=1))
    np.save(out_dir / "normal_gt.npy", res["normal_gt"])
    np.save(out_dir / "albedo_gt.npy", res["albedo_gt"])
    return out_dir / "lights.json"


def cast_shadow_fraction(name, N=128, seed=0, p: ObjectParams = None):
    """Fraction of the (texel, light) pairs facing the light (n . l > 0) that lie in a cast shadow."""
    from dataclasses import replace

    p = p or ObjectParams()
    lit = render_object(name, N, seed, replace(p, shadows=False, peak=0.0, ambient=0.0))
    sh = render_object(name, N, seed, replace(p, shadows=True, peak=0.0, ambient=0.0))
    facing = np.einsum("hwc,sc->shw", lit["normal_gt"], lit["lights"]) > 0.05
    shadowed = sh["images"].sum(-1) < 0.5 * lit["images"].sum(-1)
    return float((shadowed & facing).sum() / max(facing.sum(), 1))
