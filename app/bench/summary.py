"""DIR/summary.md from DIR/{sim,fit,render}.json: the tables the README's Performance section shows.

    python -m app.bench.summary DIR      (also written by `clothlab bench` after each part)
"""
import json
import sys
from pathlib import Path


def _f(v, nd=1):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if abs(v) >= 100:
        return f"{v:.0f}"
    return f"{v:.{nd}f}"


def _targets(j):
    rows = []
    for name, t in j.get("targets", {}).items():
        rows.append(f"| {name} | {_f(t.get('value'), 3)} | {'**met**' if t.get('met') else '**not met**'} |")
    return rows


def sim_md(j):
    out = []
    p = j["peer"]
    names = list(p["ms_per_frame"])
    out += ["**Peer: Warp's `benchmark_cloth` set-up** (ms per 1/60 s frame of 16 substeps, median of "
            f"{p['frames']} frames; clothlab = `app/bench/peer_cloth.py`):", "",
            "| grid | " + " | ".join(names) + " | clothlab / warp_cpu | numpy / clothlab |",
            "|---|" + "---|" * (len(names) + 2)]
    for k, d in enumerate(p["dims"]):
        r = p.get("ratio_clothlab_over_warp_cpu")
        out.append(f"| {d}² | " + " | ".join(_f(p["ms_per_frame"][n][k], 2) for n in names)
                   + f" | {_f(r[k], 2) if r else '—'} | {_f(p['ratio_numpy_over_clothlab'][k], 1)} |")
    acc = j["speed_accuracy"]
    dflt = acc["default"]
    setting = (f"{dflt['substeps']} substeps" if dflt["solver"] == "xpbd" else
               f"{dflt['iterations']} iterations" if dflt["solver"] != "explicit" else "springs")
    out += ["", f"**Speed vs accuracy** after {acc['seconds']} s simulated (reference: xpbd with "
                f"{acc['reference']['substeps']} substeps); the code's default "
                f"({dflt['solver']}, {setting}, {dflt['rate']:g} Hz):", "",
            "| scene | ms per simulated s | real-time factor | mean stretch % | max stretch % | RMS dev. mm |",
            "|---|---|---|---|---|---|"]
    for scene, by in acc["results"].items():
        for res, r in by.items():
            d = r["default"]
            out.append(f"| {scene} {res}² | {_f(d['ms_per_sim_s'])} | {_f(d['realtime_factor'])}× | "
                       f"{_f(d['stretch_mean_pct'], 2)} | {_f(d['stretch_max_pct'], 1)} | {_f(d['rms_dev_mm'])} |")
    out += ["", "Fewest iterations / substeps reaching mean stretch ≤ 1 % (per scene and resolution):", "",
            "| scene | gauss-seidel iterations | jacobi iterations | xpbd substeps | explicit Euler (dt, ms per sim. s, mean stretch %) |",
            "|---|---|---|---|---|"]
    for scene, by in acc["results"].items():
        for res, r in by.items():
            cells = []
            for m, key in (("gauss-seidel", "iterations"), ("jacobi", "iterations"), ("xpbd", "substeps")):
                ok = [p_ for p_ in r["curves"][m] if p_["finite"] and p_["stretch_mean_pct"] is not None
                      and p_["stretch_mean_pct"] <= 1.0]
                cells.append(f"{ok[0][key]} ({_f(ok[0]['ms_per_sim_s'])} ms)" if ok else "none ≤ 64")
            e = r["curves"]["explicit"][0]
            cells.append(f"{e['dt']:.1e} s, {_f(e.get('ms_per_sim_s'))}, {_f(e.get('stretch_mean_pct'), 2)}"
                         if e.get("dt") else "unstable")
            out.append(f"| {scene} {res}² | " + " | ".join(cells) + " |")
    sc = j["scaling"]
    out += ["", f"**Scaling** (default solver, {sc['scene']}): " + ", ".join(
        f"{r}² {_f(m, 2)} ms/step" for r, m in zip(sc["res"], sc["ms_per_step"])) + "."]
    st = j["stability"]
    e, v = st["explicit"], st["verlet"]
    n_e = sum(map(sum, e["stable"]))
    n_v = sum(map(sum, v["stable"]))
    out += ["", f"**Stability** (hang {st['res']}², {st['seconds']} s with a fast drag): explicit Euler stable in "
                f"{n_e}/{len(e['dt']) * len(e['spring_k'])} cells of dt × k (bound dt = 2√(m/k_eff), "
                f"k_eff = {e['k_eff_over_k']:.2f} k); Verlet + constraints ({v['solver']}) stable in {n_v}/"
                f"{len(v['dt']) * len(v['iterations'])} cells of dt × {v.get('pass_key', 'iterations')}."]
    if "resolution" in j:
        out += ["", "**Cloth resolution per scene** (RMS shape deviation from the finest run, mm):", "",
                "| scene | " + " | ".join(f"{r}²" for r in j["resolution"]["res"]) + " | chosen | current |",
                "|---|" + "---|" * (len(j["resolution"]["res"]) + 2)]
        for s, r in j["resolution"]["scenes"].items():
            dev = r["rms_dev_vs_finest_m"]          # JSON keys are strings
            out.append(f"| {s} | " + " | ".join(_f(dev[str(x)] * 1e3) for x in j["resolution"]["res"])
                       + f" | {r['chosen']}² | {r['current']}² |")
    return out


