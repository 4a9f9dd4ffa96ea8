"""summary.md tables of `clothlab bench startup` (start-up against a minimal Taichi program) and
`clothlab bench window` (the window's frame against GGUI's presentation floor)."""


def _s(v, nd=2):
    return "–" if v is None else f"{v:.{nd}f}"


def startup_md(j):
    m = j["minimal_s"]
    lines = [f"**Start-up** (seconds, medians; minimal Taichi program {m:.2f} s in the same run; window: until its "
             "first shaded frame; fit and simulate: beyond file I/O):", "",
             "| command | cache | code generation | measured s | × minimal | ti.init | front end | first launches "
             "| later launches | file I/O |", "|---|---|---|---|---|---|---|---|---|---|"]
    for temp in ("warm", "cold"):
        for name, s in (j.get(temp) or {}).items():
            if "error" in s:
                lines.append(f"| {name} | {temp} | – | – | – | – | – | – | – | – |")
                continue
            v = s.get("first_frame_s") if name == "window" else (
                s["wall_s"] - s.get("io_s", 0.0) if name in ("fit", "simulate") else s["wall_s"])
            lines.append(f"| {name} | {temp} | {s.get('codegen') or '–'} | {_s(v)} | {_s(v / m)} | {_s(s.get('init_s'))} | "
                         f"{_s(s.get('front_end_s'))} | {_s(s.get('compile_s'))} | {_s(s.get('launch_s'))} | "
                         f"{_s(s.get('io_s'))} |")
    return lines


def window_md(j):
    lines = ["**Window frame** (ms per frame, medians; floor = `set_image` of a constant image + our panel + `show` "
             "in the same window, median over the floor runs before every loop; orbit / floor: the floor run just before "
             "the orbit):", "",
             "| size | render scale | floor | still | orbit | drag | orbit / floor |", "|---|---|---|---|---|---|---|"]
    for r in j.get("sizes", []):
        if "error" in r:
            continue

        for v, label in ((r, f"{r.get('render_scale', 1.0):g}"), (r.get("hold"), None)):
            if not v:
                continue
            if label is None:
                label = f"hold {v['fps']} fps (orbit: {v['orbit'].get('render_scale') or 1:g})"

            def cell(k):
                return f"{v[k]['frame_ms']:.1f} ({1e3 / v[k]['frame_ms']:.0f} fps)"

            lines.append(f"| {r['width']}×{r['height']} | {label} | {r['floor_ms']:.1f} | {cell('still')} | "
                         f"{cell('orbit')} | {cell('drag')} | "
                         f"{v['orbit'].get('over_floor') or v['orbit']['frame_ms'] / r['floor_ms']:.2f} |")
    fr = j.get("full_redraw") or {}
    if fr.get("ratio_full_redraw_over_ggui"):
        lines += ["", f"Moving-camera full redraw at render scale 1 ({fr['width']}×{fr['height']}): "
                      f"{fr['full_redraw_ms']:.1f} ms against GGUI's own `scene.mesh` frame "
                      f"({fr['ggui']['ms_per_frame']:.1f} ms, Lambert, same meshes): "
                      f"{fr['ratio_full_redraw_over_ggui']:.2f}× (the median of {len(fr.get('rounds', []))} "
                      f"interleaved rounds' ratios)."]
    return lines
