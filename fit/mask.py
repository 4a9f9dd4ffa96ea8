"""Object and background texels of a stack: a mask image, or texels dark in every image.

Every real capture shows its object on a background (a black cloth, the dark room) or comes with a mask
(DiLiGenT's `mask.png`). Background texels carry no measurement of the object: they are not fitted, not counted
as unusable and written as no-data (fit.report). Which texels are the object:

  * a mask image (`--mask PNG`, or the `mask.png` of a DiLiGenT folder): a texel is the object where the mask is
    not 0 (any bit depth; grey, RGB or RGBA: the brightest colour channel);
  * otherwise the texels that are dark in some image: brighter than BACKGROUND_LEVEL in at least one channel of
    at least one sample. A texel dark in every image would be refused as unusable anyway (no usable sample).
"""
from pathlib import Path

import numpy as np

from .errors import FitError
from .safe_io import read_image_raw

BACKGROUND_LEVEL = 2.0 / 255.0    # a texel whose every sample and channel is at or below this is background
CHUNK = 8                         # samples reduced at once (bounds the temporary of the dark test)


def dark_everywhere(images: np.ndarray) -> np.ndarray:
    """(S, H, W, 3) float -> (H, W) bool: no sample of the texel exceeds BACKGROUND_LEVEL in any channel
    (non-finite values count as dark)."""
    S, H, W = images.shape[:3]
    bright = np.zeros((H, W), bool)
    for k in range(0, S, CHUNK):
        block = images[k:k + CHUNK]
        bright |= np.any(block > BACKGROUND_LEVEL, axis=(0, 3))     # NaN compares False: dark
    return ~bright


def read_mask(path, size, where=None) -> np.ndarray:
    """A mask PNG (or any image cv2 reads) -> (H, W) bool, True = object. Refused (FitError naming the file) when
    it cannot be read, has another size than the stack, or marks no texel as object."""
    path = Path(path)
    label = where or str(path)
    if not path.is_file():
        raise FitError(f"{label}: mask {path} does not exist")
    arr = read_image_raw(path, f"{label}: mask {path}")
    if arr is None:
        raise FitError(f"{label}: mask {path} cannot be decoded as an image")
    if arr.ndim == 3:
        arr = arr[:, :, :3].max(axis=2) if arr.shape[2] >= 3 else arr[:, :, 0]
    H, W = size
    if arr.shape != (H, W):
        raise FitError(f"{label}: mask size {arr.shape[1]}x{arr.shape[0]} differs from the images' {W}x{H}")
    obj = arr > 0
    if not obj.any():
        raise FitError(f"{label}: mask marks no texel as the object (every pixel is 0)")
    return obj


def object_texels(images: np.ndarray, mask=None):
    """-> ((H, W) bool object texels, source): the mask where given, else the texels not dark everywhere."""
    if mask is not None:
        return np.asarray(mask, bool), "mask"
    return ~dark_everywhere(images), "dark in every image"
