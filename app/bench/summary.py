"""DIR/summary.md from DIR/{sim,fit,render}.json and the defaults record: the performance tables.

    python -m app.bench.summary DIR [DEFAULTS.json]      (also written by `clothlab bench` after each part)

The defaults record is DIR/defaults.json (what the run's rules picked), else the given file, else the
bundled assets/defaults.json (the defaults the code uses). Everything is shown as tables; the record's
free-text notes and the labels of earlier runs stay in the JSON.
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
            f"{p['frames']} frames; clothlab = `app/bench/peers/warp_cloth_setup.py`):", "",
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
    if "tethers" in j:
        from clothlab.app.bench.sim.tethers import summary_rows

        tt = j["tethers"]
        c = tt["cost"]
        out += ["", f"**Tethers** (hang, default solver, {tt['seconds']:g} s; at rest = max speed <= "
                    f"{tt['rest_speed_m_s']:g} m/s from then on):", ""] + summary_rows(tt)
        out += ["", "Cost of the tethers (ms per step, off / on, interleaved in one run): " + ", ".join(
            f"{r}² {_f(a, 3)} / {_f(b, 3)} ({_f(q, 2)}×)" for r, a, b, q in
            zip(c["res"], c["ms_per_step_off"], c["ms_per_step_on"], c["ratio_on_over_off"])) + "."]
    if "failure_map" in j:
        fm = j["failure_map"]
        out += ["", f"**Where each solver fails** (hang, {fm['seconds']:g} s; cells of {len(fm['res'])} grids × "
                    f"{len(fm['passes'])} pass counts: ok / stretches / jitters / explodes):", "",
                "| solver | tethers off | tethers on |", "|---|---|---|"]
        for m, by in fm["cells"].items():
            cnt = {k: [sum(c["class"] == cl for row in by[k] for c in row) for cl in fm["classes"]] for k in by}
            out.append(f"| {m} | {' / '.join(map(str, cnt['off']))} | {' / '.join(map(str, cnt['on']))} |")
    if "resolution" in j:
        out += resolution_md(j["resolution"])
    return out


def resolution_md(r):
    """Each scene's facet measure and step cost per size, and the rule's pick (sim_resolution.py)."""
    sizes = r["sizes"]
    out = ["", f"**Cloth size per scene** (facet measure: median angle between neighbouring quad normals after "
               f"{r['settle_s']:g}–{r['settle_s'] + r['window_s']:g} s; CPU ms per step):", "",
           "| scene | " + " | ".join(f"{x}² °" for x in sizes) + " | " + " | ".join(f"{x}² ms" for x in sizes)
           + " | pick |", "|---|" + "---|" * (2 * len(sizes) + 1)]
    for name, sc in r["scenes"].items():
        f, ms = sc["facet_deg"], sc["cpu_ms_per_step"]      # JSON keys are strings
        out.append(f"| {name} | " + " | ".join(_f(f[str(x)], 2) for x in sizes) + " | "
                   + " | ".join(_f(ms[str(x)], 2) for x in sizes) + f" | {str(sc['pick']) + '²' if 'pick' in sc else '—'} |")
    return out


def fit_md(j):
    f = j["fit"]
    s, a, d = f["seconds"], f["angular_error_deg"], f["total_deviation_pct"]
    out = [f"**Fit** {f['size'][0]}²×{f['samples']} on {', '.join(f['materials'])} ({f['aggregate']}):", "",
           "| method | seconds | mean angular error ° | total deviation % |", "|---|---|---|---|"]
    for m in ("thesis", "numpy", "trimmed", "trimmed-irls", "ls-irls", "exclude_rings"):
        if m in s:
            out.append(f"| {m} | {s[m]:.3f} | {_f(a[m], 2)} | {_f(d[m], 3)} |")
    out += ["", f"Stream pass (reads every sample once): {f['stream_seconds']:.3f} s → LS + reconstruction + errors = "
                f"{f['ratio_thesis_over_stream']:.2f} × stream; numpy / Taichi = {f['speedup_numpy_over_thesis']:.1f}×; "
                f"exponent sweep 1..1024 (both variants): {s['exponent_sweep']:.3f} s."]
    if "ratio_robust_over_stream" in f:
        out[-1] += " Robust variants / stream: " + ", ".join(
            f"{m} {_f(v, 1)}×" for m, v in f["ratio_robust_over_stream"].items()) + "."
    out += fit_failure_md(f)
    return out


def fit_failure_md(f):
    """The failure map and the exponent recovery of `clothlab bench fit` as tables."""
    if "failure_map" not in f:
        return []
    fm = f["failure_map"]
    ms = fm["methods"]
    out = ["", f"**Where each fit method fails** ({fm['size']}² × 50 lights; mean angular error °, **bold** = fails: "
               f"{fm['fail_rule']}):", "", "| " + fm["highlight"]["object"] + " | " + " | ".join(ms) + " |",
           "|---|" + "---|" * len(ms)]

    def cell(r):
        v = _f(r["mean"], 2)
        return f"**{v}**" if r["fails"] else v

    for p in fm["highlight"]["points"]:
        out.append(f"| peak {p['peak']:g}× | " + " | ".join(cell(p["by_method"][m]) for m in ms) + " |")
    out += ["", "| " + fm["shadow"]["object"] + " | " + " | ".join(ms) + " |", "|---|" + "---|" * len(ms)]
    for p in fm["shadow"]["points"]:
        out.append(f"| {100 * p['cast_shadow_fraction']:.0f} % in cast shadow | "
                   + " | ".join(cell(p["by_method"][m]) for m in ms) + " |")
    ex = f.get("exponent_recovery")
    if ex:
        out += ["", f"**Specular exponent** ({ex['object']}, {ex['variant']}):", "",
                "| truth | " + " | ".join(str(p["truth"]) for p in ex["points"]) + " |",
                "|---|" + "---|" * len(ex["points"])]
        for m in ("thesis", "trimmed-irls"):
            out.append(f"| {m} | " + " | ".join(str(p[m]) for p in ex["points"]) + " |")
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
    if j.get("full_redraw_ms") is not None:
        out[-1] += (f" Full redraw (camera orbiting, cloth moving): **{j['full_redraw_ms']:.1f} ms** → "
                    f"{_f(j.get('ratio_full_redraw_over_ggui'), 2)} × GGUI (the median of "
                    f"{len(j.get('full_redraw_rounds', []))} interleaved rounds' ratios).")
    return out


PASSES = {"xpbd": "substeps", "explicit": None}       # which count a solver's setting is; else iterations
SIM_SETTINGS = (("solver", "solver"), ("substeps", "substeps per step"), ("iterations", "iterations per step"))
RENDER_SETTINGS = (("shadow_size", "shadow map size"), ("pcf", "PCF taps"), ("normal_map", "normal mapping"),
                   ("ms_per_frame", "ms per frame"), ("shadow_error_pct", "shadow error %"),
                   ("decided_by", "decided by"))


def _cell(v):
    if isinstance(v, str):
        return v
    if isinstance(v, bool) or v is None:
        return _f(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return _f(v, 2)
    return "—"


def _settings_table(rec, rows):
    out = ["| setting | value |", "|---|---|"]
    for key, label in rows:
        if key in rec:
            v = rec[key]
            out.append(f"| {label} | {f'{v}²' if key == 'shadow_size' else 'on' if v is True else 'off' if v is False else _cell(v)} |")
    return out


def _sim_defaults_md(rec):
    out = [f"Simulation. Rule: {rec['rule']}.", ""] if rec.get("rule") else []
    out += _settings_table(rec, [(k, lab) for k, lab in SIM_SETTINGS
                                 if k == "solver" or k == (PASSES.get(rec.get("solver"), "iterations"))])
    cand = rec.get("candidates") or []
    if cand:
        out += ["", "The cheapest passing setting of each solver (the rule picks among these):", "",
                "| solver | iterations / substeps | ms per simulated s |", "|---|---|---|"]
        for c in cand:
            n = c.get(PASSES.get(c.get("solver"), "iterations") or "passes", c.get("passes"))
            out.append(f"| {c.get('solver')} | {_cell(n)} | {_f(c.get('ms_per_sim_s'))} |")
    res = rec.get("scene_res")
    if res:
        # the rule's inputs per scene and size (facet measure, CPU ms per step) and what it picked
        f, ms = rec.get("scene_res_facet_deg") or {}, rec.get("scene_res_ms_per_step") or {}
        sizes = sorted({int(x) for by in list(f.values()) + list(ms.values()) for x in by})
        out += ["", f"Cloth size per scene. Rule: {rec['scene_res_rule']}." if rec.get("scene_res_rule")
                else "Cloth size per scene:", ""]
        head = (["scene", "size used", "smooth enough at"] + [f"{x}² facet °" for x in sizes]
                + [f"{x}² ms/step" for x in sizes])
        out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        prim = rec.get("scene_res_primary") or {}
        for scene, n in res.items():
            row = [scene, f"{n}²", f"{prim[scene]}²" if scene in prim else "—"]
            row += [_f((f.get(scene) or {}).get(str(x)), 2) for x in sizes]
            row += [_f((ms.get(scene) or {}).get(str(x)), 2) for x in sizes]
            out.append("| " + " | ".join(row) + " |")
        if ms:
            out += ["", "ms/step: CPU time of the scene's default solver, measured by the run that made the record."]
    return out


def _render_defaults_md(rec):
    out = [f"Rendering. Rule: {rec['rule']}.", ""] if rec.get("rule") else []
    return out + _settings_table(rec, RENDER_SETTINGS)


NOTES = ("source", "note")          # free text about runs: kept in the JSON, not shown


def _other_defaults_md(part, rec):
    rows = [(k, k.replace("_", " ")) for k, v in rec.items()
            if k not in NOTES and "rule" not in k and isinstance(v, (str, int, float, bool))]
    out = [f"{part.capitalize()}. Rule: {rec['rule']}.", ""] if rec.get("rule") else [f"{part.capitalize()}:", ""]
    return out + _settings_table(rec, rows)


def defaults_md(d, where):
    """The defaults record as tables: one settings table per part, the sim candidates and the scene sizes."""
    out = [f"**Defaults chosen by the rules** ({where}):"]
    for part, rec in d.items():
        if not isinstance(rec, dict):
            continue
        fn = {"sim": _sim_defaults_md, "render": _render_defaults_md}.get(part)
        out += [""] + (fn(rec) if fn else _other_defaults_md(part, rec))
    return out


def _defaults_record(out_dir, defaults):
    """-> (record, how the summary names it) or (None, None)."""
    from clothlab.app.scene.assets import asset_path

    for path, where in ((Path(defaults) if defaults else None, f"`{Path(defaults).name}`" if defaults else ""),
                        (out_dir / "defaults.json", "`defaults.json`"),
                        (asset_path("defaults.json"), "`assets/defaults.json`, the defaults the code uses")):
        if path is not None and path.is_file():
            return json.loads(path.read_text()), where
    return None, None


def summary(out_dir, defaults=None):
    out_dir = Path(out_dir)
    lines = []
    targets = []
    from clothlab.app.bench.summary_perf import startup_md, window_md

    for part, fn in (("sim", sim_md), ("fit", fit_md), ("render", render_md), ("startup", startup_md),
                     ("window", window_md)):
        p = out_dir / f"{part}.json"
        if p.is_file():
            j = json.loads(p.read_text())
            lines += fn(j) + [""]
            targets += _targets(j)
    p = out_dir / "sim_resolution.json"          # `bench sim --only resolution`, unless sim.json has it
    if p.is_file() and "resolution" not in (json.loads((out_dir / "sim.json").read_text())
                                            if (out_dir / "sim.json").is_file() else {}):
        lines += resolution_md(json.loads(p.read_text())["resolution"]) + [""]
    if targets:
        lines += ["| target | measured | |", "|---|---|---|"] + targets + [""]
    d, where = _defaults_record(out_dir, defaults)
    if d:
        lines += defaults_md(d, where) + [""]
    text = "\n".join(lines).rstrip("\n") + "\n"
    from clothlab.app.offscreen.atomic import atomic_file

    with atomic_file(out_dir / "summary.md") as tmp:
        Path(tmp).write_text(text)
    return text


if __name__ == "__main__":
    sys.stdout.write(summary(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None))
