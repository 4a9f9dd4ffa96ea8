"""`clothlab run`: the interactive GGUI window (see app/window/window.py for the controls)."""
import argparse

from clothlab.app.commands.cli import add_arch
from clothlab.app.window.hold_fps import DEFAULT_FPS as HOLD_FPS_DEFAULT


def register(sub):
    from clothlab.app.window.window import KEY_HELP

    p = sub.add_parser(
        "run", help="interactive window: drag the cloth, wind, lights, materials",
        description="Interactive GGUI window. Needs a display and Vulkan (lavapipe works); "
                    "without them it says so and exits 2 — use `clothlab render` offscreen. "
                    "Refused (one line, exit 2, before the window opens): a bad scene or option, a --screenshot "
                    "or --dump-positions place that cannot be written. Written on exit: --screenshot and "
                    "--dump-positions, each renamed into place when complete (permissions follow the umask).",
        epilog=KEY_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="hang", help="scene name (assets/scenes/NAME.toml) or a .toml path (default: hang)")
    from clothlab.app.window.split_view import SPLIT_CHOICES

    p.add_argument("--split", choices=SPLIT_CHOICES, default="off",
                   help="start with the split screen: the same cloth under two settings side by side, iterations "
                        "(1 | 16 passes), pcf (1 | 16 taps) or euler (explicit Euler springs | Verlet constraints); "
                        "the C key cycles them (default off)")
    add_window_options(p)
    add_arch(p)
    p.set_defaults(func=run)


def add_window_options(p):
    """The window's options, shared by `clothlab run` and `clothlab lesson`."""
    p.add_argument("--material", metavar="DIR", default=None,
                   help="fitted material folder (`clothlab fit --out DIR`); default: the bundled wool if already "
                        "fitted, else plain texture (the panel cycles through all found)")
    p.add_argument("--res", type=int, default=None, metavar="N", help="cloth particles per side (default: the scene's)")
    p.add_argument("--width", type=int, default=1280, help="window width in pixels (default 1280)")
    p.add_argument("--height", type=int, default=720, help="window height in pixels (default 720)")
    p.add_argument("--max-fps", type=int, default=60, help="frame-rate cap (default 60; the simulation runs on its "
                                                           "own fixed clock regardless)")
    p.add_argument("--paused", action="store_true",
                   help="start with the simulation paused (space resumes, N steps once): the scene as it starts")
    p.add_argument("--hide-panel", action="store_true",
                   help="start with the panel (and its HUD) hidden: the whole window is the picture (H shows it)")
    p.add_argument("--exit-after-frames", type=int, default=0, metavar="N", help="testing hook: quit after N frames")
    p.add_argument("--screenshot", metavar="FILE.png", default=None, help="testing hook: save the window's image on exit")
    p.add_argument("--dump-positions", metavar="FILE.npy", default=None,
                   help="testing hook: save the cloth positions (nx, ny, 3) on exit")
    p.add_argument("--render-scale", type=float, default=1.0, metavar="S",
                   help="render at S x the window size and upscale (0.25..1, default 1: every pixel rendered)")
    p.add_argument("--hold-fps", type=int, default=None, metavar="N",
                   help=f"while the camera or the lights move, adapt the render scale (0.25..1) to hold N frames per "
                        f"second; back to 1 when the view is still (default {HOLD_FPS_DEFAULT}, or off when "
                        "--render-scale is given; 0: off)")
    p.add_argument("--profile", metavar="FILE.csv", default=None,
                   help="write per frame: ms of simulation, render, present (what the HUD shows) to a CSV on exit")


def check_window_options(args):
    """Refuse bad window options (one line, exit 2) before any work; fill in --hold-fps's default."""
    from clothlab.app.offscreen.atomic import check_out_place
    from clothlab.app.errors import UserError

    if args.width < 64 or args.height < 64:
        raise UserError(f"--width/--height must be at least 64, got {args.width}x{args.height}")
    if args.exit_after_frames < 0:
        raise UserError(f"--exit-after-frames must be >= 0, got {args.exit_after_frames}")
    if args.screenshot and not args.screenshot.lower().endswith(".png"):
        raise UserError(f"--screenshot must name a .png file, got {args.screenshot}")
    import math
    if not (math.isfinite(args.render_scale) and 0.25 <= args.render_scale <= 1.0):
        raise UserError(f"--render-scale must be in 0.25..1, got {args.render_scale}")
    if args.hold_fps is None:
        args.hold_fps = HOLD_FPS_DEFAULT if args.render_scale == 1.0 else 0
    if not 0 <= args.hold_fps <= 240:
        raise UserError(f"--hold-fps must be in 0..240 (0: off), got {args.hold_fps}")
    if args.profile:
        if not args.profile.lower().endswith(".csv"):
            raise UserError(f"--profile must name a .csv file, got {args.profile}")
        check_out_place(args.profile, "--profile", kind="file")
    from clothlab.app.offscreen.out_rule import scene_file

    scene = getattr(args, "scene", None)          # (the lesson's window has its own scenes: bundled ones)
    material = getattr(args, "material", None)
    ins = [("--scene", scene_file(scene) if scene else None), ("--material", None if material == "plain" else material)]
    for flag, v in (("--screenshot", args.screenshot), ("--dump-positions", args.dump_positions)):
        if v:
            check_out_place(v, flag, "file", inputs=ins)          # before any work


