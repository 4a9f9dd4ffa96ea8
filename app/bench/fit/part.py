"""Fit benchmarks on the synthetic materials (ground truth known): seconds vs angular error and
total deviation for the thesis least squares (Taichi), the vectorised numpy baseline, the robust variants
(trimmed, trimmed-irls = robust, ls-irls) and ring exclusion; the memory bound (one pass that only reads every
sample); the exponent sweep; the per-texel conditioning pass (fit/confidence.py); the DiLiGenT reader
(96 16-bit RGB images of 612x512, fit/diligent_reader.py); where each method fails (app/bench/fit/failure_map.py).
`--only loops` runs app/bench/fit/loops.py alone: the block kernels' loop idioms against plain loops."""
import numpy as np

from clothlab.app.bench import common as B

EXCLUDE = (60, 75)
RATIO_RUNS = 21            # fit vs stream pass, interleaved
DILIGENT = (96, 512, 612)  # the benchmark's objects: 96 lights, 612x512 16-bit RGB
READER_RUNS = 3


def material_stack(material, N, seed=0):
    """Synthesise once (cached next to the bundled materials) and read it back like `clothlab fit` does."""
    from clothlab.app.scene.bundled import cache_root
    from clothlab.fit.loader import load_stack
    from clothlab.fit.synth import write_bonn

    d = cache_root() / "bench" / f"{material}_{N}_s{seed}"
    z = d / f"UBO_{material.upper()}{N}.zip"
    if not (z.is_file() and (d / "normal_gt.npy").is_file()):
        B.log(f"fit: synthesising {material} {N}^2 into {d}")
        write_bonn(d, material, N, seed)
    stack, _ = load_stack(z)
    return stack, np.load(d / "normal_gt.npy")


ROBUST = ("trimmed", "trimmed-irls", "ls-irls")
ROBUST_CLI = "robust_cli"  # trimmed-irls + the lobe refit: what `clothlab fit --method robust` runs


def _errors(fit, stack, gt, use):
    from clothlab.fit.probe import angular_error_deg, ring_summary, unit_normals

    H, W = stack.size
    labels = fit.ring_labels
    counts = [int((stack.rings == lab).sum()) for lab in labels]
    used = sorted(set(int(r) for r in stack.rings[use]))
    pct, _, _ = ring_summary(fit.ring_sums(), labels, counts, used, H, W)
    ang = angular_error_deg(unit_normals(fit.n.to_numpy()), gt)
    return ang["mean"], pct


