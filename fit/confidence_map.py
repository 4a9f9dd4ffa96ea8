"""The bound on a texel's conditioning and the confidence map written beside the normals (numpy only).

kappa = lambda_min / lambda_max of the texel's usable-light moment matrix (fit.confidence computes it); the RMS
residual is what the fit leaves over the texel's samples. confidence = c_kappa * c_residual in [0, 1]:
c_kappa = clip(1 + log10(kappa) / KAPPA_DECADES, 0, 1) (1 at kappa = 1, 0 at MIN_KAPPA), c_residual =
1 / (1 + rms / RESIDUAL_SCALE).
"""
import numpy as np

MIN_KAPPA = 1e-4          # lambda_min / lambda_max below this: the texel's unknowns are not pinned (undetermined)
KAPPA_DECADES = 4.0       # the conditioning score falls from 1 at kappa = 1 to 0 at MIN_KAPPA = 10^-KAPPA_DECADES
RESIDUAL_SCALE = 0.02     # the residual score halves at an RMS residual of this (image units)


def confidence_score(kappa, rms):
    """Per-texel confidence in [0, 1] (float32) from kappa and the RMS residual (arrays of one shape)."""
    kap = np.clip(np.asarray(kappa, np.float64), 1e-30, 1.0)
    cond = np.clip(1.0 + np.log10(kap) / KAPPA_DECADES, 0.0, 1.0)
    res = 1.0 / (1.0 + np.asarray(rms, np.float64) / RESIDUAL_SCALE)
    return (cond * res).astype(np.float32)