def resolve_window_paths(args):
    """The window runs with another working directory: every path the user gave made absolute (and the
    material checked)."""
    from pathlib import Path

    from clothlab.app.errors import UserError

    for k in ("screenshot", "dump_positions", "material", "profile"):
        v = getattr(args, k)
        if v and v != "plain":
            setattr(args, k, str(Path(v).resolve()))
    if args.material and args.material != "plain" and not (Path(args.material) / "normal.png").is_file():
        raise UserError(f"--material {args.material}: not a fitted material folder (no normal.png); "
                        "give the --out folder of `clothlab fit`, or 'plain'")


def open_sandbox_window(args, title, build, split_builder=None):
    """Open the window (a missing Vulkan is reported at once), then build(args) -> (Sandbox, CameraRig, materials)
    with the window saying so; -> (SandboxWindow, the open window) to run inside `ui_workdir()`.
    split_builder() -> a second Sandbox of the scene, the split screen's right half (None: no split screen)."""
    from pathlib import Path

    from clothlab.app.window.display import open_window
    from clothlab.app.window.window import KEY_HELP, SandboxWindow, show_status

    fps_limit = max(1, args.max_fps) if args.max_fps else 1000
    export_dir = Path.cwd() / "clothlab-export"       # where the help says O writes: the starting folder
    window = open_window(title, (args.width, args.height), fps_limit)
    show_status(window, "building the scene ...")      # the window is up at once, saying what it does
    print(KEY_HELP, flush=True)
    try:
        # the renderer's fields have the window's size; the render scale draws a corner of them
        sb, rig, materials = build(args)
    except BaseException:
        window.destroy()
        raise
    sb.export_dir = export_dir
    win = SandboxWindow(sb, rig, materials, title=title,
                        exit_after_frames=args.exit_after_frames, screenshot=args.screenshot,
                        dump_positions=args.dump_positions, profile=args.profile, fps_limit=fps_limit,
                        window_res=(args.width, args.height), render_scale=args.render_scale,
                        hold_fps=args.hold_fps,
                        max_catchup_steps=sb.world.params.max_catchup_steps, key_help=False,
                        split_builder=split_builder)
    if getattr(args, "paused", False):
        sb.set("paused", True)
    win.panel_visible = not getattr(args, "hide_panel", False)
    return win, window


def run(args):
    from pathlib import Path

    from clothlab.app.window.display import check_display
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.app.taichi_tuning.tiinit import init_taichi
    from clothlab.app.window.window import show_status, ui_workdir

    check_window_options(args)
    load_scene(args.scene, res=args.res, where="command line")   # a bad scene is named first, display or not
    check_display()   # before any Taichi work: the no-display path is instant
    resolve_window_paths(args)
    init_taichi(args.arch)

    def build(args):
        from clothlab.app.sandbox.setup import build_sandbox, material_choices

        sb, rig = build_sandbox(args.scene, args.width, args.height, material=args.material, res=args.res,
                                arch=args.arch, default_material=True)
        return sb, rig, material_choices(sb.material)

    def build_right():
        """The split screen's right half: the same scene, size and material as the window's sandbox."""
        from clothlab.app.sandbox.setup import build_sandbox

        sb, _rig = build_sandbox(args.scene, args.width, args.height, material=win.sb.material, res=args.res,
                                 arch=args.arch)
        return sb

    title = f"clothlab - {Path(args.scene).stem}"
    with ui_workdir():
        win, window = open_sandbox_window(args, title, build, split_builder=build_right)
        if args.split != "off":
            show_status(window, f"building the split screen ({args.split}) ...")
            win.set_split(args.split)
        return win.run(window)
