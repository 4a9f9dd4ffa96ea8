"""Decoding one photograph into float RGB in [0, 1] (JPEG, 8/16-bit PNG, RGB or grey).

Corrupt, truncated or non-image files raise `FitError` naming the file, so a broken
download never turns into a silently wrong fit.
"""
import io
import struct
import warnings

import numpy as np

from .errors import FitError
from .safe_io import declared_size, folded_stderr, one_line

PNG_SIG = b"\x89PNG\r\n\x1a\n"
IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff")


def is_image_name(name: str) -> bool:
    """True when the file name ends in an image suffix the readers decode (IMAGE_EXTS, any case)."""
    return name.lower().endswith(IMAGE_EXTS)


def _to_rgb_float(arr: np.ndarray, scale: float) -> np.ndarray:
    arr = arr.astype(np.float32) / scale
    if arr.ndim == 2:
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    elif arr.shape[2] == 4:
        arr = arr[:, :, :3]          # alpha is not part of the measurement
    elif arr.shape[2] == 2:          # grey + alpha
        arr = np.repeat(arr[:, :, :1], 3, axis=2)
    return np.ascontiguousarray(arr)


def decode_image(data: bytes, where: str) -> np.ndarray:
    """bytes of one image file -> float32 (H, W, 3) in [0, 1]. The header's size is checked before the pixels
    are decoded (fit/safe_io.py)."""
    declared_size(data, where)
    if data[:8] == PNG_SIG:
        import cv2

        # A PNG without its IEND chunk is truncated even if zlib happened to decode.
        if b"IEND" not in data[-32:]:
            raise FitError(f"{where}: truncated PNG (no IEND chunk); re-download or re-export the image")
        with folded_stderr() as said:           # libpng's and OpenCV's warnings: into the error, if one
            arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise FitError(f"{where}: corrupt PNG (cannot be decoded{': ' + said.text if said.text else ''}); "
                           "re-export the image")
        if arr.ndim == 3 and arr.shape[2] >= 3:  # OpenCV gives BGR(A)
            arr = arr[:, :, [2, 1, 0] + ([3] if arr.shape[2] == 4 else [])]
        scale = 65535.0 if arr.dtype == np.uint16 else 255.0
        return _to_rgb_float(arr, scale)
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # (PIL's EXIF and palette warnings: the pixels are what counts)
            im = Image.open(io.BytesIO(data))
            im.load()  # raises OSError on a truncated JPEG ("image file is truncated")
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                return _to_rgb_float(np.asarray(im, dtype=np.uint16 if im.mode.startswith("I;16") else np.int32),
                                     65535.0)
            if im.mode not in ("RGB", "L"):
                im = im.convert("RGB")
            return _to_rgb_float(np.asarray(im), 255.0)
    except UnidentifiedImageError:
        raise FitError(f"{where}: not an image file (the name says image, the bytes do not)") from None
    except (OSError, SyntaxError, ValueError, EOFError, IndexError, KeyError, TypeError, struct.error,
            Image.DecompressionBombError) as e:
        raise FitError(f"{where}: corrupt or truncated image ({one_line(e)})") from None


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 decoding (used by --linear)."""
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)
