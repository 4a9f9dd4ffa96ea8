"""Window frame benchmark: the sandbox window's frame against the presentation floor, in the same run.

    python -m app.bench.render.window_frame WIDTH HEIGHT FRAMES  ->  one JSON line (run in its own process, with a display)

In one process and one GGUI window (lavapipe under Xvfb where there is no GPU):
  - floor:  `set_image` of a constant, already computed image + our panel + `show` (what no Taichi sandbox can
            avoid), measured again just before every loop below: each loop's ratio is to the floor of its minutes;
  - still:  the sandbox window's real loop (app/window/window.py: input, simulation steps, render, present) with the
            camera still and the cloth moving;
  - orbit:  the same with the camera orbiting (what a right-drag does): every frame a full redraw;
  - drag:   the same with a particle of the cloth held and moved in a circle (what a left-drag does).
The three are run at a fixed render scale and again holding HOLD_FPS frames per second (app/window/hold_fps.py; the
render scale adapts while the camera moves), in the same window. Medians of the per-frame times (FrameLog),
after warm-up frames. `run(mode, out_dir)` (`clothlab bench window`) runs it at 640x360 and 1280x720, times the
moving-camera full redraw against GGUI's own `scene.mesh` frame (app/bench/render/part.py) and writes
DIR/window.json.
"""
import json
import math
import os
import statistics
import subprocess
import sys
import time

from clothlab.app.window.hold_fps import DEFAULT_FPS as HOLD_FPS      # the window's default

SCENE = "drape"
WARM = 8


def _median_ms(rows, col):
    return statistics.median(r[col] for r in rows) if rows else None


