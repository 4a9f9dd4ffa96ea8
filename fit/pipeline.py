"""The whole fit of one stack: least squares (thesis) or a robust variant, probe, specular sweep, comparison.

`fit_stack(stack, FitParams(...), gt=None) -> FitResult` (numpy maps + the report dict). Writing the output
folder is `fit.report.write_output`. The methods: fit.methods (docs/fitting.md).
"""
import time
from dataclasses import dataclass, field

import numpy as np

from .confidence import texel_kappa
from .confidence_map import MIN_KAPPA
from .errors import FitError
from .lstsq import BTFFit
from .mask import object_texels
from .methods import ALIASES, AMBIENT_MODES, METHODS
from .probe import angular_error_deg, ring_summary, rmse_psnr, unit_normals
from .specular import SpecularSweep
from .stack import rank_condition

BLACK_TEXELS_NO_AMBIENT = 0.05   # auto: this fraction of texels with black samples -> no ambient light, a = 0
LIT_OFFSET_MAX = 0.05         # auto: black shadows, but a median LS ambient above this on the lit samples -> fit a
MAX_UNUSABLE = 0.5            # refuse a stack where more than this fraction of the object texels cannot be fitted


@dataclass
class FitParams:
    """How `fit_stack` fits a stack (docs/fitting.md has the methods and their equations).

    method: "thesis" (per-texel least squares, eq. 4.21-4.27), "trimmed", "trimmed-irls" (alias "robust"),
      "ls-irls" (fit.methods lists them and their aliases). view: the Bonn view (tv, pv) to read.
    exclude_rings: theta rings (degrees) left out. normal_convention: "opengl" (green +y up) or "directx".
    linear: sRGB images converted to linear first. kmax: the specular exponent sweep 1..kmax (table 4.1).
    ambient: the robust methods' ambient term, "fit", "zero" (held at 0) or "auto" (held at 0 only where black
      shadows show no offset on the lit samples). trim, trimmed_irls_iters, robust_iters, robust_scale,
      shadow_cos: the robust methods' knobs (each commented below). min_usable: unclipped samples a texel needs.
    compare: also run the other methods for the report's side-by-side table. lobe_refit: the robust methods
      refit the normals (fit.robust_lobe), then a and |n|, with the specular lobe modelled before the sweep.
    Refused by fit_stack (FitError): an unknown method or ambient mode.
    """
    method: str = "thesis"            # METHODS or an ALIASES key
    view: tuple = (0, 0)
    exclude_rings: tuple = ()         # theta rings left out of the fit (e.g. 60, 75)
    normal_convention: str = "opengl"  # green channel +y up ("opengl") or down ("directx")
    linear: bool = False              # sRGB -> linear before fitting
    kmax: int = 1024                  # specular exponent sweep 1..kmax (table 4.1)
    ambient: str = "auto"             # robust methods: "fit", "zero" (held at 0), "auto" (checked, see above)
    trim: tuple = (0.3, 0.3)          # trimmed: darkest and brightest fraction dropped per texel
    trimmed_irls_iters: int = 5       # trimmed-irls: IRLS steps after the trimmed start
    robust_iters: int = 10            # ls-irls: IRLS steps after the LS start
    robust_scale: float = 0.01        # floor of the robust residual scale (q = T.p / |T|^2 has mean 1)
    shadow_cos: float = 0.05          # n.l below this (relative to |n|): attached shadow, weight 0
    min_usable: int = 6               # a texel needs this many unclipped samples (at most the number of lights)
    compare: bool = True              # also run the other methods for the side-by-side table
    lobe_refit: bool = True           # robust methods: n, a, |n| refitted with the lobe modelled before the sweep


