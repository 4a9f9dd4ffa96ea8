"""Where each fit method fails (fit.synth_objects, ground truth known): angular error against the highlight
strength (peak specular 0-4x the diffuse) and against the fraction of lights in cast shadow, each method's time;
and the fitted specular exponent against the synthetic truth (10-200).

A method fails at a point where its mean angular error exceeds FAIL_MEAN_DEG or more than FAIL_OVER30_PCT of the
texels are more than 30 degrees off (the robust fit's targets)."""
import time

import numpy as np

from clothlab.app.bench import common as B

METHODS = ("thesis", "exclude-rings", "trimmed", "trimmed-irls", "ls-irls")
PEAKS = (0.0, 0.5, 1.0, 2.0, 4.0)
RELIEFS = (0.25, 0.5, 1.0, 2.0, 3.0, 4.0)
EXPONENTS = (10, 25, 50, 100, 200)
FAIL_MEAN_DEG = 3.0
FAIL_OVER30_PCT = 0.5
EXCLUDE = (60, 75)


def _stack(name, N, p):
    """Render in memory (no files): the Stack the lights.json reader would give, sorted into rings the same way."""
    from clothlab.fit.stack import Stack
    from clothlab.fit.stack_reader import RING_STEP_DEG
    from clothlab.fit.synth_objects import render_object

    r = render_object(name, N, 0, p)
    L = r["lights"]
    theta = np.degrees(np.arccos(np.clip(L[:, 2], -1, 1)))
    phi = np.degrees(np.arctan2(L[:, 1], L[:, 0])) % 360.0
    order = np.lexsort((phi, theta))
    imgs = np.rint(np.clip(r["images"], 0, 1) * 65535.0) / 65535.0                 # what a 16-bit PNG holds
    rings = (np.round(theta[order] / RING_STEP_DEG) * RING_STEP_DEG).astype(int)
    st = Stack(images=imgs[order].astype(np.float32), lights=L[order], theta=theta[order], phi=phi[order],
               rings=rings, source=f"{name} (synthetic)", kind="stack")
    return st, r["normal_gt"]


def _errors(stack, gt, with_exponent=False):
    """-> {method: dict(mean, over_30_pct, seconds[, exponent])} on one stack."""
    from clothlab.fit.lstsq import BTFFit
    from clothlab.fit.pipeline import FitParams, ambient_check, run_method, separable_lights
    from clothlab.fit.probe import angular_error_deg, unit_normals
    from clothlab.fit.specular import SpecularSweep

    H, W = stack.size
    fit = BTFFit(H, W, stack.samples)
    fit.load(stack)
    fp = FitParams()
    out = {}
    for m in METHODS:
        method = "thesis" if m == "exclude-rings" else m
        use = ~np.isin(stack.rings, EXCLUDE) if m == "exclude-rings" else np.ones(stack.samples, bool)
        fit.set_lights(stack.lights, stack.rings, use)
        amb, _ = ambient_check(fit, stack, fp, method, separable_lights(stack.lights[use]))
        run_method(fit, stack, fp, method, amb)                      # warm-up (compiles once per process)
        t0 = time.perf_counter()
        run_method(fit, stack, fp, method, amb)
        sec = time.perf_counter() - t0
        bad = fit.singular.to_numpy().astype(bool) | fit.unusable.to_numpy().astype(bool)
        ae = angular_error_deg(unit_normals(fit.n.to_numpy()), gt, ~bad)
        r = {"mean": ae["mean"], "median": ae["median"], "p95": ae["p95"], "p99": ae["p99"],
             "over_30_pct": ae["over_30_pct"], "over_90_pct": ae["over_90_pct"], "seconds": sec,
             "fails": ae["mean"] > FAIL_MEAN_DEG or ae["over_30_pct"] > FAIL_OVER30_PCT}
        if with_exponent:              # the specular stage as fit.pipeline runs it (robust: lobe refit first)
            if method != "thesis":
                fit.refit_with_lobe(400, amb)
            fit.specular_map()
            ns, _, sse_i = SpecularSweep(fit, 400).sweep(method != "thesis")
            r["exponent"] = int(ns[np.argmin(sse_i)])
        out[m] = r
    return out


