"""The thesis's "Probe": error measures of a reconstruction against the original samples.

total deviation % ("Gesamtabweichung") = 100 * mean over texels, channels and samples of
(original - clip(reconstruction, 0, 1))^2 with values in [0, 1]; also per theta ring, RMSE and PSNR.
"""
import math

import numpy as np


def total_deviation_pct(orig, recon) -> float:
    """Reference definition on arrays of any matching shape (used by tests and numpy_ref)."""
    d = np.asarray(orig, np.float64) - np.clip(np.asarray(recon, np.float64), 0.0, 1.0)
    return float(100.0 * np.mean(d * d))


def rmse_psnr(mse: float):
    """(RMSE, PSNR in dB for a peak of 1) of a mean squared error; PSNR is inf for mse <= 0."""
    rmse = math.sqrt(max(mse, 0.0))
    psnr = float("inf") if mse <= 0 else 10.0 * math.log10(1.0 / mse)
    return rmse, psnr


def ring_summary(err_ring, ring_labels, ring_counts, used_rings, H, W):
    """err_ring: sums of squared errors per ring, either per texel (H, W, >=R) or already summed (>=R,)
    (BTFFit.ring_sums()).

    -> (total % over the used rings, {ring label: %}, mse over the used rings)."""
    err = np.asarray(err_ring, np.float64)
    sums = (err if err.ndim == 1 else err.reshape(H * W, -1).sum(axis=0))[:len(ring_labels)]
    per = {str(lab): float(100.0 * s / (3.0 * H * W * c)) for lab, s, c in zip(ring_labels, sums, ring_counts)}
    used = [k for k, lab in enumerate(ring_labels) if lab in used_rings]
    n_used = sum(ring_counts[k] for k in used)
    mse = float(sums[used].sum() / (3.0 * H * W * n_used))
    return 100.0 * mse, per, mse


def angle_map_deg(normals, gt):
    """Per-texel angle (degrees) between two normal maps (H, W, 3)."""
    a = np.asarray(normals, np.float64)
    b = np.asarray(gt, np.float64)
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0)))


def angular_error_deg(normals, gt, mask=None):
    """Angle between unit normal maps (H, W, 3) -> dict(mean, median, p95, over_30_pct) in degrees, over the
    texels where `mask` (default all; the fit passes its usable texels) and the count it covers."""
    ang = angle_map_deg(normals, gt)
    if mask is not None and np.any(mask):
        ang = ang[np.asarray(mask, bool)]
    ang = ang.ravel()
    return {"mean": float(ang.mean()), "median": float(np.median(ang)), "p95": float(np.percentile(ang, 95)),
            "p99": float(np.percentile(ang, 99)), "max": float(ang.max()),
            "over_30_pct": float(100.0 * np.mean(ang > 30.0)), "over_90_pct": float(100.0 * np.mean(ang > 90.0)),
            "texels": int(ang.size)}


def unit_normals(n):
    """Fitted n (H, W, 3) -> unit normals; (0, 0, 1) where n ~ 0 (singular texels)."""
    nn = np.linalg.norm(n, axis=-1, keepdims=True)
    u = np.where(nn > 1e-12, n / np.maximum(nn, 1e-12), np.array([0.0, 0.0, 1.0], np.float32))
    return u.astype(np.float32)


def reconstruct(T, n, amb, light, spec=None, g=None, exponent=None, clamp_ndotl=False):
    """numpy reconstruction of one sample (H, W, 3) for the figures: T (a + n.l) [+ g^k L]."""
    nl = n @ np.asarray(light, np.float64)
    if clamp_ndotl:
        nl = np.maximum(nl, 0.0)
    rec = T * (amb + nl)[..., None]
    if spec is not None:
        rec = rec + (np.maximum(g, 0.0) ** exponent)[..., None] * spec
    return rec