def child(width, height, frames, scale=1.0, hold=HOLD_FPS):
    from clothlab.app.window.display import open_window
    from clothlab.app.sandbox.setup import build_sandbox, material_choices
    from clothlab.app import taichi_tuning
    from clothlab.app.taichi_tuning.tiinit import init_taichi
    from clothlab.app.window.window import SandboxWindow, ui_workdir

    taichi_tuning.apply()             # tuned as the clothlab command is
    init_taichi("cpu")
    import numpy as np
    import taichi as ti

    out = {"width": width, "height": height, "render_scale": scale}
    with ui_workdir():
        win = open_window("clothlab bench", (width, height), 1000)
        sb, rig = build_sandbox(SCENE, width, height, default_material=True)
        sw = SandboxWindow(sb, rig, material_choices(sb.material), key_help=False, window_res=(width, height),
                           render_scale=scale, hold_fps=0)
        # the floor: a constant image + the panel + show
        img = ti.Vector.field(3, ti.f32, shape=(width, height))
        img.from_numpy(np.full((width, height, 3), 0.5, np.float32))
        canvas, gui = win.get_canvas(), win.get_gui()
        floor_all = []

        def floor(n):
            """Median ms of n floor frames (after a few unmeasured ones); run before every measured loop, so
            that each loop is compared with the floor of the same minutes (the load of a shared machine drifts)."""
            ts = []
            for k in range(WARM // 2 + n):
                t0 = time.perf_counter()
                canvas.set_image(img)
                sw._panel(gui)
                win.show()
                if k >= WARM // 2:
                    ts.append(1e3 * (time.perf_counter() - t0))
            floor_all.extend(ts)
            return statistics.median(ts)

        floor(frames)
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
                # grab where the middle particle of the cloth is seen (the pixel its position projects to)
                x = sb.world.cloth.x.to_numpy()
                c = sb.camera.view_proj(sb.width / sb.height) @ np.append(x[x.shape[0] // 2, x.shape[1] // 2], 1.0)
                at = ((c[0] / c[3] * 0.5 + 0.5) * sb.width - 0.5, (0.5 - c[1] / c[3] * 0.5) * sb.height - 0.5)
                pid = sb.grab_at(*at)
                held["pid"], held["at"] = (pid if pid is not None else -1), at
            if held["pid"] >= 0:
                a = 2 * math.pi * k / 60
                r = 0.05 * sb.height
                sb.move_to(held["at"][0] + r * math.cos(a), held["at"][1] + r * math.sin(a))

        for hold_fps in ((0, hold) if hold else (0,)):
            sw.set_hold_fps(hold_fps)
            res = out if hold_fps == 0 else out.setdefault("hold", {"fps": hold_fps})
            for name, fn in (("still", still), ("orbit", orbit), ("drag", drag)):
                f_near = floor(max(frames // 2, 5))
                sw.frame_log = type(sw.frame_log)()
                sw.drive = fn
                sw.exit_after = WARM + frames
                sw.clock.reset()                 # each run's clock starts at its own t = 0
                held.clear()
                sw._run(win)
                rows = sw.frame_log.rows[WARM:]
                res[name] = {"frame_ms": _median_ms(rows, 3), "sim_ms": _median_ms(rows, 4),
                             "render_ms": _median_ms(rows, 5), "present_ms": _median_ms(rows, 6),
                             "render_scale": _median_ms(rows, 7), "floor_ms": f_near}
                if name == "drag":
                    res[name]["grabbed"] = held.get("pid", -1) >= 0
                    sb.release()
        out["floor_ms"] = statistics.median(floor_all)
        win.destroy()
    print(json.dumps(out), flush=True)


def measure(width, height, frames, scale=1.0, hold=HOLD_FPS, timeout=1200):
    """Run `child` in its own process (under xvfb-run when there is no display) -> dict or {"error": ...}."""
    from clothlab.app.bench.startup.part import display_prefix

    pre = display_prefix()
    if pre is None:
        return {"error": "no display and no xvfb-run: window frames not measured"}
    env = dict(os.environ)
    env.setdefault("VK_ICD_FILENAMES", "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")
    p = subprocess.run(pre + [sys.executable, "-m", "clothlab.app.bench.render.window_frame", str(width), str(height), str(frames),
                             str(scale), str(hold)],
                       capture_output=True, text=True, env=env, timeout=timeout)
    for line in reversed(p.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    return {"error": (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]}


def full_redraw(mode):
    """The moving-camera full redraw at render scale 1 (bench_render.full_redraw_ms: the camera orbits, the cloth
    moves, the render defaults) against GGUI's own scene.mesh frame (Lambert, same meshes), in interleaved
    rounds (app/bench/peers/ggui_compare.py): the ratio is the median of the rounds' ratios."""
    from clothlab.app.bench.render.part import Bench
    from clothlab.app.bench.peers.ggui_compare import full_redraw_vs_ggui

    b = Bench(mode)
    out = {"width": b.base.width, "height": b.base.height}
    out.update(full_redraw_vs_ggui(b, mode.pick(9, 7, 3), mode.pick(7, 5, 5)))
    return out


def _ratios(r, floor_ms, tag, log):
    for k in ("still", "orbit", "drag"):
        f = r[k].get("floor_ms") or floor_ms     # the floor measured just before this loop
        r[k]["fps"] = 1e3 / r[k]["frame_ms"]
        r[k]["over_floor"] = r[k]["frame_ms"] / f
        log(f"window {tag} {k}: {r[k]['frame_ms']:.1f} ms ({r[k]['fps']:.1f} fps, render scale "
            f"{r[k].get('render_scale') or 1:g}), {r[k]['over_floor']:.2f}x the floor {f:.1f} ms")


def run(mode, out_dir):
    from clothlab.app.bench import common as B

    frames = mode.pick(60, 24, 10)
    sizes = mode.pick([(640, 360, 1.0), (1280, 720, 1.0), (1280, 720, 0.5)],
                      [(640, 360, 1.0), (1280, 720, 1.0)], [(320, 180, 1.0)])
    res = {"machine": B.machine_info(), "mode": mode.name, "scene": SCENE, "hold_fps": HOLD_FPS, "sizes": []}
    targets = {}
    for w, h, sc in sizes:
        r = measure(w, h, frames, sc, HOLD_FPS if sc == 1.0 else 0)
        res["sizes"].append(r)
        if "error" in r:
            B.log(f"window {w}x{h} scale {sc:g}: {r['error']}")
            continue
        f = r["floor_ms"]
        _ratios(r, f, f"{w}x{h} scale {sc:g}", B.log)
        if "hold" in r:
            _ratios(r["hold"], f, f"{w}x{h} hold {r['hold']['fps']} fps", B.log)
        if (w, h) == (1280, 720):
            targets[f"orbit_1280x720_scale_{sc:g}_le_1.5x_floor"] = {"value": r["orbit"]["over_floor"],
                                                                    "met": r["orbit"]["over_floor"] <= 1.5}
            if "hold" in r:
                v = r["hold"]["orbit"]["over_floor"]
                targets[f"orbit_1280x720_hold_{r['hold']['fps']}fps_le_1.5x_floor"] = {"value": v, "met": v <= 1.5}
    try:
        fr = full_redraw(mode)
    except Exception as e:                    # the window figures above are kept either way
        fr = {"error": f"{type(e).__name__}: {str(e).strip().splitlines()[-1] if str(e).strip() else ''}"}
        B.log(f"full redraw: {fr['error']}")
    res["full_redraw"] = fr
    if "ratio_full_redraw_over_ggui" in fr:
        v = fr["ratio_full_redraw_over_ggui"]
        B.log(f"full redraw {fr['full_redraw_ms']:.1f} ms against GGUI scene.mesh {fr['ggui']['ms_per_frame']:.1f} ms: "
              f"{v:.2f}x (median of {len(fr['rounds'])} interleaved rounds' ratios)")
        targets["full_redraw_le_0.3x_ggui"] = {"value": v, "met": v <= 0.3}
    res["targets"] = targets
    res["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "window.json", res)
    return res


if __name__ == "__main__":
    child(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]) if len(sys.argv) > 4 else 1.0,
          int(sys.argv[5]) if len(sys.argv) > 5 else HOLD_FPS)
