"""Plain vectorised numpy version of the structured least squares + probe (the bench's baseline).

Same maths as fit/lstsq.py and fit/lstsq_clipped.py (see their docstrings): one einsum for the running sums,
the shared 3x3 inverse, then the reconstruction and the clipped squared error per ring; texels with clipped samples
solved with their own 3x3 blocks, all at once. `stream_pass_numpy` only reads the samples.
"""
import numpy as np

from .kernel_types import CLIP_HI, CLIP_LO


def stream_pass_numpy(images):
    """Sum of the samples per texel, (H, W, 3): numpy's lower bound (one read of every sample)."""
    return images.sum(axis=0)


def clipped_numpy(images):
    """(S, H, W) bool: the samples no fit may use (fit.kernel_types: saturated, black, not finite)."""
    x = np.nan_to_num(np.asarray(images, np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    fin = np.isfinite(images).all(axis=-1)
    return ~fin | (x >= CLIP_HI).any(axis=-1) | (x <= CLIP_LO).all(axis=-1)


def fit_numpy(images, lights, use=None):
    """images (S, H, W, 3) in [0, 1], lights (S, 3) -> dict(T, n, a, singular). Texels with clipped samples: the
    same least squares over their usable samples with their own 3x3 block (fit.lstsq_clipped)."""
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
    a = 1.0 - n @ lbar
    clip = clipped_numpy(images)
    ys, xs = np.nonzero(clip.any(axis=0))                # texels with clipped samples, all at once
    U = (use[:, None] & ~clip[:, ys, xs]).astype(np.float64)          # (S, K)
    Pk = np.nan_to_num(images[:, ys, xs].astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)   # (S, K, 3)
    L64 = np.asarray(lights, np.float64)
    Nu = U.sum(axis=0)
    lb = (U.T @ L64) / np.maximum(Nu, 1.0)[:, None]
    C = np.einsum("sk,sd,se->kde", U, L64, L64) - Nu[:, None, None] * np.einsum("kd,ke->kde", lb, lb)
    tr = np.trace(C, axis1=1, axis2=2) / 3.0
    ok = (Nu >= min(6, int(use.sum()))) & (tr > 0) & (np.linalg.det(C) > 1e-6 * tr ** 3)
    Tk = np.einsum("sk,skc->kc", U, Pk) / np.maximum(Nu, 1.0)[:, None]
    wk = (Tk * Tk).sum(-1)
    rk = np.einsum("sk,skc,kc,sd->kd", U, Pk, Tk, L64) - (Nu * wk)[:, None] * lb
    good = ok & (wk > 1e-8)
    nk = np.zeros((len(ys), 3))
    if good.any():
        nk[good] = np.linalg.solve(C[good], rk[good][..., None])[..., 0] / wk[good, None]
    unusable = np.zeros(T.shape[:2], bool)
    unusable[ys, xs] = ~ok
    T[ys, xs] = np.where(ok[:, None], Tk, 0.0)
    n[ys, xs] = nk
    a[ys, xs] = 1.0 - (nk * lb).sum(-1)
    sing[ys, xs] = ~good
    sing |= np.linalg.norm(n, axis=-1) < 1e-6
    n[sing] = 0.0
    a = np.where(sing, 0.0, a)
    return {"T": T, "n": n, "a": a, "singular": int(sing.sum()), "unusable": unusable}


def probe_numpy(images, lights, fit, rings):
    """-> (sse per ring label (dict), per-texel MSE); reconstruction T (a + n.l), clipped to [0, 1]."""
    rec = fit["T"][None] * (fit["a"][None] + np.einsum("hwd,sd->shw", fit["n"], lights))[..., None]
    d = images - np.clip(rec, 0.0, 1.0)
    d2 = (d * d).sum(-1)
    return {int(r): float(d2[rings == r].sum()) for r in np.unique(rings)}, d2.mean(axis=0) / 3.0


def fit_probe_numpy(images, lights, rings, use=None):
    """fit_numpy then probe_numpy -> (fit dict, sse per ring label, per-texel MSE)."""
    fit = fit_numpy(images, lights, use)
    sse, mse = probe_numpy(images, np.asarray(lights, np.float64), fit, np.asarray(rings))
    return fit, sse, mse
