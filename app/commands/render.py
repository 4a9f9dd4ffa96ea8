"""`clothlab render`: simulate a scene offscreen for N frames and write the last frame (or every frame) as PNG.

    clothlab render --scene NAME --out FILE.png [--frames N] [--width W --height H] [--material DIR|plain]
                    [--no-shadows] [--no-normal-map] [--pcf 1|9|16] [--shadow-size S]
                    [--light sun|point|spot|all] [--time-of-day H] [--arch cpu|gpu]

Frame k (0-based) shows the simulation at t = (k + 1)/fps; between frames the world advances by the
steps the fixed-rate clock says are due (sim/clock.py), so the result does not depend on render speed.
`render_frames` is the loop, with hooks for input scripts and video writers (before_frame / on_frame).
"""
import argparse
import os
import time
from pathlib import Path

from clothlab.app.errors import UserError
from clothlab.app.taichi_tuning.tiinit import current_arch

CONTRACT = """\
contract:
  refused (one line on stderr, exit 2, nothing written, before any simulating or rendering): an
    unknown scene or option, a scene file with an unknown field or a bad value (non-finite numbers
    or vectors, out-of-range values, a zero light or wind direction, a camera 'up' along the view),
    a bad input script, --out not ending in .png or /, an --out or --video that is a folder where a
    file is wanted (--out results or photos.png naming an existing folder: frames go into a folder
    only with the trailing slash, results/), lies under a file, cannot be created (e.g. /proc/x), is a
    symbolic link, or is, holds or lies inside an input (the scene and the files it names,
    --material, --script, the material cache); an --out DIR/ that holds anything clothlab did not
    write there (the folder rule: DIR/.clothlab-manifest.json lists what it wrote); an --export
    place that is a folder, --seed outside 0..2^32-1, a run beyond the work budget (at most 1e7 steps
    (--frames / --fps x rate), 1e11 particle-steps, 1e5 frames, 1e11 pixels: width x height x frames
    drawn).
  written: --out FILE.png: the last frame, renamed into place when complete. --out DIR/: every frame
    as DIR/frame_00000.png ... and DIR/.clothlab-manifest.json; DIR is replaced as a whole when the
    run completes (no frame of an older render survives). --video: MP4 or GIF, renamed into place
    when complete. --export FMT:
    the cloth mesh of each frame as DIR/cloth_00000.FMT ... (or FILE.FMT) and the colliders once. An interrupted
    or killed run leaves only hidden .NAME.clothlab-tmp-PID-* temporaries beside the output, which
    the next run removes. Permissions follow the umask.
  Ctrl-C stops the run within a fraction of a second (exit 130; temporaries removed).
  exit codes: 0 done, 2 refused input, 130 interrupted."""


