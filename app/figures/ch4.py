"""Chapter 4 (fitting): the diffuse texture, originals vs reconstructions, error tables, fitted maps rendered."""
import json

from app.figures.common import Figure


def fig_4_7(fm):
    wool = fm.fitted("wool", fm.sz.fit_size)
    sample = fm.frontal_sample(wool, "fig4_7_sample.png")
    panels = [("a single sample (light 0°, frontal)", sample),
              ("diffuse texture T = mean of all samples", fm.copy(wool / "diffuse.png", "fig4_7_diffuse.png"))]
    return Figure("4.7", "Diffuse texture vs a single sample", "The diffuse texture T is the per-pixel mean of "
                  "all 81 photos of the (synthetic) wool BTF (eq. 4.14): it removes the highlights and the "
                  "light-dependent shading any single sample has.", panels)


def fig_4_fit(fm):
    wool = fm.fitted("wool", fm.sz.fit_size, figures=True)
    c = fm.copy
    return [
        Figure("4.9/4.13/4.17", "Originals vs reconstructions", "The first sample of each theta ring of the "
               "wool stack next to its reconstruction from the per-texel least-squares fit (eq. 4.21-4.27: "
               "unknowns n and a per texel, normal equations AᵀA x = Aᵀb).",
               [("original / reconstruction per ring", c(wool / "fig_reconstruction.png", "fig4_9_reconstruction.png"))]),
        Figure("4.10", "Difference images", "Original minus reconstruction on neutral grey: what the Lambert "
               "model with ambient (eq. 4.14) cannot explain — cast shadows of the yarn and highlights.",
               [("differences on grey", c(wool / "fig_difference.png", "fig4_10_difference.png"))]),
        Figure("4.14/4.15", "Per-texel error histograms", "Histograms of the per-texel mean squared error "
               "without and with the specular term (eq. 4.29/4.30).",
               [("MSE per texel", c(wool / "fig_mse_hist.png", "fig4_14_mse_hist.png"))]),
        Figure("4.16", "One pixel over all light directions", "One texel's values over the 81 light directions "
               "l = (sin θ cos φ, sin θ sin φ, cos θ) (eq. 4.28) drawn as a disc (rings = theta, position "
               "on a ring = phi), original vs reconstruction.",
               [("light disc", c(wool / "fig_light_disc.png", "fig4_16_light_disc.png"))]),
    ]


def best_exponent(report, variant):
    """The page's one definition of the best exponent: the n of the swept curve's lowest total deviation."""
    sw = report["exponent_sweep"]
    vals = sw[variant]
    return int(sw["n"][min(range(len(vals)), key=vals.__getitem__)])


def sweep_chart(report, path):
    """Table 4.1 as a curve, from the same report as the table; the best n of each variant marked and named in
    the legend as the table names it. -> the legend's labels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sw = report["exponent_sweep"]
    fig, a = plt.subplots(figsize=(5, 3.2))
    for v, eq in (("thesis", "4.29"), ("improved", "4.30")):
        n = best_exponent(report, v)
        line, = a.semilogx(sw["n"], sw[v], label=f"{v} eq. {eq} (best n={n})")
        a.plot([n], [sw[v][sw["n"].index(n)]], "o", color=line.get_color())
    a.axhline(report["total_deviation_pct"]["none"], color="0.5", ls="--", label="no specular")
    a.set_xlabel("specular exponent n")
    a.set_ylabel("total deviation %")
    labels = [t for t in a.get_legend_handles_labels()[1]]
    a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return labels


def tables_4_1_to_4_3(fm):
    from fit.report import TABLE_41_N
    from fit.synth import MATERIALS

    reports = {}
    for m in MATERIALS:
        d = fm.fitted(m, fm.sz.table_size)
        reports[m] = json.loads((d / "report.json").read_text())
    wool = reports["wool"]
    sw = wool["exponent_sweep"]
    ns = [n for n in TABLE_41_N if n <= len(sw["n"])]
    t41 = ["| variant | " + " | ".join(f"n={n}" for n in ns) + " | best n |", "|---|" + "---|" * (len(ns) + 1)]
    for v in ("thesis", "improved"):
        t41.append(f"| {v} (eq. {'4.29' if v == 'thesis' else '4.30'}) | "
                   + " | ".join(f"{sw[v][n - 1]:.4f}" for n in ns) + f" | {best_exponent(wool, v)} |")
    rings = list(wool["per_ring_pct"]["none"])
    t42 = ["| specular | total | " + " | ".join(f"θ={r}" for r in rings) + " |", "|---|---|" + "---|" * len(rings)]
    for v in ("none", "thesis", "improved"):
        t42.append(f"| {v} | {wool['total_deviation_pct'][v]:.4f} | "
                   + " | ".join(f"{wool['per_ring_pct'][v][r]:.4f}" for r in rings) + " |")
    t43 = ["| material | no specular | specular (4.29), best n | improved (4.30), best n |", "|---|---|---|---|"]
    for m, r in reports.items():
        td = r["total_deviation_pct"]
        t43.append(f"| {m} | {td['none']:.4f} | {td['thesis']:.4f} (n={best_exponent(r, 'thesis')}) | "
                   f"{td['improved']:.4f} (n={best_exponent(r, 'improved')}) |")
    size = fm.sz.table_size
    table = (f"**Table 4.1** — wool ({size}×{size} texels), total deviation % vs exponent n:\n\n" + "\n".join(t41)
             + f"\n\n**Table 4.2** — wool ({size}×{size} texels), total and per-ring deviation %:\n\n" + "\n".join(t42)
             + f"\n\n**Table 4.3** — all five synthetic materials ({size}×{size} texels):\n\n" + "\n".join(t43))
    sweep_chart(wool, fm.out / "table4_1_sweep.png")          # the same fit as the tables: one best n per page
    panels = [("deviation vs exponent (table 4.1)", "table4_1_sweep.png")]
    return Figure("tables 4.1-4.3", "Fit error tables", "From `clothlab fit` on the bundled synthetic materials: "
                  "total deviation % = 100 × mean (original − clip(reconstruction))² over texels, channels and "
                  "samples; specular map = residual of the frontal sample (eq. 4.29) with the exponent swept over "
                  "1..1024, and the improved variant with n_s = (0, 0, 1) (eq. 4.30), which reproduces the θ=0 "
                  "ring exactly (eq. 4.31: its deviation is 0).", panels, table)


def fig_4_11(fm):
    wool = fm.fitted("wool", fm.sz.fit_size)
    sb = fm.settled_drape("plain", camera=fm.close_camera())
    plain = fm.shot(sb, "fig4_11_plain.png", normal_map=False, time_of_day=10.0, light="sun")
    sb.set("material", str(wool))
    mapped = fm.shot(sb, "fig4_11_normal_mapped.png", normal_map=True)
    return Figure("4.11", "Plain vs normal-mapped rendering with the fitted maps", "The draped cloth with plain "
                  "texture mapping and with the fitted wool maps (normal map decoded by eq. 2.11, ambient map as "
                  "K_A·T_amb, specular map with the improved exponent), with the ambient and normal maps beside.",
                  [("plain texture", plain), ("fitted maps, normal mapped", mapped),
                   ("ambient map", fm.copy(wool / "ambient.png", "fig4_11_ambient.png")),
                   ("normal map", fm.copy(wool / "normal.png", "fig4_11_normal.png"))])


FIGURES = (fig_4_7, fig_4_fit, tables_4_1_to_4_3, fig_4_11)
