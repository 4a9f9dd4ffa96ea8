"""`clothlab lesson`: the window in lesson mode (Right/Left step through app/lesson/steps.py), or offscreen a video
and a handout of the same steps."""
import argparse
import sys

from clothlab.app.commands.cli import add_arch

CONTRACT = """\
keys: Right / Left: next / previous step (the panel and every key of `clothlab run` still work).
contract:
  refused (one line on stderr, exit 2, nothing written, before any work): --step outside 1..N, a bad window
    option (as `clothlab run`), --seconds-per-step outside 0.2..60, --fps outside 1..60, an offscreen
    --width/--height outside 16..8192, an --out that is a file, lies under a file or cannot be created, is a
    symbolic link, is, holds or lies inside the material cache, or holds anything clothlab did not write there
    (the folder rule).
  written (--offscreen): DIR/lesson.mp4, DIR/index.md (the handout), DIR/steps/step_KK.png and
    DIR/.clothlab-manifest.json, the folder moved into place when complete.
  printed on exit (window): `lesson: step K of N`.
  exit codes: 0 done, 2 refused input, 130 interrupted."""


def register(sub):
    from clothlab.app.commands.run import add_window_options
    from clothlab.app.lesson.steps import STEPS

    p = sub.add_parser(
        "lesson", help="guided lesson: the thesis's ideas one at a time, in the window or as a video + handout",
        description=f"The window in lesson mode: {len(STEPS)} steps in the thesis's order, each setting its scene and "
                    "switching on one idea, with a caption on screen. --offscreen writes the same steps as a video "
                    "with the captions drawn in and a handout (default size 320x180 there).",
        epilog=CONTRACT, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--step", type=int, default=1, metavar="K", help=f"start at step K (1..{len(STEPS)}, default 1)")
    add_window_options(p)
    p.add_argument("--offscreen", action="store_true", help="no window: write DIR/lesson.mp4, index.md, steps/")
    p.add_argument("--out", default="out/lesson", metavar="DIR", help="offscreen output folder (default out/lesson)")
    p.add_argument("--seconds-per-step", type=float, default=2.0, metavar="S",
                   help="offscreen: video seconds per step (default 2)")
    p.add_argument("--fps", type=int, default=15, help="offscreen: video frames per second (default 15)")
    p.set_defaults(width=None, height=None)
    add_arch(p)
    p.set_defaults(func=run)


def lesson_material(arg):
    """The fitted folder the material steps use: --material, else the bundled wool if fitted, else any fitted
    folder in the cache, else plain (never fits anything here)."""
    from pathlib import Path

    if arg:
        return arg if arg == "plain" else str(Path(arg).resolve())
    from clothlab.app.scene import bundled
    from clothlab.app.sandbox.setup import bundled_materials_found

    if bundled.is_cached():
        return str(bundled.default_material())
    found = bundled_materials_found()
    return next((m for m in found if "wool" in m), found[0] if found else "plain")


def make_lesson(args, width, height, blow_up_after_s=1.5, board_period_s=4.0):
    from clothlab.app.lesson.lesson import Lesson
    from clothlab.app.sandbox.setup import build_sandbox

    def build(scene):
        return build_sandbox(scene, width, height, material="plain", res=args.res, arch=args.arch)

    return Lesson(build, material=lesson_material(args.material), blow_up_after_s=blow_up_after_s,
                  board_period_s=board_period_s)


def run(args):
    from clothlab.app.errors import UserError
    from clothlab.app.lesson.steps import STEPS

    if args.offscreen:
        from clothlab.app.offscreen.atomic import check_out_place

        from clothlab.app.offscreen.out_rule import cache_input

        check_out_place(args.out, "--out", "dir", inputs=cache_input())   # first, before any other work
    if not 1 <= args.step <= len(STEPS):
        raise UserError(f"--step must be in 1..{len(STEPS)}, got {args.step}")
    if args.res is not None and not 4 <= args.res <= 512:
        raise UserError(f"--res must be in 4..512, got {args.res}")
    if args.material and args.material != "plain":
        from pathlib import Path

        if not (Path(args.material) / "normal.png").is_file():
            raise UserError(f"--material {args.material}: not a fitted material folder (no normal.png); "
                            "give the --out folder of `clothlab fit`, or 'plain'")
    if args.offscreen:
        return offscreen(args)
    return window(args)


def window(args):
    from clothlab.app.commands.run import check_window_options, open_sandbox_window, resolve_window_paths
    from clothlab.app.window.display import check_display
    from clothlab.app.sandbox.setup import material_choices
    from clothlab.app.taichi_tuning.tiinit import init_taichi
    from clothlab.app.window.window import ui_workdir

    from clothlab.app.window.display import NoDisplay
    from clothlab.app.errors import UserError

    args.width, args.height = args.width or 1280, args.height or 720
    check_window_options(args)
    try:
        check_display()
    except NoDisplay as e:
        reason = str(e).split(";")[0].replace("clothlab run", "the lesson window")
        raise UserError(f"{reason}; use "
                        "`xvfb-run -a clothlab lesson ...`, or write the video and handout with "
                        "`clothlab lesson --offscreen --out DIR`") from None
    resolve_window_paths(args)
    init_taichi(args.arch)
    lesson = make_lesson(args, args.width, args.height)

    def build(args):
        sb, rig = lesson.go(args.step - 1)
        return sb, rig, material_choices(lesson.material)

    with ui_workdir():
        win, window_ = open_sandbox_window(args, "clothlab - lesson", build)
        win.set_lesson(lesson)
        print(f"{lesson.position()}: {lesson.step.title}", flush=True)
        return win.run(window_)


def offscreen(args):
    import time

    from clothlab.app.offscreen.atomic import atomic_dir, check_out_place
    from clothlab.app.errors import UserError
    from clothlab.app.lesson.offscreen import write_lesson
    from clothlab.app.taichi_tuning.tiinit import init_taichi

    w, h = args.width or 320, args.height or 180
    for name, v in (("width", w), ("height", h)):
        if not 16 <= v <= 8192:
            raise UserError(f"--{name} must be in 16..8192, got {v}")
    if not 0.2 <= args.seconds_per_step <= 60:
        raise UserError(f"--seconds-per-step must be in 0.2..60, got {args.seconds_per_step}")
    if not 1 <= args.fps <= 60:
        raise UserError(f"--fps must be in 1..60, got {args.fps}")
    from clothlab.app.offscreen.out_rule import cache_input

    out = check_out_place(args.out, "--out", "dir", inputs=cache_input())
    t0 = time.time()
    init_taichi(args.arch)
    # the slow-motion blow-up 0.6 into its step; the fit step's photographs for the first half, its maps after
    lesson = make_lesson(args, w, h, blow_up_after_s=0.6 * args.seconds_per_step,
                         board_period_s=0.5 * args.seconds_per_step)
    with atomic_dir(out) as d:
        write_lesson(lesson, d, args.seconds_per_step, args.fps, log=lambda m: print(m, flush=True))
    print(f"clothlab lesson: {len(lesson)} steps in {time.time() - t0:.0f} s\n  video:   {out}/lesson.mp4\n"
          f"  handout: {out}/index.md\n  pictures: {out}/steps/step_01.png ...", file=sys.stdout, flush=True)
    return 0
