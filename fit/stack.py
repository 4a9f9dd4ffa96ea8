"""`Stack`: the photometric stack every fit works on (one view, many lights).

Both readers (`btf_reader`, `stack_reader`) produce one; `check_stack` enforces what every fit needs (>= 3
lights, equal sizes, no light direction twice, directions not all in one plane through the surface point). The
thesis least squares needs more (>= 4 lights, not all in one plane or at one elevation: fit.pipeline checks it).
"""
from dataclasses import dataclass, field

import numpy as np

from .errors import FitError

MIN_LIGHTS = 3       # the normal (3 unknowns) with the ambient held at 0; the thesis fit needs 4 (see above)
DUPLICATE_DEG = 0.5  # two lights closer than this are one light given twice (a copied file, a repeated entry)


def light_dir(theta_deg, phi_deg):
    """eq. 4.28: (sin th cos ph, sin th sin ph, cos th); x = image columns right, y = rows up."""
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)


@dataclass
class Stack:
    """One view under many lights: images float32 (S, H, W, 3) in [0, 1]; lights float64 (S, 3) unit directions
    (light frame, eq. 4.28); theta and phi (S,) in degrees; rings (S,) ring labels (theta groups); names: the
    image files; source: the file or folder read; kind "btf", "stack" or "diligent"; view (tv, pv); intensity:
    (S,) or (S, 3) per-light intensity (None: all 1); mask: (H, W) bool object texels or None, with mask_source;
    gt: (H, W, 3) ground-truth normals or None, with gt_source. `check_stack` refuses what no fit can use."""
    images: np.ndarray            # float32 (S, H, W, 3), values in [0, 1]
    lights: np.ndarray            # float64 (S, 3) unit light directions (light frame)
    theta: np.ndarray             # float (S,) light polar angle in degrees
    phi: np.ndarray               # float (S,) light azimuth in degrees
    rings: np.ndarray             # int (S,) ring label (theta group, degrees)
    names: list = field(default_factory=list)
    source: str = ""
    kind: str = "btf"             # "btf" | "stack" | "diligent"
    view: tuple = (0, 0)
    intensity: np.ndarray = None  # float (S,) or (S, 3) per-light (RGB) intensity, None = all 1: samples divided by it
    mask: np.ndarray = None       # (H, W) bool object texels given with the capture (DiLiGenT mask.png), None = none
    mask_source: str = ""         # the file the mask came from
    gt: np.ndarray = None         # (H, W, 3) ground-truth normals found with the capture (DiLiGenT Normal_gt), or None
    gt_source: str = ""

    @property
    def samples(self):
        """S, the number of images (lights)."""
        return self.images.shape[0]

    @property
    def size(self):
        """(H, W) of the images."""
        return self.images.shape[1], self.images.shape[2]

    def view_dir(self):
        """Camera direction of the selected view (eq. 4.28 on tv, pv); (0, 0, 1) for the frontal view."""
        return light_dir(*self.view)

    def frontal_index(self) -> int:
        """Sample #1 of the thesis: the light closest to the view axis (0, 0, 1)."""
        return int(np.argmax(self.lights[:, 2]))


def rank_condition(lights: np.ndarray) -> float:
    """Smallest/largest eigenvalue of the centred light covariance C = sum (l - lbar)(l - lbar)^T.

    C is the shared 3x3 block of A^T A after eliminating the ambient unknowns (see lstsq.py); it is
    singular exactly when the lights lie in one plane (through the origin or not), i.e. when normal
    and ambient cannot be separated.
    """
    d = lights - lights.mean(axis=0)
    ev = np.linalg.eigvalsh(d.T @ d)
    return float(ev[0] / max(ev[-1], 1e-30))


def check_stack(stack: Stack, where: str):
    """Refuse (FitError naming `where`) fewer than MIN_LIGHTS lights, a light given twice, or light directions
    all in one plane through the surface point."""
    if stack.samples < MIN_LIGHTS:
        raise FitError(f"{where}: only {stack.samples} light(s); the fit needs at least {MIN_LIGHTS} "
                        "(3 unknowns per texel: the normal)")
    check_distinct_lights(stack, where)
    if np.linalg.matrix_rank(np.asarray(stack.lights, np.float64), tol=1e-6) < 3:
        raise FitError(f"{where}: all {stack.samples} light directions lie in one plane through the surface point "
                        "(rank-deficient: the normal cannot be determined); add lights at other elevations")


def check_distinct_lights(stack: Stack, where: str, tol_deg: float = DUPLICATE_DEG):
    """Refuse two samples whose light directions are within `tol_deg` of each other: the same light twice
    would count its photograph twice in the least squares, and two different photographs under one light say
    the scene changed between them."""
    lights = np.asarray(stack.lights, np.float64)
    lights = lights / np.maximum(np.linalg.norm(lights, axis=1, keepdims=True), 1e-30)
    cos_tol = np.cos(np.radians(tol_deg))
    s = len(lights)
    for i0 in range(0, s, 512):                  # (blocks of rows: S x S dot products never held at once)
        dots = lights[i0:i0 + 512] @ lights.T
        rows, cols = np.nonzero((dots > cos_tol) & (np.arange(s)[None, :] > np.arange(i0, i0 + len(dots))[:, None]))
        if len(rows):
            i, j = i0 + int(rows[0]), int(cols[0])
            deg = float(np.degrees(np.arccos(np.clip(dots[rows[0], j], -1.0, 1.0))))
            name = (lambda k: stack.names[k] if k < len(stack.names) else f"sample {k}")
            raise FitError(f"{where}: duplicate light direction: {name(i)} and {name(j)} are lit from directions "
                           f"{deg:.2f} deg apart (at most {tol_deg} deg is one light); remove one")