@dataclass
class FitResult:
    """What `fit_stack` returns: numpy maps of the stack's size (H, W), rows top to bottom, and the report.

    normal (unit normals, light frame: x right, y up, z out of the surface), n_raw (the fitted n, |n| the albedo
    scale), ambient (a), diffuse (T), specular (the signed specular map L), mse (per-texel mean squared error
    maps for "none", "thesis" and "improved"), report (the dict written to report.json: sizes, deviations,
    exponents, angular errors against a ground truth, counts of background, unusable and undetermined texels),
    sweep: the exponent sweep's curves {"n", "thesis", "improved"}; unusable / background (bool maps), kappa and residual (per-texel conditioning and RMS residual: the
    confidence map). `clothlab.fit.report.write_output(result, folder)` writes it as a material folder.
    """
    normal: np.ndarray                # (H, W, 3) unit normals, light frame
    n_raw: np.ndarray                 # (H, W, 3) fitted n (|n| carries the albedo scale)
    ambient: np.ndarray               # (H, W) a
    diffuse: np.ndarray               # (H, W, 3) T
    specular: np.ndarray              # (H, W, 3) signed specular map L
    mse: dict                         # per-texel MSE maps: none / thesis / improved
    report: dict
    stack: object = None
    sweep: dict = field(default_factory=dict)
    unusable: np.ndarray = None       # (H, W) bool object texels: too few usable samples, singular or undetermined
    background: np.ndarray = None     # (H, W) bool: not the object (mask, or dark in every image): no data
    kappa: np.ndarray = None          # (H, W) conditioning of the usable light directions (fit.confidence)
    residual: np.ndarray = None       # (H, W) RMS residual of the fit over the texel's samples (image units)


def resolve_method(name):
    """A method name or alias (ALIASES) -> the method (METHODS); anything else is refused (FitError)."""
    m = ALIASES.get(name, name)
    if m not in METHODS:
        raise FitError(f"--method must be one of {', '.join(METHODS + tuple(ALIASES))}, got {name!r}")
    return m


def use_mask(stack, exclude):
    """(S,) bool: the samples outside the excluded rings. Refused (FitError): a ring the stack does not have, or
    too few remaining lights to determine the normal."""
    labels = sorted(set(int(r) for r in stack.rings))
    bad = [r for r in exclude if r not in labels]
    if bad:
        raise FitError(f"--exclude-rings: ring {bad[0]} not in {stack.source} (rings: "
                        f"{', '.join(map(str, labels))})")
    use = ~np.isin(stack.rings, list(exclude))
    if use.sum() < 3 or np.linalg.matrix_rank(stack.lights[use], tol=1e-6) < 3:
        raise FitError(f"--exclude-rings {','.join(map(str, exclude))}: the remaining {int(use.sum())} lights of "
                        f"{stack.source} cannot determine the normal; exclude fewer rings")
    return use


def separable_lights(lights):
    """Normal and ambient can be told apart: >= 4 lights, not all in one plane (or on one cone)."""
    return len(lights) >= 4 and rank_condition(lights) >= 1e-6


def run_method(fit, stack, params, method, ambient=True):
    """Run one method on a loaded BTFFit with the params' knobs (ambient: fit a, or hold it at 0) -> the fitted
    n (H, W, 3) as numpy."""
    fr = stack.frontal_index()
    if method == "thesis":
        fit.fit_thesis(fr)
    elif method == "ls-irls":
        fit.fit_robust(fr, iters=params.robust_iters, scale=params.robust_scale, shadow_cos=params.shadow_cos)
    else:
        fit.fit_trimmed(fr, trim=params.trim, irls_iters=params.trimmed_irls_iters if method == "trimmed-irls" else 0,
                        ambient=ambient, scale=params.robust_scale, shadow_cos=params.shadow_cos)
    return fit.n.to_numpy()


def lit_offset(fit, stack, obj):
    """Median over the fitted object texels of the thesis LS ambient over the unclipped samples (in units of the
    texel's mean brightness): what the lit samples carry beyond n . l when the black ones are left out."""
    fit.fit_thesis(stack.frontal_index())
    ok = ~fit.unusable.to_numpy().astype(bool) & ~fit.singular.to_numpy().astype(bool)
    if obj is not None:                              # (None: every texel is the object)
        ok &= obj
    return float(np.median(fit.amb.to_numpy()[ok])) if ok.any() else 0.0


