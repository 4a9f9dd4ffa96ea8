"""`clothlab demo`: the main job.

With a display (and Vulkan): the interactive window on the drape scene with the bundled fitted wool.
Without: the offscreen demo — fit the bundled synthetic wool (cached), render the drape scene with it
and a scripted drag (grab the front edge, pull it up and aside, let go, then wind), and write the
frames and an MP4 to out/demo/.
"""
from clothlab.app.taichi_tuning.tiinit import current_arch
import argparse
import json
import sys
import time
from pathlib import Path

from clothlab.app.commands.cli import add_arch

DEMO_SCENE = "drape"
DEMO_FPS = 30

CONTRACT = """\
contract:
  refused (one line on stderr, exit 2, nothing written, before any work): --seconds outside 2..600,
    --width/--height outside 16..8192, --material-size outside 8..2048, a run beyond the work budget
    (width x height x 30 frames/s x seconds over 1e11 pixels), an --out that is a file,
    lies under a file, cannot be created (e.g. /proc/x), is a symbolic link, is, holds or lies
    inside the material cache, or holds anything clothlab did not write there (the folder rule).
  written (offscreen): DIR/drag.json (the input script), DIR/frames/, DIR/demo.mp4 and
    DIR/.clothlab-manifest.json; DIR is replaced as a whole when complete; the fitted wool is cached under
    $CLOTHLAB_CACHE (default ~/.cache/clothlab), complete or absent. An interrupted or killed run leaves only hidden .NAME.clothlab-tmp-PID-* temporaries beside
    the output, which the next run removes. Permissions follow the umask.
  exit codes: 0 done, 2 refused input, 130 interrupted."""



def register(sub):
    p = sub.add_parser("demo", help="the main job: the window if a display exists, else the offscreen demo",
                       description="Run the sandbox window when a display and Vulkan exist; otherwise fit the "
                                   "bundled synthetic wool, render the drape scene with it and a scripted drag, "
                                   "and write frames + MP4 to --out.",
                       epilog=CONTRACT, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/demo", metavar="DIR",
                   help="offscreen demo output folder (default out/demo; replaced as a whole if it is empty or "
                        "holds only what clothlab wrote there)")
    p.add_argument("--offscreen", action="store_true", help="always run the offscreen demo, even with a display")
    p.add_argument("--seconds", type=float, default=6.0, help="offscreen demo length in simulated seconds (default 6)")
    p.add_argument("--width", type=int, default=640, help="offscreen demo width (default 640)")
    p.add_argument("--height", type=int, default=360, help="offscreen demo height (default 360)")
    p.add_argument("--material-size", type=int, default=128,
                   help="texels of the bundled synthetic wool to synthesise and fit (default 128)")
    add_arch(p)
    p.set_defaults(func=run)


def run(args):
    from clothlab.app.errors import UserError
    from clothlab.app.window.display import NoDisplay, check_display

    if not 2.0 <= args.seconds <= 600:
        raise UserError(f"--seconds must be in 2..600, got {args.seconds}")
    for name in ("width", "height"):
        if not 16 <= getattr(args, name) <= 8192:
            raise UserError(f"--{name} must be in 16..8192, got {getattr(args, name)}")
    if not 8 <= args.material_size <= 2048:
        raise UserError(f"--material-size must be in 8..2048, got {args.material_size}")
    from clothlab.app.offscreen.budget import check_work

    frames = round(args.seconds * DEMO_FPS)
    check_work(f"--seconds {args.seconds:g} at {DEMO_FPS} frames/s, {args.width}x{args.height}", frames=frames,
               pixels=float(args.width) * args.height * frames)
    if args.offscreen:
        from clothlab.app.offscreen.atomic import check_out_place

        check_out_place(args.out, "--out", "dir", inputs=_inputs())    # before any work
    if not args.offscreen:
        try:
            check_display()
            return _window(args)
        except NoDisplay as e:
            print(f"clothlab demo: {e}", file=sys.stderr)
            print("clothlab demo: running the offscreen demo instead", file=sys.stderr)
    return offscreen_demo(args)


def _inputs():
    """The demo reads the bundled material from the cache: its --out must lie apart from it."""
    from clothlab.app.offscreen.out_rule import cache_input

    return cache_input()


def _material(args):
    from clothlab.app.taichi_tuning.tiinit import init_taichi

    init_taichi(args.arch)
    from clothlab.app.scene.bundled import bundled_material

    t0 = time.time()
    print(f"clothlab demo: bundled synthetic wool material ({args.material_size}x{args.material_size}; "
          "synthesised and fitted on first use, then cached)...", flush=True)
    d = bundled_material("wool", size=args.material_size)
    print(f"clothlab demo: material ready in {time.time() - t0:.1f} s: {d}", flush=True)
    return d


