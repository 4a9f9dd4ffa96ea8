"""Output folder of `clothlab fit`: maps (PNG/NPY), report.json, report.md (tables 4.1-4.3) and figures.

`write_output` writes plain files into the folder it is handed; the app hands it a temporary folder
that replaces DIR as a whole when complete (app/offscreen/atomic.py), so a failure never leaves a half-written DIR.
"""
import json
import math
from pathlib import Path

import numpy as np

from .confidence_map import confidence_score
from .errors import FitError
from .probe import reconstruct

TABLE_41_N = (1, 8, 16, 32, 64, 128, 256, 512, 1024)


def _png(path, arr01, bits=8):
    import cv2

    a = np.clip(np.asarray(arr01, np.float64), 0.0, 1.0)
    if bits == 16:
        img = np.rint(a * 65535.0).astype(np.uint16)
    else:
        img = np.rint(a * 255.0).astype(np.uint8)
    if img.ndim == 3:
        img = np.concatenate([img[:, :, 2::-1], img[:, :, 3:]], axis=2)  # RGB(A) -> BGR(A) for OpenCV
    ok, buf = cv2.imencode(".png", img)       # encoded in memory, written by Python: any bytes in the path
    if not ok:
        raise FitError(f"{path}: cannot be encoded as PNG")
    with open(path, "wb") as f:
        f.write(buf.tobytes())


def encode_normals(normal, convention="opengl"):
    """Unit normals (light frame, y up) -> [0, 1] RGB (eq. 2.11 inverse); directx flips green (y down)."""
    n = np.array(normal, np.float64)
    if convention == "directx":
        n[..., 1] = -n[..., 1]
    return (n + 1.0) * 0.5


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return _clean(o.item())
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    raise TypeError(type(o))


