"""`load_stack(path)`: pick the reader (DiLiGenT folder, lights.json stack or Bonn layout) and validate the result."""
import time

import numpy as np
from pathlib import Path

from .errors import FitError
from .btf_reader import list_entries, parse_angles, read_btf
from .bonn_layout import check_full_view
from .diligent_reader import is_diligent, read_diligent
from .images import srgb_to_linear
from .stack import check_stack
from .kernel_types import MAX_RINGS
from .stack_reader import RING_STEP_DEG, read_stack


def load_stack(path, view=(0, 0), linear=False, allow_partial=False):
    """Read a capture -> (Stack, seconds it took).

    path: a Bonn BTF zip or its unpacked folder (view picks the (tv, pv) view), a DiLiGenT folder
    (filenames.txt, light_directions.txt, light_intensities.txt, mask.png), or a folder with lights.json.
    linear: sRGB images converted to linear. Raises FitError (one line, names the file) for every bad input,
    also a Bonn view that lacks light directions of its layout, unless allow_partial (fit.bonn_layout).
    docs/fitting.md lists what is read and what is refused."""
    t0 = time.perf_counter()
    path = Path(path)
    if not path.exists():
        raise FitError(f"{path}: no such file or folder; pass a Bonn zip/folder, a DiLiGenT folder or a folder "
                        "with lights.json")
    parsed = None
    if is_diligent(path):
        stack = read_diligent(path)
    elif path.is_dir() and (path / "lights.json").is_file():
        stack = read_stack(path)
    else:
        entries = list_entries(path)
        if not entries:
            raise FitError(f"{path}: empty (no image files found); pass a Bonn zip/folder or a folder with lights.json")
        parsed = [(*a, e) for e in entries if (a := parse_angles(e.basename)) is not None]
        stack = read_btf(path, view=view, parsed=parsed)
    check_stack(stack, str(path))
    if parsed is not None and not allow_partial:
        check_full_view(parsed, stack, str(path))
    if len(np.unique(stack.rings)) > MAX_RINGS:      # unusual sampling: group into 15-degree rings
        stack.rings = (np.round(stack.theta / RING_STEP_DEG) * RING_STEP_DEG).astype(int)
    if linear:
        stack.images = srgb_to_linear(stack.images)
    return stack, time.perf_counter() - t0
