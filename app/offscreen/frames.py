"""The offscreen frame loop of `clothlab render` and everything that runs it: the arguments checked, the scene
built (world, renderer, camera, lights, material), the frames rendered and written.

Frame k (0-based) shows the simulation at t = (k + 1)/fps; between frames the world advances by the
steps the fixed-rate clock says are due (sim/clock.py), so the result does not depend on render speed.
`render_frames` is the loop, with hooks for input scripts and video writers (before_frame / on_frame);
`render(args)` is the command's whole run, which the demo shares.
"""
import os
import time
from pathlib import Path

from clothlab.app.errors import UserError
from clothlab.app.taichi_tuning.tiinit import current_arch


def out_is_dir(out: str) -> bool:
    """Frames go into a folder only when asked for one: an --out ending with a slash."""
    return out.endswith(("/", os.sep))


def render_inputs(args, scene=None):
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

    ins = render_inputs(args)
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
    if getattr(args, "antialias", None) is not None:
        s.antialias = args.antialias
    if getattr(args, "thesis_look", False):
        s = s.thesis()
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
            check_apart(getattr(args, flag[2:]).rstrip("/\\") or ".", render_inputs(args, scene), flag)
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


def render(args):
    """The `clothlab render` command after its arguments are parsed: check them (one line, exit 2), build the
    scene, world and renderer, run the frame loop and write the PNG, the frames folder, the video and the
    exports. The demo runs the same path with the arguments it builds."""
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