def _window(args):
    from clothlab.app.sandbox.setup import build_sandbox, material_choices
    from clothlab.app.window.hold_fps import DEFAULT_FPS
    from clothlab.app.window.window import SandboxWindow

    mat = _material(args)
    sb, rig = build_sandbox(DEMO_SCENE, 1280, 720, material=str(mat), arch=args.arch)
    return SandboxWindow(sb, rig, material_choices(sb.material), title=f"clothlab - {DEMO_SCENE}",
                         hold_fps=DEFAULT_FPS).run()


def drag_script(scene_name, width, height, seconds, res=None, seed=None):
    """A drag that starts on the settled cloth: simulate the scene without rendering to find where its
    front edge will be at t = 2 s, and grab a pixel whose ray hits the cloth there."""
    import numpy as np

    from clothlab.app.sandbox.picking import Picker
    from clothlab.app.sandbox.setup import camera_for, render_settings_for
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.sim.world import World

    scene = load_scene(scene_name, res=res, seed=seed, where="command line")
    world = World(scene, arch=current_arch())
    t_grab = min(2.0, seconds / 3)
    world.advance(int(round(t_grab * world.params.rate)))
    x = world.cloth.x.to_numpy()
    cam = camera_for(scene, render_settings_for(scene, width, height))
    eye = np.asarray(cam.eye, float)
    nx, ny = x.shape[:2]
    # a particle a few rows inside the edge nearest the camera, whose pixel's ray really hits the cloth
    a, b = max(2, nx // 8), max(2, ny // 8)
    cands = [x[nx // 2, b], x[nx // 2, -1 - b], x[a, ny // 2], x[-1 - a, ny // 2], x[nx // 2, ny // 2]]
    cands.sort(key=lambda q: np.linalg.norm(q - eye))
    picker = Picker()
    px = py = None
    for p in cands:
        pv = cam.view_proj(width / height) @ np.r_[p, 1.0]
        ndc = pv[:3] / pv[3]
        qx = float(np.clip(round((ndc[0] + 1) / 2 * width - 0.5), 0, width - 1))
        qy = float(np.clip(round(height - (ndc[1] + 1) / 2 * height - 0.5), 0, height - 1))  # y from the top
        o, d = cam.ray(qx, qy, width, height)
        if picker.pick(world.cloth, o, d) is not None:
            px, py = qx, qy
            break
    if px is None:
        px, py = (width - 1) / 2, (height - 1) / 2
    ev = [{"t": t_grab, "grab": {"pixel": [round(px), round(py)]}}]
    n = 12
    for k in range(1, n + 1):            # pull up and to the right over one second
        q = (px + 0.25 * width * k / n, py - 0.35 * height * k / n)
        ev.append({"t": round(t_grab + k / n, 4),
                   "move": {"pixel": [round(min(q[0], width - 1)), round(max(q[1], 0))]}})
    ev.append({"t": round(t_grab + 1.6, 4), "release": {}})
    ev.append({"t": round(t_grab + 2.0, 4), "wind": {"strength": 6.0, "direction": [1.0, 0.0, -0.3]}})
    return {"events": [e for e in ev if e["t"] < seconds]}


def offscreen_demo(args):
    from clothlab.app.commands.cli import build_parser
    from clothlab.app.offscreen.frames import render as render_run
    from clothlab.app.taichi_tuning.tiinit import init_taichi

    from clothlab.app.offscreen.atomic import atomic_dir, check_out_place

    t0 = time.time()
    out = Path(check_out_place(args.out, "--out", "dir", inputs=_inputs()))
    mat = _material(args)
    init_taichi(args.arch)
    script = out / "drag.json"
    fps = DEMO_FPS
    frames = int(round(args.seconds * fps))
    with atomic_dir(out) as work:         # DIR (drag.json, frames/, demo.mp4) replaced as a whole when complete
        (work / "drag.json").write_text(json.dumps(drag_script(DEMO_SCENE, args.width, args.height, args.seconds),
                                                   indent=1))
        rargs = build_parser().parse_args([
            "render", "--scene", DEMO_SCENE, "--out", str(work / "frames") + "/", "--frames", str(frames),
            "--fps", str(fps), "--width", str(args.width), "--height", str(args.height), "--material", str(mat),
            "--script", str(work / "drag.json"), "--video", str(work / "demo.mp4"), "--arch", args.arch])
        rargs.quiet = True                # its paths are the temporary's: the lines below name DIR's
        print(f"clothlab demo: rendering {frames} frames of '{DEMO_SCENE}' with a scripted drag ({script})", flush=True)
        render_run(rargs)
    print(f"clothlab demo: done in {time.time() - t0:.0f} s\n"
          f"  video:  {out / 'demo.mp4'}\n  frames: {out / 'frames'}/frame_00000.png ...\n"
          f"  script: {script}  (replay: clothlab render --scene {DEMO_SCENE} --script {script} ...)\n"
          f"  material: {mat}\n  interactive: clothlab run --scene {DEMO_SCENE} --material {mat}", flush=True)
    return 0
