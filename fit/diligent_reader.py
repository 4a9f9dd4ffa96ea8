"""Reader for the DiLiGenT layout (the photometric-stereo benchmark's folders), read as it is.

A folder with
  filenames.txt          one image file name per line (the order of the two files below);
  light_directions.txt   one light direction "x y z" per line: x right, y up, z towards the viewer (the light
                         frame of every fit here); need not be unit length;
  light_intensities.txt  one RGB triple "r g b" per line: each image is divided by its triple, channel by channel
                         (the clipping test runs on the image as recorded, fit.kernel_types);
  mask.png               optional: the object (non-zero) on its background; used without asking;
  the images             16-bit (or 8-bit) RGB or grey PNGs of one size;
  ground truth           optional: Normal_gt.mat (MATLAB level 5, fit.matfile; the first (H, W, 3) array),
                         or Normal_gt.npy / normal_gt.npy, or Normal_gt.png (n = 2 v - 1, green +y up).
Every problem is a FitError naming the file and the line.

Images are decoded with OpenCV (IMREAD_UNCHANGED, whole arrays, no per-pixel Python) on a few threads straight
into the float32 stack.
"""
import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .errors import FitError
from .mask import read_mask
from .safe_io import folded_stderr, read_image_raw
from .stack import Stack

FILES = ("filenames.txt", "light_directions.txt")
RING_STEP_DEG = 15          # lights grouped into 15-degree theta rings for the per-ring report
GT_NAMES = ("Normal_gt.mat", "Normal_gt.npy", "normal_gt.npy", "Normal_gt.png")
THREADS = 4


def is_diligent(folder: Path) -> bool:
    """True when folder holds the DiLiGenT layout's files (filenames.txt and light_directions.txt)."""
    return folder.is_dir() and all((folder / f).is_file() for f in FILES)