def fit_md(j):
    f = j["fit"]
    s, a, d = f["seconds"], f["angular_error_deg"], f["total_deviation_pct"]
    out = [f"**Fit** {f['size'][0]}²×{f['samples']} on {', '.join(f['materials'])} ({f['aggregate']}):", "",
           "| method | seconds | mean angular error ° | total deviation % |", "|---|---|---|---|"]
    for m in ("thesis", "numpy", "robust", "exclude_rings"):
        out.append(f"| {m} | {s[m]:.3f} | {_f(a[m], 2)} | {_f(d[m], 3)} |")
    out += ["", f"Stream pass (reads every sample once): {f['stream_seconds']:.3f} s → LS + reconstruction + errors = "
                f"{f['ratio_thesis_over_stream']:.2f} × stream; numpy / Taichi = {f['speedup_numpy_over_thesis']:.1f}×; "
                f"exponent sweep 1..1024 (both variants): {s['exponent_sweep']:.3f} s."]
    return out


def render_md(j):
    st = j["setup"]
    out = [f"**Render** {st['width']}×{st['height']}, {st['scene']} scene ({st['cloth']} cloth, {st['colliders']}), "
           f"light {st['light']}, {st['material']}; ms per frame (shadow error % in brackets):", "",
           "| shadow map | PCF 1 | PCF 9 | PCF 16 | (normal map off: PCF 1 / 9 / 16) |", "|---|---|---|---|---|"]
    sizes = sorted({g["shadow_size"] for g in j["grid"]})
    for s in sizes:
        def cell(p, nm):
            g = [g for g in j["grid"] if g["shadow_size"] == s and g["pcf"] == p and g["normal_map"] == nm]
            return f"{g[0]['ms_per_frame']:.1f} ({g[0]['shadow_error_pct']:.2f})" if g else "—"
        out.append(f"| {s}² | {cell(1, True)} | {cell(9, True)} | {cell(16, True)} | "
                   f"{' / '.join(cell(p, False).split(' ')[0] for p in (1, 9, 16))} |")
    gg = j["ggui"]
    d = j["default"]
    out += ["", f"No shadows: {j['no_shadows_ms']:.1f} ms. Code default (shadow map {d['shadow_size']}², PCF {d['pcf']}, "
                f"normal map {'on' if d['normal_map'] else 'off'}): **{d['ms_per_frame']:.1f} ms**; GGUI's own "
                f"`scene.mesh` (Lambert only, lavapipe, same meshes, {gg.get('triangles', '?')} triangles): "
                f"**{_f(gg.get('ms_per_frame'))} ms** → ratio {_f(j.get('ratio_default_over_ggui'), 2)}."]
    return out


def summary(out_dir):
    out_dir = Path(out_dir)
    lines = []
    targets = []
    for part, fn in (("sim", sim_md), ("fit", fit_md), ("render", render_md)):
        p = out_dir / f"{part}.json"
        if p.is_file():
            j = json.loads(p.read_text())
            lines += fn(j) + [""]
            targets += _targets(j)
    if targets:
        lines += ["| target | measured | |", "|---|---|---|"] + targets + [""]
    dp = out_dir / "defaults.json"
    if dp.is_file():
        d = json.loads(dp.read_text())
        lines += ["**Defaults chosen by the rules** (`defaults.json`):", ""]
        for part, rec in d.items():
            vals = {k: v for k, v in rec.items() if "rule" not in k and k != "candidates"}
            lines.append(f"- {part}: {json.dumps(vals)} — rule: {rec.get('rule')}"
                         + (f"; scenes: {rec['scene_res_rule']}" if "scene_res_rule" in rec else ""))
    text = "\n".join(lines) + "\n"
    (out_dir / "summary.md").write_text(text)
    return text


if __name__ == "__main__":
    sys.stdout.write(summary(sys.argv[1]))
