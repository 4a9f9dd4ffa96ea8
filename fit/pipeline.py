"""The whole fit of one stack: least squares (thesis or robust), probe, specular sweep, comparison.

`fit_stack(stack, FitParams(...), gt=None) -> FitResult` (numpy maps + the report dict);
`fit_path(path, params, gt_path)` also loads. Writing the output folder is `fit.report.write_output`.
"""
import time
from dataclasses import dataclass, field

import numpy as np

from fit.errors import FitError
from fit.lstsq import BTFFit
from fit.probe import angular_error_deg, ring_summary, rmse_psnr
from fit.specular import SpecularSweep
from fit.stack import MIN_LIGHTS, rank_condition

METHODS = ("thesis", "robust")


@dataclass
class FitParams:
    method: str = "thesis"            # "thesis" (eq. 4.21-4.27) | "robust" (IRLS, max() restored)
    view: tuple = (0, 0)
    exclude_rings: tuple = ()         # theta rings left out of the fit (e.g. 60, 75)
    normal_convention: str = "opengl"  # green channel +y up ("opengl") or down ("directx")
    linear: bool = False              # sRGB -> linear before fitting
    kmax: int = 1024                  # specular exponent sweep 1..kmax (table 4.1)
    robust_iters: int = 10
    robust_scale: float = 0.01        # floor of the robust residual scale (q = T.p / |T|^2 has mean 1)
    shadow_cos: float = 0.05          # n.l below this (relative to |n|): attached shadow, weight 0
    compare: bool = True              # also run the other method for the side-by-side table


@dataclass
class FitResult:
    normal: np.ndarray                # (H, W, 3) unit normals, light frame
    n_raw: np.ndarray                 # (H, W, 3) fitted n (|n| carries the albedo scale)
    ambient: np.ndarray               # (H, W) a
    diffuse: np.ndarray               # (H, W, 3) T
    specular: np.ndarray              # (H, W, 3) signed specular map L
    mse: dict                         # per-texel MSE maps: none / thesis / improved
    report: dict
    stack: object = None
    sweep: dict = field(default_factory=dict)


def _use_mask(stack, exclude):
    labels = sorted(set(int(r) for r in stack.rings))
    bad = [r for r in exclude if r not in labels]
    if bad:
        raise FitError(f"--exclude-rings: ring {bad[0]} not in {stack.source} (rings: "
                        f"{', '.join(map(str, labels))})")
    use = ~np.isin(stack.rings, list(exclude))
    if use.sum() < MIN_LIGHTS or rank_condition(stack.lights[use]) < 1e-6:
        raise FitError(f"--exclude-rings {','.join(map(str, exclude))}: the remaining {int(use.sum())} lights of "
                        f"{stack.source} cannot determine normal and ambient; exclude fewer rings")
    return use


def _run_method(fit, stack, params, method):
    fr = stack.frontal_index()
    if method == "robust":
        fit.fit_robust(fr, iters=params.robust_iters, scale=params.robust_scale, shadow_cos=params.shadow_cos)
    else:
        fit.fit_thesis(fr)
    n = fit.n.to_numpy()
    return n


def _unit(n):
    nn = np.linalg.norm(n, axis=-1, keepdims=True)
    u = np.where(nn > 1e-12, n / np.maximum(nn, 1e-12), np.array([0.0, 0.0, 1.0], np.float32))
    return u.astype(np.float32)


