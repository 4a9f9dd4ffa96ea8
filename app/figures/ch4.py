"""Chapter 4 (fitting): the diffuse texture, originals vs reconstructions, error tables, fitted maps rendered.

Every wool figure and table on the page comes from one fit (FigureMaker.wool_fit): the sweep chart is drawn here from
the same report.json as tables 4.1-4.3, and "best n" is the same argmin of that report's sweep for both.
"""
import json

import numpy as np

from clothlab.app.figures.common import Figure


def fig_4_7(fm):
    wool = fm.wool_fit()
    sample = fm.frontal_sample("wool", "fig4_7_sample.png")
    panels = [("a single sample (light 0°, frontal)", sample),
              ("diffuse texture T = mean of all samples", fm.copy(wool / "diffuse.png", "fig4_7_diffuse.png"))]
    return Figure("4.7", "Diffuse texture vs a single sample", "The diffuse texture T is the per-pixel mean of "
                  "all 81 photos of the (synthetic) wool BTF (eq. 4.14): it removes the highlights and the "
                  "light-dependent shading any single sample has.", panels)


def fig_4_fit(fm):
    wool = fm.wool_fit()
    c = fm.copy
    return [
        Figure("4.9/4.13/4.17", "Originals vs reconstructions", "The first sample of each theta ring of the "
               "wool stack next to its reconstruction from the per-texel least-squares fit (eq. 4.21-4.27: "
               "unknowns n and a per texel, normal equations AᵀA x = Aᵀb).",
               [("original / reconstruction per ring", c(wool / "fig_reconstruction.png", "fig4_9_reconstruction.png"))]),
        Figure("4.10", "Difference images", "Original minus reconstruction (mean of the three channels) of the "
               "first sample of each theta ring, on a blue-white-red scale whose limits (± the 99th percentile of "
               "|difference|, shared by all panels) the colour bar states: what the Lambert model with ambient "
               "(eq. 4.14) cannot explain — red where the photo is brighter (highlights), blue where it is darker "
               "(cast shadows of the yarn).",
               [("differences, colour bar in intensity units", c(wool / "fig_difference.png", "fig4_10_difference.png"))]),
        Figure("4.14/4.15", "Per-texel error histograms", "Histograms of the per-texel mean squared error "
               "without and with the specular term (eq. 4.29/4.30).",
               [("MSE per texel", c(wool / "fig_mse_hist.png", "fig4_14_mse_hist.png"))]),
        Figure("4.16", "One pixel over all light directions", "One texel's values over the 81 light directions "
               "l = (sin θ cos φ, sin θ sin φ, cos θ) (eq. 4.28) drawn as a disc (rings = theta, position "
               "on a ring = phi), original vs reconstruction.",
               [("light disc", c(wool / "fig_light_disc.png", "fig4_16_light_disc.png"))]),
    ]


def sweep_best(sweep):
    """"Best" exponent of a report's sweep: the n of least total deviation, per variant (what fit.pipeline
    writes as report["exponent"])."""
    return {v: int(sweep["n"][int(np.argmin(sweep[v]))]) for v in ("thesis", "improved")}


def draw_sweep(fm, rep, name):
    """Table 4.1 as a curve, from the report the table is printed from; the y range is zoomed onto the minima
    and the no-specular line (small n lies far above it, off the chart)."""
    sw, none = rep["exponent_sweep"], rep["total_deviation_pct"]["none"]
    best = sweep_best(sw)
    lo = min(min(sw["thesis"]), min(sw["improved"]), none)
    hi = max(none, lo) + 2.0 * max(none - lo, 1e-3 * none)

    def draw(fig, a):
        for v, eq, col in (("thesis", "4.29", "C0"), ("improved", "4.30", "C1")):
            k = best[v]
            a.semilogx(sw["n"], sw[v], color=col, label=f"{v} (eq. {eq}): best n = {k}")
            a.plot([k], [sw[v][k - 1]], "o", color=col)
        a.axhline(none, color="0.4", ls="--", label=f"no specular ({none:.4f} %)")
        a.set_ylim(lo - 0.15 * (hi - lo), hi)
        a.set_xlabel("specular exponent n")
        a.set_ylabel("total deviation %")
        a.set_title("wool: total deviation vs exponent (table 4.1)", fontsize=9)
        a.legend(fontsize=7)

    return fm.chart(name, draw), best