def run(mode):
    """-> the failure_map and exponent records for fit.json (charts written by `charts`)."""
    from clothlab.fit.synth_objects import ObjectParams, cast_shadow_fraction

    N = mode.pick(128, 64, 24)
    fm = {"size": N, "lights": "hemi50", "fail_rule": f"mean > {FAIL_MEAN_DEG} deg or > {FAIL_OVER30_PCT} % of "
                                                     "texels > 30 deg off", "methods": list(METHODS)}
    rows = []
    for pk in PEAKS:           # highlight strength: glossy bumps, cast shadows, ambient light
        p = ObjectParams(peak=pk, exponent=50.0, ambient=0.1)
        st, gt = _stack("bumps", N, p)
        rows.append({"peak": pk, "by_method": _errors(st, gt)})
    fm["highlight"] = {"object": "bumps, exponent 50, cast shadows, ambient 0.1", "points": rows}
    rows = []
    for rel in RELIEFS:        # cast shadows: Lambertian bumps of growing relief
        p = ObjectParams(peak=0.0, ambient=0.1, relief=rel)
        st, gt = _stack("bumps", N, p)
        rows.append({"relief": rel, "cast_shadow_fraction": cast_shadow_fraction("bumps", N, 0, p),
                     "by_method": _errors(st, gt)})
    fm["shadow"] = {"object": "bumps (Lambertian), ambient 0.1, relief scaled", "points": rows}
    pts = fm["highlight"]["points"] + fm["shadow"]["points"]
    B.log("fit failure map: " + ", ".join(f"{m} fails at {sum(r['by_method'][m]['fails'] for r in pts)} of "
                                          f"{len(pts)} points" for m in METHODS))
    ex = []
    for e in EXPONENTS:        # exponent recovery: glossy sphere, Bonn's 81 lights (frontal light on the axis)
        st, gt = _stack("sphere", N, ObjectParams(peak=1.0, exponent=float(e), shadows=False, lights="bonn81"))
        res = _errors(st, gt, with_exponent=True)
        ex.append({"truth": e, **{m: res[m]["exponent"] for m in ("thesis", "trimmed-irls")}})
    within = [abs(r["trimmed-irls"] - r["truth"]) <= 0.25 * r["truth"] for r in ex]
    exponent = {"object": "sphere, peak 1, no cast shadows, bonn81", "points": ex, "variant": "improved (eq. 4.30)",
                "robust_within_25pct": within}
    return fm, exponent


def charts(fm, exponent, out_dir):
    fig, axes = B.new_figure(2, 1, size=(10.0, 4.0))
    marks = {"thesis": "o", "exclude-rings": "D", "trimmed": "v", "trimmed-irls": "^", "ls-irls": "s"}
    axes_spec = (("highlight", "peak", "peak specular / peak diffuse"),
                 ("shadow", "cast_shadow_fraction", "fraction of lit pairs in cast shadow"))
    for col, (key, xkey, xlabel) in enumerate(axes_spec):
        a = axes[0, col]
        pts = fm[key]["points"]
        x = [p[xkey] for p in pts]
        for i, m in enumerate(METHODS):
            y = [p["by_method"][m]["mean"] for p in pts]
            t = np.median([p["by_method"][m]["seconds"] for p in pts])
            a.plot(x, y, marker=marks[m], color=f"C{i}", label=f"{m} ({t * 1e3:.0f} ms)")
            fx = [xi for xi, p in zip(x, pts) if p["by_method"][m]["fails"]]
            fy = [p["by_method"][m]["mean"] for p in pts if p["by_method"][m]["fails"]]
            a.plot(fx, fy, "x", color="red", ms=10, mew=2, label="fails" if i == 0 else None)
        for m in ("thesis", "trimmed-irls"):        # the tails beside the mean: 95th and 99th percentile
            c = f"C{METHODS.index(m)}"
            a.plot(x, [p["by_method"][m]["p95"] for p in pts], ls="--", lw=0.8, color=c, label=f"{m} p95")
            a.plot(x, [p["by_method"][m]["p99"] for p in pts], ls=":", lw=0.8, color=c, label=f"{m} p99")
        a.axhline(FAIL_MEAN_DEG, color="grey", ls=":", lw=0.8)
        a.set_yscale("log")
        a.set_xlabel(xlabel)
        a.set_ylabel("angular error (deg): mean (markers), p95 / p99 (lines)")
        a.set_title(f"{fm[key]['object']}, {fm['size']}² x 50 lights", fontsize=8)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7, title="method (median fit time)", title_fontsize=7)
    B.save_chart(fig, out_dir / "fit_failure_map.png")
    fig, axes = B.new_figure(1, 1, size=(4.6, 4.0))
    a = axes[0, 0]
    tr = [p["truth"] for p in exponent["points"]]
    a.fill_between(tr, [0.75 * t for t in tr], [1.25 * t for t in tr], color="0.85", label="truth ± 25 %")
    a.plot(tr, tr, color="0.4", lw=0.8)
    for i, m in enumerate(("thesis", "trimmed-irls")):
        a.plot(tr, [p[m] for p in exponent["points"]], marker="o^"[i], color=f"C{i}", label=m)
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("synthetic Blinn-Phong exponent")
    a.set_ylabel("fitted exponent (eq. 4.30)")
    a.set_title(exponent["object"], fontsize=8)
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7)
    B.save_chart(fig, out_dir / "fit_exponent.png")