def register(sub):
    from clothlab.app.commands.cli import add_arch

    p = sub.add_parser("render", help="offscreen rendering of a scene to PNG (last frame or every frame)",
                       description="Simulate a scene for N frames at the fixed rate and render it with the "
                                   "per-pixel renderer (Blinn-Phong, normal maps, PCF shadow maps).",
                       epilog=CONTRACT, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", required=True, help="scene name (assets/scenes/NAME.toml) or path to a .toml")
    p.add_argument("--out", required=True, help="FILE.png for the last frame, or DIR/ (with the trailing slash) for "
                   "DIR/frame_00000.png ...; DIR is replaced as a whole if it is empty or holds only what "
                   "clothlab wrote there")
    p.add_argument("--frames", type=int, default=60, help="frames to simulate (default 60)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per simulated second (default 30)")
    p.add_argument("--width", type=int, default=None, help="image width (default: scene [render] or 1280)")
    p.add_argument("--height", type=int, default=None, help="image height (default: scene [render] or 720)")
    p.add_argument("--material", default=None, metavar="DIR|plain",
                   help="a `clothlab fit` output folder for the cloth, or 'plain' for plain texture mapping "
                        "(default: the scene's [render] material, else the bundled fitted wool, as in the window "
                        "and the demo; fitted on first use, then cached)")
    p.add_argument("--no-shadows", action="store_true", help="switch shadow mapping off")
    p.add_argument("--no-normal-map", action="store_true", help="plain texture mapping (no normal map)")
    from clothlab.render.settings import RenderSettings      # no Taichi import: the defaults the help quotes

    d = RenderSettings()
    p.add_argument("--pcf", type=int, choices=[1, 9, 16], default=None,
                   help=f"PCF taps (default: scene [render] or {d.pcf})")
    p.add_argument("--shadow-size", type=int, default=None,
                   help=f"shadow map size in texels (default: scene [render] or {d.shadow_size})")
    p.add_argument("--light", choices=["sun", "point", "spot", "all"], default=None,
                   help="which of the scene's lights to use (default all)")
    p.add_argument("--time-of-day", type=float, default=None, help="hours 0..24 for the sun and moon")
    p.add_argument("--res", type=int, default=None, help="cloth resolution override (N x N particles)")
    from clothlab.app.offscreen.export import FORMATS

    p.add_argument("--export", choices=FORMATS, default=None,
                   help="also write the cloth mesh of each rendered frame (DIR/cloth_00000.FMT ..., or FILE.FMT "
                        "beside FILE.png) and the colliders once (DIR/colliders.FMT or FILE_colliders.FMT)")
    from clothlab.app.offscreen.scripted_render import add_arguments
    add_arguments(p)     # --script input.json, --video out.mp4|out.gif, --seed
    add_arch(p)
    p.set_defaults(func=run)
    return p


def out_is_dir(out: str) -> bool:
    """Frames go into a folder only when asked for one: an --out ending with a slash."""
    return out.endswith(("/", os.sep))


def _inputs(args, scene=None):
    """The command's inputs, which no output may be, hold or lie inside (app/offscreen/out_rule.py)."""
    from clothlab.app.offscreen.out_rule import cache_input, scene_file, scene_inputs

    ins = scene_inputs(scene) if scene is not None else [("--scene", scene_file(args.scene))]
    ins += [("--material", args.material if args.material != "plain" else None),
            ("--script", getattr(args, "script", None))]
    return ins + (cache_input() if args.material is None else [])


def check_args(args):
    from clothlab.app.offscreen.budget import MAX_FRAMES

    if args.frames is None or not 1 <= args.frames <= MAX_FRAMES:
        raise UserError(f"--frames must be in 1..{MAX_FRAMES} (the work budget), got {args.frames}")
    if not (args.fps > 0 and args.fps <= 1000):
        raise UserError(f"--fps must be in (0, 1000], got {args.fps}")
    for name in ("width", "height"):
        v = getattr(args, name)
        if v is not None and not 16 <= v <= 8192:
            raise UserError(f"--{name} must be in 16..8192, got {v}")
    if args.shadow_size is not None and not 16 <= args.shadow_size <= 8192:
        raise UserError(f"--shadow-size must be in 16..8192, got {args.shadow_size}")
    if args.time_of_day is not None and not 0 <= args.time_of_day <= 24:
        raise UserError(f"--time-of-day must be in 0..24 hours, got {args.time_of_day}")
    from clothlab.app.offscreen.atomic import check_out_place

    ins = _inputs(args)
    if not out_is_dir(args.out):
        if Path(args.out).is_dir() and not Path(args.out).is_symlink():
            raise UserError(f"--out {args.out}: is a folder; give FILE.png, or {args.out}/ (with the "
                            "trailing slash) to write every frame into it")
        if Path(args.out).suffix.lower() != ".png":
            raise UserError(f"--out {args.out}: give a .png file, or a folder ending with / for every frame")
        check_out_place(args.out, "--out", "file", inputs=ins)
        if getattr(args, "export", None):     # FILE.FMT and FILE_colliders.FMT beside FILE.png, checked now
            stem = Path(args.out).with_suffix("")
            for p in (f"{stem}.{args.export}", f"{stem}_colliders.{args.export}"):
                check_out_place(p, "--export", "file", inputs=ins)
    else:
        check_out_place(args.out.rstrip("/\\") or ".", "--out", "dir", inputs=ins)
    if getattr(args, "video", None):
        from clothlab.app.offscreen.video import check_video_path

        check_video_path(args.video)
        check_out_place(args.video, "--video", "file", inputs=ins)
    if args.material is not None and args.material != "plain" and not Path(args.material).is_dir():
        raise UserError(f"--material {args.material}: no such folder (give the --out folder of `clothlab fit`)")


def settings_from_args(scene, args):
    from clothlab.app.scene.scene_render import settings_for_scene

    s = settings_for_scene(scene)
    if args.width is not None:
        s.width = args.width
    if args.height is not None:
        s.height = args.height
    if args.no_shadows:
        s.shadows = False
    if args.no_normal_map:
        s.normal_map = False
    if args.pcf is not None:
        s.pcf = args.pcf
    if args.shadow_size is not None:
        s.shadow_size = args.shadow_size
    if args.light is not None:
        s.light = args.light
    if args.time_of_day is not None:
        s.time_of_day = args.time_of_day
    return s.validate("command line")


def build(args):
    """scene, world, renderer, camera, lights from the arguments (the app's extensions reuse this)."""
    from clothlab.app.taichi_tuning import codegen
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.app.taichi_tuning.tiinit import init_taichi

    scene = load_scene(args.scene, res=getattr(args, "res", None), seed=getattr(args, "seed", None),
                       where="command line")
    from clothlab.app.offscreen.out_rule import check_apart

    for flag in ("--out", "--video"):     # apart from the files the scene names, too (mask, height map, material)
        if getattr(args, flag[2:], None):
            check_apart(getattr(args, flag[2:]).rstrip("/\\") or ".", _inputs(args, scene), flag)
    settings = settings_from_args(scene, args)
    # each drawn frame and each step launches the kernels again: a short run takes the quick code generation
    drawn = args.frames if (out_is_dir(args.out) or getattr(args, "video", None) or getattr(args, "script", None)) else 1
    steps = check_budget(args, scene, settings, drawn)
    init_taichi(args.arch, codegen=codegen.for_run(frames=drawn, steps=steps))
    from clothlab.app.scene.scene_render import lights_for
    from clothlab.render.renderer import Renderer
    from clothlab.app.scene.scene_render import camera_for
    from clothlab.app.scene.view import material_for
    from clothlab.sim.world import World

    rig = lights_for(scene, settings)
    camera = camera_for(scene, settings)
    material = material_for(scene, args.material)       # (app/scene/view.py: the library view draws the same)
    world = World(scene, arch=current_arch())
    renderer = Renderer(settings)
    from clothlab.app.scene.world_view import bind_world
    bind_world(renderer, world)
    renderer.set_material(material)
    return scene, world, renderer, camera, rig


def check_budget(args, scene, settings, drawn):
    """The steps, particle-steps and pixels the arguments ask for, within the work budget (app/offscreen/budget.py),
    before any work; returns the steps."""
    from clothlab.app.offscreen.budget import check_work

    rate = scene.params.rate
    steps = args.frames / args.fps * rate          # a float: 1e302 is refused, never converted
    check_work(f"--frames {args.frames} at --fps {args.fps:g} ({rate:g} steps/s, {scene.cloth.nx}x{scene.cloth.ny} "
               f"cloth, {settings.width}x{settings.height})", steps=steps, particles=scene.cloth.nx * scene.cloth.ny,
               frames=args.frames, pixels=float(settings.width) * settings.height * drawn)
    return int(steps)


def render_frames(world, renderer, camera, lights, n_frames, fps=30.0, on_frame=None, before_frame=None,
                  render_all=True, advance=None, on_steps=None):
    """Advance the world at its fixed rate and render frame k at t = (k + 1)/fps; yields k after each frame.
    before_frame(k, t) runs before the steps of frame k (input scripts), on_frame(k, renderer) after its
    render (PNG/video writers); advance(n) replaces world.advance (input scripts fire events between
    steps). With render_all=False only the last frame is rendered (and on_frame'd). on_steps(n) after each
    slice of n steps (a progress bar).
    `lights` may be a callable (k, t) -> LightRig (a moving sun)."""
    from clothlab.app.offscreen.budget import Sliced
    from clothlab.sim.clock import FixedClock

    clock = FixedClock(world.params.rate, max_catchup_steps=1 << 30)
    steps = Sliced(advance or world.advance, on_steps)      # bounded launches, so that Ctrl-C is seen
    for k in range(n_frames):
        t = (k + 1) / fps
        if before_frame is not None:
            before_frame(k, t)
        steps(clock.due(t))
        if render_all or k == n_frames - 1:
            rig = lights(k, t) if callable(lights) else lights
            renderer.render(camera, rig)
            if on_frame is not None:
                on_frame(k, renderer)
        yield k


def run(args):
    check_args(args)
    scripted = bool(getattr(args, "script", None) or getattr(args, "video", None))
    if scripted:
        from clothlab.app.offscreen.scripted_render import ScriptHooks, check_arguments
        check_arguments(args)
    scene, world, renderer, camera, rig = build(args)
    hooks = ScriptHooks(args, scene, world, renderer, camera) if scripted else None
    wrap = hooks.wrap if hooks else (lambda f: f)
    if hooks:
        loop = dict(advance=hooks.advance)
    else:                   # a bar of steps on a terminal (the scripted render shows one of frames)
        from clothlab.app.offscreen.budget import step_bar

        bar = step_bar(int(args.frames / args.fps * world.params.rate), "render")
        loop = dict(on_steps=bar.update)
    if hooks:
        rig = hooks.lights     # the script's `set` events may change the lights
    from clothlab.app.offscreen.atomic import atomic_dir, atomic_file

    to_dir = out_is_dir(args.out)
    t0 = time.perf_counter()
    try:
        if to_dir:
            final = Path(args.out.rstrip("/\\") or ".")
            with atomic_dir(final) as work:      # replaces DIR as a whole once every frame is written
                ex = None
                if getattr(args, "export", None):
                    from clothlab.app.offscreen.export import Exporter
                    ex = Exporter(work, args.export)

                def write(k, r):
                    r.save_png(work / f"frame_{k:05d}.png")
                    if ex is not None:
                        ex.frame(world, k)
                for _ in render_frames(world, renderer, camera, rig, args.frames, args.fps, on_frame=wrap(write),
                                       **loop):
                    pass
            written = f"{args.frames} frames in {final}/"
        else:
            for _ in render_frames(world, renderer, camera, rig, args.frames, args.fps, on_frame=wrap(None),
                                   render_all=hooks.render_all if hooks else False, **loop):
                pass
            with atomic_file(args.out) as tmp:
                renderer.save_png(tmp)
            written = args.out
            if getattr(args, "export", None):
                from clothlab.app.offscreen.export import Exporter

                stem = Path(args.out).with_suffix("")
                ex = Exporter(stem.parent, args.export)
                ex.colliders(world, Path(f"{stem}_colliders.{args.export}"))
                ex.frame(world, path=Path(f"{stem}.{args.export}"))
                written += f" (+ {stem}.{args.export})"
    except BaseException:
        if hooks:
            hooks.abort()
        else:
            bar.close()
        raise
    if hooks:
        written += hooks.finish()
    else:
        bar.close()
    dt = time.perf_counter() - t0
    st = renderer.settings
    if getattr(args, "quiet", False):    # the demo renders into its own temporary folder and says where it put it
        return 0
    print(f"render: {scene.name} {st.width}x{st.height}, {args.frames} frames "
          f"(t = {args.frames / args.fps:.2f} s, {world.steps} steps) -> {written} in {dt:.1f} s")
    return 0