def _rows(path: Path, width: int, what: str):
    """Whitespace- or comma-separated numbers, `width` per non-empty line -> float64 (n, width)."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise FitError(f"{path}: cannot be read ({e})") from None
    rows = []
    for no, line in enumerate(text.splitlines(), 1):
        parts = line.replace(",", " ").split()
        if not parts:
            continue
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            raise FitError(f"{path}: line {no}: {what} must be {width} numbers, got {line.strip()!r}") from None
        if len(vals) != width or not all(math.isfinite(v) for v in vals):
            raise FitError(f"{path}: line {no}: {what} must be {width} finite numbers, got {line.strip()!r}")
        rows.append(vals)
    if not rows:
        raise FitError(f"{path}: no {what} (empty file)")
    return np.array(rows, np.float64)


def read_lights(folder: Path, count: int):
    """-> (unit directions (S, 3), RGB intensities (S, 3) or None)."""
    lp = folder / "light_directions.txt"
    L = _rows(lp, 3, "a light direction")
    if len(L) != count:
        raise FitError(f"{lp}: {len(L)} light directions for the {count} images of filenames.txt")
    norm = np.linalg.norm(L, axis=1)
    for k in np.flatnonzero(norm < 1e-9):
        raise FitError(f"{lp}: line {k + 1}: zero-length light direction")
    L = L / norm[:, None]
    for k in np.flatnonzero(L[:, 2] <= 0.0):
        raise FitError(f"{lp}: line {k + 1}: light direction points away from the viewer (z <= 0; z is towards "
                        "the viewer)")
    ip = folder / "light_intensities.txt"
    if not ip.is_file():
        return L, None
    inten = _rows(ip, 3, "an RGB light intensity")
    if len(inten) != count:
        raise FitError(f"{ip}: {len(inten)} intensities for the {count} images of filenames.txt")
    for k in np.flatnonzero(np.any(inten <= 0.0, axis=1)):
        raise FitError(f"{ip}: line {k + 1}: intensities must be positive, got {inten[k].tolist()}")
    return L, inten


def _decode_into(out, k, path: Path, shape):
    """Decode image k into out[k] (float32 RGB in [0, 1]); -> an error message or None."""
    try:
        arr = read_image_raw(path, fold=False)          # (read_images folds stderr around all threads)
    except FitError as e:
        return str(e)
    if arr is None:
        return f"{path}: missing or not a decodable image"
    if arr.shape[:2] != shape:
        return (f"{path}: image size {arr.shape[1]}x{arr.shape[0]} differs from {shape[1]}x{shape[0]} of the "
                "first image; all images must match")
    scale = np.float32(1.0 / (65535.0 if arr.dtype == np.uint16 else 255.0))
    if arr.dtype not in (np.uint8, np.uint16):
        return f"{path}: {arr.dtype} pixels; 8- or 16-bit images are read"
    if arr.ndim == 2:
        np.multiply(arr[:, :, None], scale, out=out[k], casting="unsafe")
    else:
        np.multiply(arr[:, :, 2::-1] if arr.shape[2] >= 3 else arr[:, :, :1], scale, out=out[k], casting="unsafe")
    return None


def read_images(paths, threads=THREADS) -> np.ndarray:
    """Image files -> float32 (S, H, W, 3) in [0, 1], decoded in parallel into one preallocated array."""
    first = read_image_raw(paths[0])
    if first is None:
        raise FitError(f"{paths[0]}: missing or not a decodable image")
    shape = first.shape[:2]
    out = np.empty((len(paths), *shape, 3), np.float32)
    with folded_stderr(), ThreadPoolExecutor(max_workers=threads) as pool:
        errors = list(pool.map(lambda kp: _decode_into(out, kp[0], kp[1], shape), enumerate(paths)))
    for e in errors:
        if e:
            raise FitError(e)
    return out


def load_normals(p: Path) -> np.ndarray:
    """A normal map file -> float64 (H, W, C): .mat (the array named Normal_gt, else the first (H, W, 3) one), .npy,
    or an RGB PNG (n = 2 v - 1, green +y up)."""
    p = Path(p)
    if p.suffix.lower() == ".mat":
        from .matfile import read_mat_arrays

        arrays = read_mat_arrays(p)
        cand = [a for a in arrays.values() if a.ndim == 3 and a.shape[2] == 3]
        if not cand:
            found = ", ".join(f"{k} {v.shape}" for k, v in arrays.items()) or "none"
            raise FitError(f"{p}: no (H, W, 3) numeric array (found {found})")
        return arrays.get("Normal_gt", cand[0])
    if p.suffix.lower() == ".png":
        v = read_image_raw(p)
        if v is None or v.ndim != 3 or v.shape[2] < 3:
            raise FitError(f"{p}: not an RGB image")
        return 2.0 * v[:, :, 2::-1].astype(np.float64) / (65535.0 if v.dtype == np.uint16 else 255.0) - 1.0
    try:
        arr = np.load(p)
    except (OSError, ValueError) as e:
        raise FitError(f"{p}: cannot be read as a .npy array ({e})") from None
    if not np.issubdtype(arr.dtype, np.number):
        raise FitError(f"{p}: holds {arr.dtype}, not numbers")
    return np.asarray(arr, np.float64)


def check_normals(gt, size, where) -> np.ndarray:
    """Finite normals of shape (H, W, 3) -> unit float32; zero-length ones (no truth there, e.g. outside the object)
    stay 0 and are left out of the angular errors."""
    if gt.shape != (*size, 3) or not np.all(np.isfinite(gt)):
        raise FitError(f"{where}: ground truth must be finite normals of shape ({size[0]}, {size[1]}, 3), "
                        f"got {gt.shape}")
    nn = np.linalg.norm(gt, axis=-1, keepdims=True)
    return np.where(nn > 1e-6, gt / np.maximum(nn, 1e-12), 0.0).astype(np.float32)


def read_ground_truth(folder: Path, size):
    """-> (normals (H, W, 3) float32 or None, file): the first of GT_NAMES in the folder."""
    for name in GT_NAMES:
        p = folder / name
        if p.is_file():
            return check_normals(load_normals(p), size, str(p)), str(p)
    return None, ""


def read_diligent(folder) -> Stack:
    """A DiLiGenT-layout folder -> Stack (kind "diligent"): the images of filenames.txt, their light directions
    and intensities, mask.png and the ground truth (Normal_gt) where present. Refused (FitError naming the file and line):
    unreadable or inconsistent files."""
    folder = Path(folder)
    fp = folder / "filenames.txt"
    try:
        names = [ln.strip() for ln in fp.read_text().splitlines() if ln.strip()]
    except (OSError, UnicodeDecodeError) as e:
        raise FitError(f"{fp}: cannot be read ({e})") from None
    if not names:
        raise FitError(f"{fp}: no image file names")
    for no, n in enumerate(names, 1):
        if not (folder / n).is_file():
            raise FitError(f"{fp}: line {no}: image {n!r} listed but {folder / n} does not exist")
    lights, inten = read_lights(folder, len(names))
    theta = np.degrees(np.arccos(np.clip(lights[:, 2], -1, 1)))
    phi = np.degrees(np.arctan2(lights[:, 1], lights[:, 0])) % 360.0
    order = np.lexsort((phi, theta))                  # grouped by ring, as every fit needs
    images = read_images([folder / names[i] for i in order])
    size = images.shape[1:3]
    mask = read_mask(folder / "mask.png", size) if (folder / "mask.png").is_file() else None
    gt, gt_src = read_ground_truth(folder, size)
    rings = (np.round(theta / RING_STEP_DEG) * RING_STEP_DEG).astype(int)
    return Stack(images=images, lights=lights[order], theta=theta[order], phi=phi[order], rings=rings[order],
                 names=[str(folder / names[i]) for i in order], source=str(folder), kind="diligent",
                 intensity=None if inten is None else inten[order], mask=mask,
                 mask_source=str(folder / "mask.png") if mask is not None else "", gt=gt, gt_source=gt_src)
