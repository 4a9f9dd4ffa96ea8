"""Plain vectorised numpy version of the structured least squares + probe (the bench's baseline).

Same maths as fit/lstsq.py (see its docstring): one einsum for the running sums, the shared 3x3 inverse,
then the reconstruction and the clipped squared error per ring. `stream_pass_numpy` only reads the samples.
"""
import numpy as np


def stream_pass_numpy(images):
    return images.sum(axis=0)


def fit_numpy(images, lights, use=None):
    """images (S, H, W, 3) in [0, 1], lights (S, 3) -> dict(T, n, a, singular)."""
    S = images.shape[0]
    use = np.ones(S, bool) if use is None else np.asarray(use, bool)
    P, Lt = images[use].astype(np.float64), np.asarray(lights, np.float64)[use]
    N = float(len(Lt))
    lbar = Lt.mean(axis=0)
    Cinv = np.linalg.inv(Lt.T @ Lt - N * np.outer(lbar, lbar))     # shared 3x3 (eq. 4.25 after eliminating a)
    T = P.mean(axis=0)                                              # fig. 4.7
    m = np.einsum("shwc,sd->hwcd", P, Lt)                           # m_c = sum_i p_ci l_i
    w = (T * T).sum(-1)
    rhs = np.einsum("hwc,hwcd->hwd", T, m) - N * w[..., None] * lbar
    sing = w <= 1e-8
    n = np.einsum("de,hwe->hwd", Cinv, rhs) / np.where(sing, 1.0, w)[..., None]
    n[sing] = 0.0
    a = np.where(sing, 0.0, 1.0 - n @ lbar)
    return {"T": T, "n": n, "a": a, "singular": int(sing.sum())}


def probe_numpy(images, lights, fit, rings):
    """-> (sse per ring label (dict), per-texel MSE); reconstruction T (a + n.l), clipped to [0, 1]."""
    rec = fit["T"][None] * (fit["a"][None] + np.einsum("hwd,sd->shw", fit["n"], lights))[..., None]
    d = images - np.clip(rec, 0.0, 1.0)
    d2 = (d * d).sum(-1)
    return {int(r): float(d2[rings == r].sum()) for r in np.unique(rings)}, d2.mean(axis=0) / 3.0


def fit_probe_numpy(images, lights, rings, use=None):
    fit = fit_numpy(images, lights, use)
    sse, mse = probe_numpy(images, np.asarray(lights, np.float64), fit, np.asarray(rings))
    return fit, sse, mse