def tables_4_1_to_4_3(fm):
    from clothlab.fit.report import TABLE_41_N
    from clothlab.fit.synth import MATERIALS

    size = fm.sz.fit_size
    reports = {}
    for m in MATERIALS:
        d = fm.wool_fit() if m == "wool" else fm.fitted(m, size)
        reports[m] = json.loads((d / "report.json").read_text())
    wool = reports["wool"]
    sw = wool["exponent_sweep"]
    chart, chart_best = draw_sweep(fm, wool, "table4_1_sweep.png")
    ns = [n for n in TABLE_41_N if n <= len(sw["n"])]
    t41 = ["| variant | " + " | ".join(f"n={n}" for n in ns) + " | best n |", "|---|" + "---|" * (len(ns) + 1)]
    for v in ("thesis", "improved"):
        t41.append(f"| {v} (eq. {'4.29' if v == 'thesis' else '4.30'}) | "
                   + " | ".join(f"{sw[v][n - 1]:.4f}" for n in ns) + f" | {wool['exponent'][v]} |")
    rings = list(wool["per_ring_pct"]["none"])
    t42 = ["| specular | total | " + " | ".join(f"θ={r}" for r in rings) + " |", "|---|---|" + "---|" * len(rings)]
    for v in ("none", "thesis", "improved"):
        t42.append(f"| {v} | {wool['total_deviation_pct'][v]:.4f} | "
                   + " | ".join(f"{wool['per_ring_pct'][v][r]:.4f}" for r in rings) + " |")
    t43 = ["| material | no specular | specular (4.29), best n | improved (4.30), best n |", "|---|---|---|---|"]
    for m, r in reports.items():
        td, ex = r["total_deviation_pct"], r["exponent"]
        t43.append(f"| {m} | {td['none']:.4f} | {td['thesis']:.4f} (n={ex['thesis']}) | "
                   f"{td['improved']:.4f} (n={ex['improved']}) |")
    table = (f"**Table 4.1** — wool ({size}×{size} texels), total deviation % vs exponent n:\n\n" + "\n".join(t41)
             + f"\n\n**Table 4.2** — wool ({size}×{size} texels), total and per-ring deviation %:\n\n" + "\n".join(t42)
             + f"\n\n**Table 4.3** — all five synthetic materials ({size}×{size} texels):\n\n" + "\n".join(t43))
    data = {"chart": {"best_n": chart_best, "n": sw["n"], "thesis": sw["thesis"], "improved": sw["improved"],
                      "none": wool["total_deviation_pct"]["none"]},
            "table": {"best_n": dict(wool["exponent"]), "total_deviation_pct": dict(wool["total_deviation_pct"])}}
    return Figure("tables 4.1-4.3", "Fit error tables", "From `clothlab fit` on the bundled synthetic materials, the "
                  "wool rows, the chart and figs. 4.7-4.16 from one and the same wool fit: total deviation % = 100 × "
                  "mean (original − clip(reconstruction))² over texels, channels and samples; specular map = "
                  "residual of the frontal sample (eq. 4.29) with the exponent swept over 1..1024, and the improved "
                  "variant with n_s = (0, 0, 1) (eq. 4.30), which reproduces the θ=0 ring exactly (eq. 4.31: its "
                  "deviation is 0). Best n = the exponent of least total deviation, in the chart (dots) and in "
                  "table 4.1 alike; the chart's y axis is zoomed onto the minima, so the specular curves dip below "
                  "the no-specular line by the gain table 4.2 states.",
                  [("deviation vs exponent (table 4.1)", chart)], table, data)


def fig_4_11(fm):
    wool = fm.wool_fit()
    sb = fm.settled_drape("plain", camera=fm.close_camera())
    plain = fm.shot(sb, "fig4_11_plain.png", "plain texture", normal_map=False, time_of_day=10.0, light="sun")
    sb.set("material", str(wool))
    mapped = fm.shot(sb, "fig4_11_normal_mapped.png", "fitted maps, normal mapped", normal_map=True)
    return Figure("4.11", "Plain vs normal-mapped rendering with the fitted maps", "The draped cloth with plain "
                  "texture mapping and with the fitted wool maps (normal map decoded by eq. 2.11, ambient map as "
                  "K_A·T_amb, specular map with the improved exponent), with the ambient and normal maps beside.",
                  [("plain texture", plain), ("fitted maps, normal mapped", mapped),
                   ("ambient map", fm.copy(wool / "ambient.png", "fig4_11_ambient.png")),
                   ("normal map", fm.copy(wool / "normal.png", "fig4_11_normal.png"))])


FIGURES = (fig_4_7, fig_4_fit, tables_4_1_to_4_3, fig_4_11)