def ambient_check(fit, stack, params, method, separable, obj=None):
    """-> (fit ambient?, report entry). auto: hold it at 0 where shadows are black (no ambient light) and the lit
    samples carry no offset, else fit it. A fitted robust ambient is a poor test (on flat glossy texels the lobe
    pulls it below 0); the offset is the thesis LS's over the unclipped samples: an ambient or a black level on
    the lit samples, which black (clipped) shadows do not show, would bias a fit that holds a at 0."""
    entry = {"mode": params.ambient}
    if method in ("thesis", "ls-irls"):
        entry.update(held_at_zero=False, note=f"{method} always fits the ambient term")
        return True, entry
    if not separable:
        if params.ambient == "fit":
            raise FitError(f"--ambient fit: the lights of {stack.source} cannot separate normal and ambient "
                            "(fewer than 4, or all at one elevation); use --ambient zero")
        entry.update(held_at_zero=True, note="the lights cannot separate normal and ambient")
        return False, entry
    if params.ambient != "auto":
        entry["held_at_zero"] = params.ambient == "zero"
        return params.ambient == "fit", entry
    frac = fit.black_texel_fraction(obj)             # over the object texels: the background is black anyway
    zero = frac >= BLACK_TEXELS_NO_AMBIENT
    check = {"texels_with_black_samples": frac, "threshold": BLACK_TEXELS_NO_AMBIENT,
             "rule": "shadows are black where the stack has no ambient light; held at 0 unless the lit samples "
                     "carry an offset (the thesis LS ambient over the unclipped samples, median over the object "
                     f"texels, above {LIT_OFFSET_MAX})"}
    if zero:
        off = lit_offset(fit, stack, obj)
        check["lit_offset"] = off
        zero = off <= LIT_OFFSET_MAX
    entry.update(held_at_zero=bool(zero), check=check)
    return not zero, entry


def object_or_refuse(stack):
    """-> ((H, W) bool object texels, source): the capture's mask, or the texels not dark in every image."""
    obj, source = object_texels(stack.images, getattr(stack, "mask", None))
    if getattr(stack, "mask", None) is not None:
        source = f"mask {stack.mask_source}" if getattr(stack, "mask_source", "") else "mask"
    if not obj.any():
        H, W = stack.size
        raise FitError(f"{stack.source}: 100% of the {H}x{W} texels cannot be fitted (every texel is dark in every "
                        "image: no usable samples, background only); check the exposure and the lights")
    return obj, source