def fit_stack(stack, params: FitParams = None, gt=None, load_seconds=0.0) -> FitResult:
    params = params or FitParams()
    if params.method not in METHODS:
        raise FitError(f"--method must be one of {', '.join(METHODS)}, got {params.method!r}")
    H, W = stack.size
    if gt is not None and gt.shape != (H, W, 3):
        raise FitError(f"--gt: ground truth has shape {gt.shape}, the stack is {H}x{W} (need ({H}, {W}, 3))")
    use = _use_mask(stack, params.exclude_rings)
    t0 = time.perf_counter()
    fit = BTFFit(H, W, stack.samples)
    fit.load(stack, use)
    robust = params.method == "robust"
    n = _run_method(fit, stack, params, params.method)
    t_fit = time.perf_counter() - t0

    labels = fit.ring_labels
    counts = [int((stack.rings == lab).sum()) for lab in labels]
    used_rings = sorted(set(int(r) for r in stack.rings[use]))
    none_pct, none_ring, none_mse = ring_summary(fit.ring_sums(), labels, counts, used_rings, H, W)

    t1 = time.perf_counter()
    fit.specular_map()                  # eq. 4.29: the specular stage's input
    sw = SpecularSweep(fit, params.kmax)
    ns, sse_t, sse_i = sw.sweep(robust)
    count = 3.0 * H * W * int(use.sum())
    dev_t, dev_i = 100.0 * sse_t / count, 100.0 * sse_i / count
    k_t, k_i = int(ns[np.argmin(dev_t)]), int(ns[np.argmin(dev_i)])
    sw.probe(k_t, k_i, robust)
    er = sw.err_ring.to_numpy()
    th_pct, th_ring, th_mse = ring_summary(er[0], labels, counts, used_rings, H, W)
    im_pct, im_ring, im_mse = ring_summary(er[1], labels, counts, used_rings, H, W)
    t_spec = time.perf_counter() - t1

    sing = int(fit.singular.to_numpy().sum())
    normal = _unit(n)
    amb = fit.amb.to_numpy()
    T = fit.T.to_numpy()
    L = fit.spec.to_numpy()
    mse_maps = {"none": fit.mse.to_numpy(), "thesis": sw.mse.to_numpy()[0], "improved": sw.mse.to_numpy()[1]}
    rmse, psnr = rmse_psnr(im_mse)
    report = {
        "samples": int(stack.samples),
        "samples_fitted": int(use.sum()),
        "size": [H, W],
        "method": params.method,
        "source": stack.source,
        "input_kind": stack.kind,
        "view": list(stack.view),
        "linear": bool(params.linear),
        "exclude_rings": list(params.exclude_rings),
        "rings": {str(lab): c for lab, c in zip(labels, counts)},
        "seconds": {"load": round(load_seconds, 4), "fit": round(t_fit, 4), "specular": round(t_spec, 4)},
        "total_deviation_pct": {"none": none_pct, "thesis": th_pct, "improved": im_pct},
        "per_ring_pct": {"none": none_ring, "thesis": th_ring, "improved": im_ring},
        "exponent": {"thesis": k_t, "improved": k_i},
        "exponent_sweep": {"n": [int(x) for x in ns], "thesis": [float(x) for x in dev_t],
                           "improved": [float(x) for x in dev_i]},
        "rmse": rmse,
        "psnr_db": psnr,
        "rmse_by_variant": {k: rmse_psnr(m)[0] for k, m in (("none", none_mse), ("thesis", th_mse),
                                                             ("improved", im_mse))},
        "singular_texels": sing,
        "normal_convention": params.normal_convention,
        "frame": "x = image columns right, y = image rows up, z = out of the surface (towards the camera)",
        "shading": "P = ambient + max(n.l, 0) * albedo + (n_s.h)^exponent.improved * specular "
                   "(eq. 4.14/4.30 with the maps premultiplied: ambient.png = a T, albedo.png = |n| T, "
                   "diffuse.png = T, ambient.npy = a; n_s = (0,0,1))",
    }
    if gt is not None:
        report["angular_error_deg"] = angular_error_deg(normal, gt)
    if params.compare:
        # side by side: the other method on the same fields (not timed); the chosen one's maps stay in `normal` etc.
        other = "thesis" if robust else "robust"
        n_other = _run_method(fit, stack, params, other)
        _, _, o_mse = ring_summary(fit.ring_sums(), labels, counts, used_rings, H, W)
        cmp = {params.method: {"total_deviation_pct_none": none_pct},
               other: {"total_deviation_pct_none": 100.0 * o_mse}}
        if gt is not None:
            cmp[params.method]["angular_error_deg"] = report["angular_error_deg"]
            cmp[other]["angular_error_deg"] = angular_error_deg(_unit(n_other), gt)
        report["methods"] = cmp
    report["seconds"]["total"] = round(load_seconds + time.perf_counter() - t0, 4)
    return FitResult(normal=normal, n_raw=n.astype(np.float32), ambient=amb, diffuse=T, specular=L, mse=mse_maps,
                     report=report, stack=stack, sweep={"n": ns, "thesis": dev_t, "improved": dev_i})
