"""Generic photometric stack: a folder of images plus `lights.json`.

lights.json: {"images": [{"file": "a.png", "direction": [x, y, z]}, ...]}  (direction need not be unit)
         or  {"images": [{"file": "a.png", "theta_deg": 30, "phi_deg": 90}, ...]}
each entry may add "intensity": a positive number (the light's relative strength; samples are divided by it).
Directions are in the light frame: x = image columns right, y = image rows up, z = towards the camera.
"""
import json
import math
from pathlib import Path

import numpy as np

from .errors import FitError
from .images import decode_image
from .safe_io import PixelBudget, one_line, read_file
from .stack import Stack, light_dir

RING_STEP_DEG = 15  # generic stacks are grouped into 15-degree theta rings for the per-ring report


def _num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def parse_lights(path: Path):
    """lights.json -> [(file, direction unit vector, intensity)]; every problem names the entry."""
    try:
        doc = json.loads(read_file(path).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise FitError(f"{path}: malformed lights.json ({one_line(e)})") from None
    items = doc.get("images") if isinstance(doc, dict) else None
    if not isinstance(items, list) or not items:
        raise FitError(f"{path}: needs a non-empty list 'images' of {{\"file\": ..., \"direction\": [x, y, z]}}")
    out = []
    for k, it in enumerate(items):
        where = f"{path}: images[{k}]"
        if not isinstance(it, dict) or not isinstance(it.get("file"), str):
            raise FitError(f"{where}: needs a string field 'file'")
        if "direction" in it:
            d = it["direction"]
            if not (isinstance(d, list) and len(d) == 3 and all(_num(x) for x in d)):
                raise FitError(f"{where}: 'direction' must be a list of 3 numbers, got {d!r}")
            d = np.array(d, float)
            n = np.linalg.norm(d)
            if n < 1e-9:
                raise FitError(f"{where}: 'direction' has zero length; give the direction towards the light")
            d = d / n
            if d[2] <= 0.0:
                raise FitError(f"{where}: 'direction' {it['direction']} points below the surface (z <= 0); "
                                "z is towards the camera")
        elif "theta_deg" in it and "phi_deg" in it:
            if not (_num(it["theta_deg"]) and _num(it["phi_deg"])):
                raise FitError(f"{where}: 'theta_deg' and 'phi_deg' must be numbers")
            if not 0.0 <= it["theta_deg"] < 90.0:
                raise FitError(f"{where}: 'theta_deg' must be in [0, 90), got {it['theta_deg']}")
            d = light_dir(float(it["theta_deg"]), float(it["phi_deg"]))
        else:
            raise FitError(f"{where}: needs 'direction' [x, y, z] or 'theta_deg' + 'phi_deg'")
        inten = it.get("intensity", 1.0)
        if not (_num(inten) and inten > 0.0):
            raise FitError(f"{where}: 'intensity' must be a positive finite number, got {inten!r}")
        out.append((it["file"], d, float(inten)))
    return out


def read_stack(folder) -> Stack:
    """A folder of images and lights.json (kind "stack") -> Stack. Refused (FitError naming the file and field):
    a bad lights.json entry, a missing or unreadable image, images of different sizes, too many pixels."""
    folder = Path(folder)
    lights_path = folder / "lights.json"
    entries = parse_lights(lights_path)
    images, pixels = [], PixelBudget(str(folder))
    for name, _, _ in entries:
        p = folder / name
        if not p.is_file():
            raise FitError(f"{lights_path}: image {name!r} listed but {p} does not exist")
        data = read_file(p)
        pixels.take(data, str(p))                     # the header's size, before the pixels are decoded
        img = decode_image(data, str(p))
        if images and img.shape != images[0].shape:
            raise FitError(f"{p}: image size {img.shape[1]}x{img.shape[0]} differs from "
                            f"{images[0].shape[1]}x{images[0].shape[0]} of {folder / entries[0][0]}; all images must match")
        images.append(img)
    lights = np.array([d for _, d, _ in entries])
    inten = np.array([e for _, _, e in entries])
    theta = np.degrees(np.arccos(np.clip(lights[:, 2], -1, 1)))
    phi = np.degrees(np.arctan2(lights[:, 1], lights[:, 0])) % 360.0
    order = np.lexsort((phi, theta))
    theta, phi, lights = theta[order], phi[order], lights[order]
    rings = (np.round(theta / RING_STEP_DEG) * RING_STEP_DEG).astype(int)
    return Stack(images=np.stack(images)[order], lights=lights, theta=theta, phi=phi, rings=rings,
                 names=[str(folder / entries[i][0]) for i in order], source=str(folder), kind="stack",
                 intensity=None if np.all(inten == 1.0) else inten[order])