def _clean(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None if math.isnan(o) else ("inf" if o > 0 else "-inf")
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def write_maps(res, d: Path, convention):
    """The FitResult's maps as PNGs (8- and 16-bit normals in `convention`, albedo, ambient, specular, the
    flags) and arrays into folder d."""
    enc = encode_normals(res.normal, convention)
    bg = getattr(res, "background", None)
    if bg is not None and bg.any():             # no data: alpha 0 in the PNGs, NaN in the array
        enc = np.concatenate([enc, (~bg)[..., None].astype(np.float64)], axis=2)
    _png(d / "normal.png", enc)
    _png(d / "normal16.png", enc, bits=16)
    if bg is not None:                          # the no-data flag: white = background (not the object)
        _png(d / "background.png", bg.astype(np.float64))
    np.save(d / "normal.npy", res.normal.astype(np.float32))   # finite everywhere: (0, 0, 1) on the background
    if getattr(res, "kappa", None) is not None:    # conditioning and residual (fit.confidence)
        conf = confidence_score(res.kappa, res.residual)
        if bg is not None:
            conf[bg] = 0.0
        _png(d / "confidence.png", conf)
        np.save(d / "confidence.npy", np.stack([conf, res.kappa.astype(np.float32), res.residual], axis=-1))
    _png(d / "ambient.png", res.ambient[..., None] * res.diffuse)                   # I_A (x) T of eq. 4.14
    _png(d / "diffuse.png", res.diffuse)
    albedo = np.linalg.norm(res.n_raw, axis=-1, keepdims=True) * res.diffuse      # |n| T
    _png(d / "albedo.png", albedo)
    _png(d / "specular.png", np.maximum(res.specular, 0.0))
    np.save(d / "specular.npy", res.specular.astype(np.float32))
    np.save(d / "ambient.npy", res.ambient.astype(np.float32))
    if res.unusable is not None:      # 1 (white) = too few usable samples (clipped) or a singular fit
        _png(d / "unusable.png", res.unusable.astype(np.float64))


def report_md(rep):
    """The report dict as Markdown (report.md): source, method, counts, the per-ring and per-method tables."""
    lines = [f"# BTF fit report: {Path(rep['source']).name}", "",
             f"{rep['samples']} samples ({rep['samples_fitted']} fitted), {rep['size'][0]}x{rep['size'][1]} texels, "
             f"method **{rep['method']}**, view {rep['view'][0]},{rep['view'][1]}, "
             f"singular texels: {rep['singular_texels']}, unusable texels: {rep.get('unusable_texels', 0)}, "
             f"clipped samples: {rep.get('clipped', {}).get('samples', 0)}, undetermined texels: "
             f"{rep.get('undetermined_texels', 0)}, background texels: {rep.get('background_texels', 0)} "
             f"(not fitted: no data).", "",
             f"Seconds: load {rep['seconds']['load']:.3f}, fit {rep['seconds']['fit']:.3f}, "
             f"specular {rep['seconds']['specular']:.3f}, total {rep['seconds']['total']:.3f}.", ""]
    sw = rep["exponent_sweep"]
    lines += ["## Total deviation vs specular exponent (table 4.1)", "",
              "| variant | " + " | ".join(f"n={k}" for k in TABLE_41_N if k <= len(sw["n"])) + " | best n |",
              "|---|" + "---|" * (sum(1 for k in TABLE_41_N if k <= len(sw["n"])) + 1)]
    for v in ("thesis", "improved"):
        vals = " | ".join(f"{sw[v][k - 1]:.4f}" for k in TABLE_41_N if k <= len(sw["n"]))
        lines.append(f"| {v} (eq. {'4.29' if v == 'thesis' else '4.30'}) | {vals} | {rep['exponent'][v]} |")
    rings = list(rep["per_ring_pct"]["none"].keys())
    lines += ["", "## Total and per-ring deviation in % (tables 4.2 / 4.3)", "",
              "| specular | total | " + " | ".join(f"theta={r}" for r in rings) + " |",
              "|---|---|" + "---|" * len(rings)]
    names = {"none": "none", "thesis": f"thesis n={rep['exponent']['thesis']}",
             "improved": f"improved n={rep['exponent']['improved']}"}
    for v in ("none", "thesis", "improved"):
        lines.append(f"| {names[v]} | {rep['total_deviation_pct'][v]:.4f} | "
                     + " | ".join(f"{rep['per_ring_pct'][v][r]:.4f}" for r in rings) + " |")
    lines += ["", f"RMSE {rep['rmse']:.5f}, PSNR {rep['psnr_db']:.2f} dB (improved specular)."]
    if "methods" in rep:
        lines += ["", "## Methods side by side", "",
                  "| method | deviation % (no specular) | angular error mean / median / p95 / p99 (deg) |",
                  "|---|---|---|"]
        for m, d in rep["methods"].items():
            ae = d.get("angular_error_deg")
            ae_s = (f"{ae['mean']:.2f} / {ae['median']:.2f} / {ae['p95']:.2f} / {ae.get('p99', float('nan')):.2f}"
                    if ae else "(no --gt)")
            lines.append(f"| {m} | {d['total_deviation_pct_none']:.4f} | {ae_s} |")
    lines += ["", "Figures: fig_reconstruction.png (4.9/4.13/4.17), fig_difference.png (4.10), "
              "fig_mse_hist.png (4.14/4.15), fig_light_disc.png (4.16), fig_sweep.png (table 4.1).", ""]
    return "\n".join(lines)


def write_figures(res, d: Path):
    """The report's figures (maps, error curves of the exponent sweep) as PNGs into folder d (matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    st, rep = res.stack, res.report
    labels = [int(r) for r in rep["rings"].keys()]
    first = [int(np.flatnonzero(st.rings == lab)[0]) for lab in labels]
    robust = rep["method"] != "thesis"          # the robust methods restore max()
    k_i = rep["exponent"]["improved"]
    h = st.lights + st.view_dir()
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    recs_none, recs_imp = [], []
    for k in first:
        recs_none.append(reconstruct(res.diffuse, res.n_raw, res.ambient, st.lights[k], clamp_ndotl=robust))
        recs_imp.append(recs_none[-1] + (max(h[k, 2], 0.0) ** k_i) * res.specular)
    # fig. 4.9 / 4.13 / 4.17: originals vs reconstructions, first sample of each ring
    fig, ax = plt.subplots(3, len(first), figsize=(2.0 * len(first), 6.4), squeeze=False)
    for c, k in enumerate(first):
        for r, (img, title) in enumerate(((st.images[k], "original"), (recs_none[c], "no specular"),
                                          (recs_imp[c], f"improved n={k_i}"))):
            ax[r, c].imshow(np.clip(img, 0, 1))
            ax[r, c].set_xticks([]), ax[r, c].set_yticks([])
            if r == 0:
                ax[r, c].set_title(f"theta={labels[c]}")
            if c == 0:
                ax[r, c].set_ylabel(title)
    fig.tight_layout()
    fig.savefig(d / "fig_reconstruction.png", dpi=90)
    plt.close(fig)
    # fig. 4.10: difference images, mean of the channels, on one diverging scale stated by the colour bar
    diffs = [(st.images[k] - np.clip(recs_none[c], 0, 1)).mean(axis=-1) for c, k in enumerate(first)]
    lim = float(np.percentile(np.abs(np.stack(diffs)), 99)) or 1e-3
    fig, ax = plt.subplots(1, len(first), figsize=(2.0 * len(first) + 0.8, 2.6), squeeze=False)
    for c, diff in enumerate(diffs):
        im = ax[0, c].imshow(diff, cmap="RdBu_r", vmin=-lim, vmax=lim)
        ax[0, c].set_title(f"theta={labels[c]}: {rep['per_ring_pct']['none'][str(labels[c])]:.3f}%", fontsize=8)
        ax[0, c].set_xticks([]), ax[0, c].set_yticks([])
    fig.colorbar(im, ax=list(ax[0]), shrink=0.8, label="original − reconstruction")
    fig.suptitle(f"difference original - reconstruction (scale ±{lim:.3f}), total "
                 f"{rep['total_deviation_pct']['none']:.4f}%", fontsize=9)
    fig.savefig(d / "fig_difference.png", dpi=90)
    plt.close(fig)
    # fig. 4.14 / 4.15: histograms of per-texel MSE without / with specular
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2), sharey=True)
    hi = float(np.percentile(res.mse["none"], 99.5)) or 1e-6
    bins = np.linspace(0, hi, 60)
    for a, key, title in ((ax[0], "none", "without specular (fig. 4.14)"),
                          (ax[1], "improved", f"with improved specular n={k_i} (fig. 4.15)")):
        a.hist(np.clip(res.mse[key].ravel(), 0, hi), bins=bins, color="steelblue")
        a.set_title(title, fontsize=9)
        a.set_xlabel("per-texel mean squared error")
    ax[0].set_ylabel("texels")
    fig.tight_layout()
    fig.savefig(d / "fig_mse_hist.png", dpi=90)
    plt.close(fig)
    # fig. 4.16: two pixels over all light directions as a disc (rings = theta, angle = phi)
    mse = res.mse["none"]
    H, W = mse.shape
    p_good = np.unravel_index(np.argmin(mse), mse.shape)
    p_bad = np.unravel_index(np.argmax(mse), mse.shape)
    fig, ax = plt.subplots(2, 2, figsize=(6.4, 6.4), subplot_kw={"projection": "polar"})
    hvals = np.maximum(h[:, 2], 0.0) ** k_i
    for r, (py, px) in enumerate((p_good, p_bad)):
        orig = st.images[:, py, px, :]
        nl = st.lights @ res.n_raw[py, px].astype(np.float64)
        if robust:
            nl = np.maximum(nl, 0)
        rec = np.clip(res.diffuse[py, px] * (res.ambient[py, px] + nl)[:, None]
                      + hvals[:, None] * res.specular[py, px], 0, 1)
        for c, (vals, title) in enumerate(((orig, "original"), (rec, "reconstruction"))):
            a = ax[r, c]
            a.scatter(np.radians(st.phi), st.theta, c=np.clip(vals, 0, 1), s=70, edgecolors="none")
            a.set_ylim(0, 90)
            a.set_yticks([0, 15, 30, 45, 60, 75])
            a.set_yticklabels([])
            a.set_facecolor("0.15")
            a.set_title(f"{title} ({px}, {py})", fontsize=8)
    fig.tight_layout()
    fig.savefig(d / "fig_light_disc.png", dpi=90)
    plt.close(fig)
    # table 4.1 as a curve
    fig, a = plt.subplots(figsize=(5, 3.2))
    sw = res.sweep
    none = rep["total_deviation_pct"]["none"]
    for v, eq in (("thesis", "4.29"), ("improved", "4.30")):
        k = rep["exponent"][v]
        line, = a.semilogx(sw["n"], sw[v], label=f"{v} eq. {eq} (best {k})")
        a.plot([k], [sw[v][k - 1]], "o", color=line.get_color())
    a.axhline(none, color="0.5", ls="--", label="no specular")
    lo = min(min(sw["thesis"]), min(sw["improved"]), none)    # zoomed onto the minima: small n lies far above
    hi = none + 2.0 * max(none - lo, 1e-3 * none)
    a.set_ylim(lo - 0.15 * (hi - lo), hi)
    a.set_xlabel("specular exponent n")
    a.set_ylabel("total deviation %")
    a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(d / "fig_sweep.png", dpi=90)
    plt.close(fig)


def write_output(res, out, convention="opengl", figures=True):
    """A FitResult as a material folder (what `clothlab.render.material.load_material` reads): the maps
    (normal.png with alpha 0 on background, ambient, albedo, diffuse, specular, unusable.png, confidence.png and
    float .npy copies), report.json (valid JSON: NaN -> null, inf -> "inf"), report.md and, with figures, the
    figures, as plain files in the folder `out` (created if missing). convention: "opengl" or "directx" green.
    Atomicity is the caller's (the app writes into a temporary). Returns the folder."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    write_maps(res, d, convention)
    (d / "report.json").write_text(json.dumps(_clean(res.report), indent=1, default=_json_default,
                                              allow_nan=False))
    (d / "report.md").write_text(report_md(res.report), encoding="utf-8", errors="backslashreplace")  # (any path bytes)
    if figures:
        write_figures(res, d)
    return d
