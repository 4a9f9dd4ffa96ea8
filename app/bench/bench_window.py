"""Window frame benchmark (issue 14): the sandbox window's frame against the presentation floor, in the same run.

    python -m app.bench.bench_window WIDTH HEIGHT FRAMES  ->  one JSON line (run in its own process, with a display)

In one process and one GGUI window (lavapipe under Xvfb where there is no GPU):
  - floor:  `set_image` of a constant, already computed image + our panel + `show` (what no Taichi sandbox can
            avoid);
  - still:  the sandbox window's real loop (app/window.py: input, simulation steps, render, present) with the
            camera still and the cloth moving;
  - orbit:  the same with the camera orbiting (what a right-drag does): every frame a full redraw;
  - drag:   the same with a particle of the cloth held and moved in a circle (what a left-drag does).
Medians of the per-frame times (FrameLog), after warm-up frames. `run(mode, out_dir)` (`clothlab bench
window`) runs it at 640x360 and 1280x720 and writes DIR/window.json.
"""
import json
import math
import os
import statistics
import subprocess
import sys
import time

SCENE = "drape"
WARM = 8


def _median_ms(rows, col):
    return statistics.median(r[col] for r in rows) if rows else None


def child(width, height, frames, scale=1.0):
    from app.display import open_window
    from app.sandbox_setup import build_sandbox, material_choices
    from app.tiinit import init_taichi
    from app.window import SandboxWindow, ui_workdir

    init_taichi("cpu")
    import numpy as np
    import taichi as ti

    from render.upscale import scaled_size

    out = {"width": width, "height": height, "render_scale": scale}
    with ui_workdir():
        win = open_window("clothlab bench", (width, height), 1000)
        rw, rh = scaled_size(width, height, scale)
        sb, rig = build_sandbox(SCENE, rw, rh, default_material=True)
        sw = SandboxWindow(sb, rig, material_choices(sb.material), key_help=False, window_res=(width, height))
        # the floor: a constant image + the panel + show
        img = ti.Vector.field(3, ti.f32, shape=(width, height))
        img.from_numpy(np.full((width, height, 3), 0.5, np.float32))
        canvas, gui = win.get_canvas(), win.get_gui()
        ts = []
        for k in range(WARM + frames):
            t0 = time.perf_counter()
            canvas.set_image(img)
            sw._panel(gui)
            win.show()
            if k >= WARM:
                ts.append(1e3 * (time.perf_counter() - t0))
        out["floor_ms"] = statistics.median(ts)
        # the sandbox loop, three ways; the cloth moves throughout (wind on)
        sb.set("wind_strength", 8.0)
        sw._warm_up(win)

        def still(k):
            pass

        def orbit(k):
            rig.orbit(0.02, 0.0)

        held = {}

        def drag(k):
            if "pid" not in held:
                held["pid"] = sb.grab_at(sb.width * 0.55, sb.height * 0.5)
                held["pid"] = held["pid"] if held["pid"] is not None else -1
            if held["pid"] >= 0:
                a = 2 * math.pi * k / 60
                sb.move_to(sb.width * (0.55 + 0.05 * math.cos(a)), sb.height * (0.5 + 0.05 * math.sin(a)))

        for name, fn in (("still", still), ("orbit", orbit), ("drag", drag)):
            sw.frame_log = type(sw.frame_log)()
            sw.drive = fn
            sw.exit_after = WARM + frames
            sw.clock.reset()                 # each run's clock starts at its own t = 0
            sw._run(win)
            rows = sw.frame_log.rows[WARM:]
            out[name] = {"frame_ms": _median_ms(rows, 3), "sim_ms": _median_ms(rows, 4),
                         "render_ms": _median_ms(rows, 5), "present_ms": _median_ms(rows, 6)}
            if name == "drag":
                out[name]["grabbed"] = held.get("pid", -1) >= 0
                sb.release()
        win.destroy()
    print(json.dumps(out), flush=True)


def measure(width, height, frames, scale=1.0, timeout=900):
    """Run `child` in its own process (under xvfb-run when there is no display) -> dict or {"error": ...}."""
    from app.bench.bench_startup import display_prefix

    pre = display_prefix()
    if pre is None:
        return {"error": "no display and no xvfb-run: window frames not measured"}
    env = dict(os.environ)
    env.setdefault("VK_ICD_FILENAMES", "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")
    p = subprocess.run(pre + [sys.executable, "-m", "app.bench.bench_window", str(width), str(height), str(frames),
                             str(scale)],
                       capture_output=True, text=True, env=env, timeout=timeout)
    for line in reversed(p.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    return {"error": (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]}


def run(mode, out_dir):
    from app.bench import common as B

    frames = mode.pick(60, 24, 10)
    sizes = mode.pick([(640, 360, 1.0), (1280, 720, 1.0), (1280, 720, 0.5)],
                      [(640, 360, 1.0), (1280, 720, 1.0)], [(320, 180, 1.0)])
    res = {"machine": B.machine_info(), "mode": mode.name, "scene": SCENE, "sizes": []}
    targets = {}
    for w, h, sc in sizes:
        r = measure(w, h, frames, sc)
        res["sizes"].append(r)
        if "error" in r:
            B.log(f"window {w}x{h} scale {sc:g}: {r['error']}")
            continue
        f = r["floor_ms"]
        for k in ("still", "orbit", "drag"):
            r[k]["fps"] = 1e3 / r[k]["frame_ms"]
            r[k]["over_floor"] = r[k]["frame_ms"] / f
            B.log(f"window {w}x{h} scale {sc:g} {k}: {r[k]['frame_ms']:.1f} ms ({r[k]['fps']:.1f} fps), "
                  f"{r[k]['over_floor']:.2f}x the floor {f:.1f} ms")
        if (w, h) == (1280, 720):
            targets[f"orbit_1280x720_scale_{sc:g}_le_1.5x_floor"] = {"value": r["orbit"]["over_floor"],
                                                       "met": r["orbit"]["over_floor"] <= 1.5}
    res["targets"] = targets
    res["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "window.json", res)
    return res


if __name__ == "__main__":
    child(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]) if len(sys.argv) > 4 else 1.0)
