"""Test material in the DiLiGenT layout: a sphere on a black background, with ground truth.

`write_diligent(out_dir, ...)` writes what fit.diligent_reader reads: 16-bit RGB PNGs `001.png ...`,
filenames.txt, light_directions.txt (x right, y up, z towards the viewer), light_intensities.txt (one RGB triple
per light, 0.6-1.0 per channel, applied to the image: the reader divides it out), mask.png and Normal_gt.mat
(fit.matfile; zero outside the object, as DiLiGenT's). Shading: P = e_k (albedo (ambient + max(n . l, 0)) +
ks max(n . h, 0)^exponent) on the sphere (attached shadows exactly 0 when ambient = 0), 0 on the background.
Deterministic per (size, seed, parameters); numpy only, whole arrays.
"""
from pathlib import Path

import numpy as np

from .matfile import write_mat

ALBEDO = np.array([0.55, 0.45, 0.35])


def sphere_normals(H, W, radius=0.42):
    """-> (normals (H, W, 3), mask (H, W)) of a sphere of radius `radius` x min(H, W) centred in the image."""
    y, x = np.mgrid[0:H, 0:W] + 0.5
    R = radius * min(H, W)
    dx, dy = (x - W / 2) / R, -(y - H / 2) / R            # y up
    r2 = dx * dx + dy * dy
    mask = r2 < 0.999
    n = np.stack([dx, dy, np.sqrt(np.maximum(1.0 - r2, 0.0))], axis=-1)
    n = np.where(mask[..., None], n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12), 0.0)
    return n, mask


def render_sphere(H, W, lights, intensities, ambient=0.0, peak=0.0, exponent=50.0, radius=0.42):
    """-> float (S, H, W, 3) in [0, 1] (clipped), normals, mask."""
    n, mask = sphere_normals(H, W, radius)
    out = np.empty((len(lights), H, W, 3))
    h = lights + np.array([0.0, 0.0, 1.0])
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    for k, (l, e) in enumerate(zip(lights, intensities)):
        nl = np.maximum(n @ l, 0.0)
        spec = peak * ALBEDO.mean() * np.where(nl > 0.0, np.maximum(n @ h[k], 0.0) ** exponent, 0.0)
        img = ALBEDO * (ambient + nl)[..., None] + spec[..., None]
        out[k] = np.where(mask[..., None], img * e, 0.0)
    return np.clip(out, 0.0, 1.0), n, mask


def write_diligent(out_dir, H=64, W=64, count=96, max_theta=60.0, seed=0, ambient=0.0, peak=0.0, exponent=50.0,
                   bits=16):
    """Write the DiLiGenT-layout folder; -> out_dir."""
    from .synth_objects import hemisphere

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([seed, 96])
    lights = hemisphere(count, max_theta)
    inten = rng.uniform(0.6, 1.0, (count, 3))
    images, normals, mask = render_sphere(H, W, lights, inten, ambient, peak, exponent)
    scale = 65535.0 if bits == 16 else 255.0
    names = []
    for k, img in enumerate(images):
        name = f"{k + 1:03d}.png"
        arr = np.rint(img * scale).astype(np.uint16 if bits == 16 else np.uint8)[:, :, ::-1]   # BGR for OpenCV
        write_png(out_dir / name, arr)
        names.append(name)
    (out_dir / "filenames.txt").write_text("\n".join(names) + "\n")
    np.savetxt(out_dir / "light_directions.txt", lights, fmt="%.8f")
    np.savetxt(out_dir / "light_intensities.txt", inten, fmt="%.8f")
    write_png(out_dir / "mask.png", mask.astype(np.uint8) * 255)
    write_mat(out_dir / "Normal_gt.mat", "Normal_gt", normals)
    return out_dir


def write_png(path, arr):
    """A PNG encoded in memory and written by Python (any bytes in the path)."""
    import cv2

    ok, buf = cv2.imencode(".png", arr)
    if not ok:
        raise OSError(f"{path}: cannot be encoded as PNG")
    with open(path, "wb") as f:
        f.write(buf.tobytes())