def bench_material(material, N, runs):
    from clothlab.fit.lstsq import BTFFit
    from clothlab.fit.numpy_ref import fit_probe_numpy
    from clothlab.fit.pipeline import FitParams, run_method
    from clothlab.fit.probe import angular_error_deg, unit_normals
    from clothlab.fit.specular import SpecularSweep

    stack, gt = material_stack(material, N)
    H, W = stack.size
    fr = stack.frontal_index()
    all_use = np.ones(stack.samples, bool)
    fp = FitParams()
    fit = BTFFit(H, W, stack.samples)
    fit.load(stack)
    sec, ang, dev = {}, {}, {}

    def ls_probe_errors():
        # least squares + reconstruction + errors, what the target counts: one kernel writes the maps (T, n, a,
        # singular, per-texel MSE) on the device, a second sums the per-ring errors, which come to the host
        fit.fit_thesis(fr)
        fit.ring_sums()

    # the target's ratio: both interleaved (see B.time_interleaved), and more runs than the minimum, since a
    # run takes milliseconds and this machine's speed drifts by tens of per cent between seconds
    def ls_exact():
        # the same with every sample reconstructed (fit.lstsq._fit_thesis): what the closed form saves
        fit.fit_thesis(fr, exact=True)
        fit.ring_sums()

    t = B.time_interleaved({"stream": fit.stream_pass, "thesis": ls_probe_errors, "thesis_exact": ls_exact},
                           max(runs, RATIO_RUNS), sync=B.ti_sync)
    sec["stream"], sec["thesis"], sec["thesis_exact"] = (t["stream"].median_s, t["thesis"].median_s,
                                                         t["thesis_exact"].median_s)
    # the target's ratio, round by round: each fit over the stream pass timed right before it
    paired = float(np.median(np.array(t["thesis"].runs_s) / np.array(t["stream"].runs_s)))
    ang["thesis"], dev["thesis"] = _errors(fit, stack, gt, all_use)
    fit.specular_map()
    sw = SpecularSweep(fit, fp.kmax)
    sec["exponent_sweep"] = B.time_runs(lambda: sw.sweep(False), runs, sync=B.ti_sync).median_s

    # the robust variants (ambient fitted: the fabrics have ambient light), each interleaved with the stream pass
    # so that its ratio to the stream pass is measured in the same run
    ratio_robust = {}
    for m in ROBUST:
        t = B.time_interleaved({"stream": fit.stream_pass,
                                m: lambda m=m: (run_method(fit, stack, fp, m, True), fit.ring_sums())},
                               runs, sync=B.ti_sync)
        sec[m] = t[m].median_s
        ratio_robust[m] = float(np.median(np.array(t[m].runs_s) / np.array(t["stream"].runs_s)))
        ang[m], dev[m] = _errors(fit, stack, gt, all_use)
    # the robust fit as `clothlab fit --method robust` runs it: trimmed-irls, then the lobe refit of the normals and
    # of a, |n| (fit.lobe, fit.robust_lobe; FitParams.lobe_refit), which the kernel's ratio above leaves out
    t = B.time_interleaved({"stream": fit.stream_pass,
                            ROBUST_CLI: lambda: (run_method(fit, stack, fp, "trimmed-irls", True),
                                                 fit.refit_with_lobe(fp.kmax, True), fit.ring_sums())},
                           runs, sync=B.ti_sync)
    sec[ROBUST_CLI] = t[ROBUST_CLI].median_s
    ratio_robust[ROBUST_CLI] = float(np.median(np.array(t[ROBUST_CLI].runs_s) / np.array(t["stream"].runs_s)))
    ang[ROBUST_CLI], dev[ROBUST_CLI] = _errors(fit, stack, gt, all_use)
    # the conditioning pass every fit adds (fit.confidence: the usable lights' moment matrix per texel)
    from clothlab.fit.confidence import texel_kappa

    t = B.time_interleaved({"stream": fit.stream_pass, "conditioning": lambda: texel_kappa(fit, True)}, runs,
                           sync=B.ti_sync)
    sec["conditioning"] = t["conditioning"].median_s
    ratio_robust["conditioning"] = float(np.median(np.array(t["conditioning"].runs_s) / np.array(t["stream"].runs_s)))

    use = ~np.isin(stack.rings, EXCLUDE)
    fit.set_lights(stack.lights, stack.rings, use)
    sec["exclude_rings"] = B.time_runs(ls_probe_errors, runs, sync=B.ti_sync).median_s
    ang["exclude_rings"], dev["exclude_rings"] = _errors(fit, stack, gt, use)

    # numpy baseline: same maths (structured normal equations), vectorised; fewer runs would be unfair to it
    res = {}

    def np_fit():
        res["fit"], res["sse"], _ = fit_probe_numpy(stack.images, stack.lights, stack.rings)

    sec["numpy"] = B.time_runs(np_fit, runs, warmup=1).median_s
    ang["numpy"] = angular_error_deg(unit_normals(res["fit"]["n"].astype(np.float32)), gt)["mean"]
    dev["numpy"] = 100.0 * sum(res["sse"].values()) / (3.0 * H * W * stack.samples)
    B.log(f"fit {material} {N}^2x{stack.samples}: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in sec.items()))
    return {"size": [H, W], "samples": int(stack.samples), "seconds": sec, "angular_error_deg": ang,
            "total_deviation_pct": dev, "ratio_thesis_over_stream": paired, "ratio_robust_over_stream": ratio_robust}


def run(mode, out_dir, only=None):
    if only == "loops":                    # fit.loop_steer's idioms against the plain loops (app/bench/fit/loops.py)
        from clothlab.app.bench.fit import loops

        return loops.run(mode, out_dir)
    from clothlab.fit.synth import MATERIALS

    N = mode.pick(256, 256, 32)
    mats = list(mode.pick(MATERIALS, MATERIALS[:2], MATERIALS[:1]))
    runs = B.MIN_RUNS
    per = {m: bench_material(m, N, runs) for m in mats}
    methods = ["thesis", "numpy", *ROBUST, ROBUST_CLI, "exclude_rings"]

    def med(key, sub):
        return {k: float(np.median([per[m][key][k] for m in mats])) for k in sub}

    fit = {"size": [N, N], "samples": per[mats[0]]["samples"], "materials": mats,
           "seconds": med("seconds", methods + ["thesis_exact", "exponent_sweep"]),
           "angular_error_deg": med("angular_error_deg", methods),
           "total_deviation_pct": med("total_deviation_pct", methods),
           "stream_seconds": float(np.median([per[m]["seconds"]["stream"] for m in mats])),
           "aggregate": "median over materials of medians of >= 5 runs (LS and stream pass: 21 runs, interleaved)",
           "per_material": per, "exclude_rings": list(EXCLUDE),
           "thesis_label": "Taichi least squares + reconstruction + per-ring errors, closed form where nothing clips "
                            "(fit/lstsq_rings.py)",
           "thesis_exact_label": "the same, every sample reconstructed (fit/lstsq.py, exact=True)",
           "numpy_label": "fit/numpy_ref.py: vectorised numpy, structured normal equations"}
    s = fit["seconds"]
    # median over materials of the per-material ratio (median over rounds of thesis / stream in the same round):
    # a ratio measured in the same run, as the brief asks; the ratio of the two cross-material medians mixes
    # materials timed a minute apart on a machine whose memory speed drifts (kept alongside)
    fit["ratio_thesis_over_stream"] = float(np.median([per[m]["ratio_thesis_over_stream"] for m in mats]))
    fit["ratio_of_medians"] = s["thesis"] / fit["stream_seconds"]
    fit["ratio_rule"] = "median over materials of median over rounds of (thesis / stream), timed interleaved"
    fit["speedup_numpy_over_thesis"] = s["numpy"] / s["thesis"]
    fit["ratio_robust_over_stream"] = {m: float(np.median([per[k]["ratio_robust_over_stream"][m] for k in mats]))
                                       for m in ROBUST + (ROBUST_CLI, "conditioning")}
    fit["robust_cli_label"] = ("trimmed-irls + the lobe refit (fit.lobe, fit.robust_lobe), as `clothlab fit --method "
                               "robust` runs it; `trimmed-irls` alone is the robust kernel")
    rr = fit["ratio_robust_over_stream"]
    robust_total = rr[ROBUST_CLI] + rr["conditioning"]
    fit["diligent_reader"] = bench_diligent_reader(mode)
    fit["robust_method"] = "trimmed-irls"
    from clothlab.app.bench.fit import failure_map as fit_failure

    fm, expo = fit_failure.run(mode)
    fit["failure_map"], fit["exponent_recovery"] = fm, expo
    fit_failure.charts(fm, expo, out_dir)
    glossy = fm["highlight"]["points"]
    strong = [p["by_method"]["trimmed-irls"] for p in glossy if p["peak"] >= 1.0]
    t = {"fit_ls_le_2x_stream": {"value": fit["ratio_thesis_over_stream"], "met": fit["ratio_thesis_over_stream"] <= 2.0},
         "fit_ge_10x_faster_than_numpy": {"value": fit["speedup_numpy_over_thesis"],
                                          "met": fit["speedup_numpy_over_thesis"] >= 10.0},
         "exponent_sweep_le_1s": {"value": s["exponent_sweep"], "met": s["exponent_sweep"] <= 1.0},
         "robust_le_30x_stream": {"value": rr[ROBUST_CLI], "met": rr[ROBUST_CLI] <= 30.0,
                                  "robust_kernel": rr["trimmed-irls"],
                                  "rule": "the robust fit as the CLI runs it (lobe refit included) over the stream "
                                          "pass; robust_kernel: trimmed-irls alone"},
         "robust_with_conditioning_le_30x_stream": {"value": robust_total, "met": robust_total <= 30.0},
         "diligent_reader_le_5s": {"value": fit["diligent_reader"]["seconds"],
                                   "met": fit["diligent_reader"]["seconds"] <= 5.0,
                                   "images": fit["diligent_reader"]["images"]},
         "robust_glossy_mean_le_3deg": {"value": max(r["mean"] for r in strong),
                                        "met": all(r["mean"] <= 3.0 for r in strong)},
         "robust_glossy_over30_le_0_5pct": {"value": max(r["over_30_pct"] for r in strong),
                                            "met": all(r["over_30_pct"] <= 0.5 for r in strong)},
         "exponent_within_25pct": {"value": max(abs(p["trimmed-irls"] - p["truth"]) / p["truth"]
                                                for p in expo["points"]),
                                   "met": all(expo["robust_within_25pct"])}}
    chart(fit, out_dir / "fit_speed_accuracy.png")
    out = {"machine": B.machine_info(), "mode": mode.name, "fit": fit, "targets": t,
           "charts": ["fit_speed_accuracy.png", "fit_failure_map.png", "fit_exponent.png"]}
    if N != 256:
        out["note"] = f"{N}^2 (tiny mode): targets are defined at 256^2 x 81"
    out["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "fit.json", out)
    return out


def bench_diligent_reader(mode):
    """load_stack on a DiLiGenT-layout folder (fit.synth_diligent, cached): 96 16-bit RGB 612x512 images (tiny mode:
    a quarter of each side), the median of READER_RUNS reads."""
    from clothlab.app.scene.bundled import cache_root
    from clothlab.fit.loader import load_stack
    from clothlab.fit.synth_diligent import write_diligent

    S, H, W = DILIGENT if mode.name != "tiny" else (DILIGENT[0], DILIGENT[1] // 4, DILIGENT[2] // 4)
    d = cache_root() / "bench" / f"diligent_{S}x{H}x{W}"
    if not (d / "Normal_gt.mat").is_file():
        B.log(f"fit: writing a DiLiGenT-layout folder {S}x{W}x{H} into {d}")
        write_diligent(d, H=H, W=W, count=S)
    t = B.time_runs(lambda: load_stack(d), READER_RUNS, warmup=1)
    B.log(f"fit: DiLiGenT reader {S} images {W}x{H} 16-bit RGB: {t.median_s:.2f} s")
    return {"seconds": t.median_s, "images": [S, W, H], "bits": 16,
            "label": "fit.loader.load_stack on a DiLiGenT folder: OpenCV IMREAD_UNCHANGED on a few threads into one "
                     "float32 array, mask.png, light files, Normal_gt.mat"}


def chart(fit, path):
    fig, axes = B.new_figure(2, 1, size=(5.2, 4.0))
    mk = {"thesis": "o", "numpy": "s", "trimmed": "v", "trimmed-irls": "^", "ls-irls": "P", ROBUST_CLI: "*",
          "exclude_rings": "D"}
    for col, (key, label) in enumerate([("angular_error_deg", "mean angular error vs ground truth (deg)"),
                                        ("total_deviation_pct", "total deviation % (no specular)")]):
        a = axes[0, col]
        for i, m in enumerate(fit["materials"]):
            r = fit["per_material"][m]
            for meth, marker in mk.items():
                a.plot(r["seconds"][meth], r[key][meth], marker, color=f"C{i}", ms=6,
                       label=meth if i == 0 else None, mfc="none" if meth == "numpy" else None)
        a.axvline(fit["stream_seconds"], color="grey", ls=":", lw=0.8, label="stream pass (reads only)")
        a.set_xscale("log")
        a.set_xlabel("seconds (256² x 81)" if fit["size"][0] == 256 else "seconds")
        a.set_ylabel(label)
        a.grid(True, which="both", alpha=0.3)
        if col == 0:
            a.legend(fontsize=7, title="colour = material: " + ", ".join(fit["materials"]), title_fontsize=6)
    B.save_chart(fig, path)
