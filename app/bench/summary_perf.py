"""summary.md tables of `clothlab bench startup` (start-up against a minimal Taichi program) and
`clothlab bench window` (the window's frame against GGUI's presentation floor)."""


def _s(v, nd=2):
    return "–" if v is None else f"{v:.{nd}f}"


def startup_md(j):
    m = j["minimal_s"]
    lines = [f"**Start-up** (seconds, medians; minimal Taichi program {m:.2f} s in the same run; window: until its "
             "first shaded frame; fit and simulate: beyond file I/O):", "",
             "| command | cache | measured s | × minimal | ti.init | front end | first launches | later launches "
             "| file I/O |", "|---|---|---|---|---|---|---|---|---|"]
    for temp in ("warm", "cold"):
        for name, s in (j.get(temp) or {}).items():
            if "error" in s:
                lines.append(f"| {name} | {temp} | – | – | – | – | – | – | – |")
                continue
            v = s.get("first_frame_s") if name == "window" else (
                s["wall_s"] - s.get("io_s", 0.0) if name in ("fit", "simulate") else s["wall_s"])
            lines.append(f"| {name} | {temp} | {_s(v)} | {_s(v / m)} | {_s(s.get('init_s'))} | "
                         f"{_s(s.get('front_end_s'))} | {_s(s.get('compile_s'))} | {_s(s.get('launch_s'))} | "
                         f"{_s(s.get('io_s'))} |")
    return lines


def window_md(j):
    lines = ["**Window frame** (ms per frame, medians; floor = `set_image` of a constant image + our panel + `show` "
             "in the same window):", "",
             "| size | render scale | floor | still | orbit | drag | orbit / floor |", "|---|---|---|---|---|---|---|"]
    for r in j.get("sizes", []):
        if "error" in r:
            continue

        def cell(k):
            return f"{r[k]['frame_ms']:.1f} ({1e3 / r[k]['frame_ms']:.0f} fps)"

        lines.append(f"| {r['width']}×{r['height']} | {r.get('render_scale', 1.0):g} | {r['floor_ms']:.1f} | "
                     f"{cell('still')} | {cell('orbit')} | {cell('drag')} | {r['orbit']['frame_ms'] / r['floor_ms']:.2f} |")
    return lines