def fit_stack(stack, params: FitParams = None, gt=None, load_seconds=0.0) -> FitResult:
    """Fit normal, ambient, diffuse and specular maps to one stack (`clothlab.fit.loader.load_stack`).

    params: a FitParams (default: the thesis's least squares). gt: a ground-truth normal map (H, W, 3) for the
    report's angular errors (default: the stack's own, if it has one; zero-length normals are left out).
    Texels outside the object (stack.mask, else those dark in every image) are background: no data, counted apart.
    Texels with too few usable samples, or whose usable light directions cannot determine the normal, are flagged
    unusable, not fitted. Returns a FitResult. Refuses (FitError, one line): a ground truth of another size, an
    unknown method or ambient mode, and a stack where more than half of the object texels cannot be fitted."""
    params = params or FitParams()
    if gt is None and getattr(stack, "gt", None) is not None:
        gt = stack.gt
    method = resolve_method(params.method)
    if params.ambient not in AMBIENT_MODES:
        raise FitError(f"--ambient must be one of {', '.join(AMBIENT_MODES)}, got {params.ambient!r}")
    H, W = stack.size
    if gt is not None and gt.shape != (H, W, 3):
        raise FitError(f"--gt: ground truth has shape {gt.shape}, the stack is {H}x{W} (need ({H}, {W}, 3))")
    use = use_mask(stack, params.exclude_rings)
    obj, obj_source = object_or_refuse(stack)
    separable = separable_lights(stack.lights[use])
    if method in ("thesis", "ls-irls") and not separable:
        raise FitError(f"{stack.source}: the {int(use.sum())} light directions lie in one plane or at one "
                        f"elevation (rank-deficient: normal and ambient cannot be separated), which --method {method} "
                        "needs; add lights at other elevations, or use --method robust")
    t0 = time.perf_counter()
    fit = BTFFit(H, W, stack.samples)
    fit.min_usable = min(int(params.min_usable), int(use.sum()))
    fit.load(stack, use)
    fit_ambient, amb_entry = ambient_check(fit, stack, params, method, separable, obj)
    n = run_method(fit, stack, params, method, fit_ambient)
    # the unknowns each texel's usable lights pin: n, and a where it is fitted (thesis and ls-irls always)
    pins_ambient = fit_ambient or method in ("thesis", "ls-irls")
    kappa, _ = texel_kappa(fit, pins_ambient)
    t_fit = time.perf_counter() - t0

    sing_map = fit.singular.to_numpy().astype(bool) & obj
    unusable_map = fit.unusable.to_numpy().astype(bool) & obj
    undet_map = obj & ~unusable_map & ~sing_map & (kappa < MIN_KAPPA)
    nclip = fit.nclip.to_numpy()
    bad = sing_map | unusable_map | undet_map
    n_obj = int(obj.sum())
    if bad.sum() > MAX_UNUSABLE * n_obj:
        bg = f"; {H * W - n_obj} background texels ({obj_source}) not counted" if n_obj < H * W else ""
        raise FitError(f"{stack.source}: {100.0 * bad.sum() / n_obj:.0f}% of the {n_obj} object texels of {H}x{W} "
                        f"cannot be fitted ({int(unusable_map.sum())} with fewer than {fit.min_usable} usable "
                        f"samples, the others clipped: saturated or black; {int((sing_map & ~unusable_map).sum())} "
                        f"singular: constant or black; {int(undet_map.sum())} whose usable lights do not determine "
                        f"the normal{bg}); check the exposure and that the images differ between lights")
    n = np.where(undet_map[..., None], 0.0, n).astype(np.float32)    # flagged, not fitted: normal (0, 0, 1)

    labels = fit.ring_labels
    counts = [int((stack.rings == lab).sum()) for lab in labels]
    used_rings = sorted(set(int(r) for r in stack.rings[use]))
    none_pct, none_ring, none_mse = ring_summary(fit.ring_sums(), labels, counts, used_rings, H, W)

    restored = method != "thesis"
    t1 = time.perf_counter()
    lobe_e = None
    if restored and params.lobe_refit:  # the diffuse part with the lobe modelled (fit.lobe): the exponent's bias
        lobe_e = fit.refit_with_lobe(params.kmax, fit_ambient)
        n = fit.n.to_numpy()            # normals refitted with the lobe, |n| (the albedo) too
    fit.specular_map()                  # eq. 4.29: the specular stage's input
    sw = SpecularSweep(fit, params.kmax)
    ns, sse_t, sse_i = sw.sweep(restored)
    count = 3.0 * H * W * int(use.sum())
    dev_t, dev_i = 100.0 * sse_t / count, 100.0 * sse_i / count
    k_t, k_i = int(ns[np.argmin(dev_t)]), int(ns[np.argmin(dev_i)])
    sw.probe(k_t, k_i, restored)
    er = sw.err_ring.to_numpy()
    th_pct, th_ring, th_mse = ring_summary(er[0], labels, counts, used_rings, H, W)
    im_pct, im_ring, im_mse = ring_summary(er[1], labels, counts, used_rings, H, W)
    t_spec = time.perf_counter() - t1

    n = np.where((undet_map | ~obj)[..., None], 0.0, n).astype(np.float32)   # no normal: undetermined, background
    normal = unit_normals(n)
    amb = fit.amb.to_numpy()
    T = fit.T.to_numpy()
    L = fit.spec.to_numpy()
    mse_maps = {"none": fit.mse.to_numpy(), "thesis": sw.mse.to_numpy()[0], "improved": sw.mse.to_numpy()[1]}
    rmse, psnr = rmse_psnr(im_mse)
    report = {
        "samples": int(stack.samples),
        "samples_fitted": int(use.sum()),
        "size": [H, W],
        "method": method,
        "method_requested": params.method,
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
        "lobe_refit": ({"exponent": lobe_e, "rule": "robust fits: the normals refitted per texel with the lobe "
                        "q = a + max(n.l, 0) + s max(nhat.h, 0)^e modelled (Gauss-Newton, kept where it lowers the "
                        "robust cost), then a and |n| with q = a + rho max(nhat.l, 0) + s max(nhat.h, 0)^e, e by "
                        "least squares over the texels; the sweep then runs on that diffuse part"}
                       if lobe_e is not None else None),
        "exponent_sweep": {"n": [int(x) for x in ns], "thesis": [float(x) for x in dev_t],
                           "improved": [float(x) for x in dev_i]},
        "rmse": rmse,
        "psnr_db": psnr,
        "rmse_by_variant": {k: rmse_psnr(m)[0] for k, m in (("none", none_mse), ("thesis", th_mse),
                                                             ("improved", im_mse))},
        "singular_texels": int(sing_map.sum()),
        "unusable_texels": int(bad.sum()),
        "object_texels": n_obj,
        "background_texels": int(H * W - n_obj),
        "background": {"source": obj_source, "texels": int(H * W - n_obj),
                       "rule": "background texels are not fitted and not counted as unusable: no data, flagged "
                               "white in background.png and alpha 0 in normal.png/normal16.png; normal.npy holds "
                               "(0, 0, 1) there"},
        "undetermined_texels": int(undet_map.sum()),
        "conditioning": {"min_kappa": MIN_KAPPA, "unknowns": "n and a" if pins_ambient else "n (a held at 0)",
                         "rule": "kappa = lambda_min / lambda_max of the usable lights' moment matrix (centred where "
                                 "the ambient is fitted); below min_kappa the texel is undetermined: flagged in "
                                 "unusable.png, normal (0, 0, 1)",
                         "kappa_median": float(np.median(kappa[obj])) if n_obj else None},
        "clipped": {"samples": int(nclip.sum()), "texels_with_clipped_samples": int((nclip > 0).sum()),
                    "min_usable_samples": int(fit.min_usable),
                    "rule": "a sample with a channel >= 1 - 0.5/255 (saturated), every channel <= 0.5/255 (black) "
                            "or not finite never enters the fit; unusable.png marks texels with too few usable "
                            "samples or a singular fit"},
        "ambient": amb_entry,
        "normal_convention": params.normal_convention,
        "frame": "x = image columns right, y = image rows up, z = out of the surface (towards the camera)",
        "shading": "P = ambient + max(n.l, 0) * albedo + (n_s.h)^exponent.improved * specular "
                   "(eq. 4.14/4.30 with the maps premultiplied: ambient.png = a T, albedo.png = |n| T, "
                   "diffuse.png = T, ambient.npy = a; n_s = (0,0,1))",
    }
    if getattr(stack, "intensity", None) is not None:
        report["light_intensities"] = np.asarray(stack.intensity, float).tolist()     # per light, or RGB triples
    if gt is not None:
        has_truth = np.linalg.norm(gt, axis=-1) > 1e-6      # zero-length ground truth: no truth there
        report["angular_error_deg"] = angular_error_deg(normal, gt, obj & ~bad & has_truth)
        if getattr(stack, "gt_source", ""):
            report["angular_error_deg"]["gt"] = stack.gt_source
    if params.compare:
        # side by side: the other method on the same fields (not timed); the chosen one's maps stay in `normal` etc.
        other = "thesis" if method != "thesis" else ALIASES["robust"]
        cmp = {method: {"total_deviation_pct_none": none_pct}}
        if other != "thesis" or separable:
            n_other = run_method(fit, stack, params, other, fit_ambient or other == "thesis")
            _, _, o_mse = ring_summary(fit.ring_sums(), labels, counts, used_rings, H, W)
            cmp[other] = {"total_deviation_pct_none": 100.0 * o_mse}
            if gt is not None:
                cmp[method]["angular_error_deg"] = report["angular_error_deg"]
                cmp[other]["angular_error_deg"] = angular_error_deg(unit_normals(n_other), gt,
                                                                    obj & ~bad & has_truth)
        report["methods"] = cmp
    report["seconds"]["total"] = round(load_seconds + time.perf_counter() - t0, 4)
    return FitResult(normal=normal, n_raw=n.astype(np.float32), ambient=amb, diffuse=T, specular=L, mse=mse_maps,
                     report=report, stack=stack, sweep={"n": ns, "thesis": dev_t, "improved": dev_i},
                     unusable=bad, background=~obj, kappa=kappa,
                     residual=np.sqrt(np.maximum(mse_maps["none"], 0.0)).astype(np.float32))
