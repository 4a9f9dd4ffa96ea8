"""Small synthetic stacks shared by the tests/test_fit_*.py files (sizes 16-64, generated in seconds)."""
import json
import zipfile
from pathlib import Path

import numpy as np

from clothlab.fit.synth import HeightFieldRenderer, SynthParams, height_and_albedo, normals_from_height, params_for, write_bonn
from clothlab.fit.stack import light_dir

AMBIENT = 0.15


def lambert_params(**kw):
    """Lambert only: no shadows, no specular, no occlusion, lossless 8-bit PNG, gentle relief (n.l > 0 for all)."""
    base = dict(shadows=False, ks=0.0, occlusion=0.0, ambient=AMBIENT, jpeg_quality=0, relief_px=4.5,
                views=((0, 0),))
    base.update(kw)
    return params_for("polyacryl", **base)


def bonn(tmp, material="wool", N=32, seed=0, params=None, **kw):
    """-> (zip path, normal_gt, albedo_gt)."""
    d = Path(tmp) / f"{material}_{N}_{seed}"
    z = write_bonn(d, material, N=N, seed=seed, params=params, **kw)
    return z, np.load(d / "normal_gt.npy"), np.load(d / "albedo_gt.npy")


def extract(zpath, dest):
    dest = Path(dest)
    with zipfile.ZipFile(zpath) as zf:
        zf.extractall(dest)
    return dest


def generic_stack(folder, N=32, lights=None, bits=16, grey=False, seed=0):
    """A lights.json stack of Lambert renders at arbitrary directions; -> (folder, normal_gt)."""
    import cv2

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    if lights is None:
        th = rng.uniform(5, 60, 14)
        ph = rng.uniform(0, 360, 14)
        lights = light_dir(th, ph)
    h01, albedo = height_and_albedo("polyacryl", N, rng)
    if grey:
        albedo = np.repeat(albedo.mean(axis=2, keepdims=True), 3, axis=2)
    hpx = (h01 * 0.9 * N / 256.0 * 8).astype(np.float32)
    normal = normals_from_height(hpx)
    p = SynthParams(shadows=False, ks=0.0, occlusion=0.0, ambient=AMBIENT)
    rend = HeightFieldRenderer(hpx, normal, albedo.astype(np.float32), np.ones_like(hpx))
    entries = []
    for k, l in enumerate(lights):
        img = rend.render(l, (0.0, 0.0, 1.0), p)
        scale = 65535.0 if bits == 16 else 255.0
        arr = np.rint(img * scale).astype(np.uint16 if bits == 16 else np.uint8)
        arr = arr[:, :, 0] if grey else arr[:, :, ::-1]
        name = f"img_{k:02d}.png"
        cv2.imwrite(str(folder / name), arr)
        if k % 2:
            t = float(np.degrees(np.arccos(l[2])))
            ph = float(np.degrees(np.arctan2(l[1], l[0])))
            entries.append({"file": name, "theta_deg": t, "phi_deg": ph})
        else:
            entries.append({"file": name, "direction": [float(x) * 3.0 for x in l]})   # not unit on purpose
    (folder / "lights.json").write_text(json.dumps({"images": entries}))
    return folder, normal
