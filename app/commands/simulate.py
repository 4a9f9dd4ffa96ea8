"""`clothlab simulate`: run a scene offscreen for S simulated seconds -> DIR/positions.npy + DIR/metrics.json."""
import argparse
import math

from clothlab.app.errors import UserError
from clothlab.app.taichi_tuning.tiinit import current_arch
from clothlab.sim.params import SOLVERS

CONTRACT = """\
contract:
  refused (one line on stderr, exit 2, nothing written, before any simulating): an unknown scene or
    option, a scene file with an unknown field or a bad value (non-finite numbers or vectors, values
    out of range, e.g. [sim] rate other than 60 or 100, gravity beyond 1000 m/s^2, a zero wind
    direction), --seconds <= 0, > 1e5 or shorter than one step, --seed outside 0..2^32-1, a run
    beyond the work budget (at most 1e7 steps, 1e11 particle-steps: particles x steps, 1e5 --export
    files), an --out that is a file, lies under a file or cannot be created (e.g. /proc/x), is a
    symbolic link, is the working, home or root folder, is, holds or lies inside an input (the scene
    file, its mask or height map), or is a folder that holds anything clothlab did not write there
    (the folder rule: its .clothlab-manifest.json lists what it wrote).
  written: DIR/positions.npy (float32 (res, res, 3)) and DIR/metrics.json (valid JSON; a value that
    is not finite is null); with --export FMT also DIR/cloth_00000.FMT ... (the cloth after every
    --every K steps: positions, normals, uv, live quads) and DIR/colliders.FMT (once), and
    DIR/.clothlab-manifest.json. DIR is replaced as a whole when the run completes (an older DIR that
    clothlab wrote goes); until then nothing in DIR changes. An interrupted or killed run leaves only a hidden
    .DIR.clothlab-tmp-PID-* beside DIR, which the next run removes. Permissions follow the umask.
  Ctrl-C stops the stepping within a fraction of a second (exit 130; the temporary is removed).
  exit codes: 0 done, 2 refused input, 130 interrupted."""


def register(sub):
    from clothlab.app.commands.cli import add_arch
    from clothlab.app.scene.config import list_scenes

    p = sub.add_parser("simulate", help="offscreen cloth simulation -> positions.npy + metrics.json",
                       description="Run a scene for --seconds of simulated time at the fixed rate and write "
                                   "DIR/positions.npy (float32, (res, res, 3)) and DIR/metrics.json.",
                       epilog=CONTRACT, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", required=True, help=f"scene name ({', '.join(list_scenes())}) or path to a .toml")
    p.add_argument("--seconds", required=True, type=float, help="simulated seconds (> 0)")
    p.add_argument("--out", required=True,
                   help="output folder (created, or replaced as a whole when the run is done, if it is empty or "
                        "holds only what clothlab wrote there)")
    p.add_argument("--res", type=int, help="particles per side (overrides the scene; 2..1024)")
    p.add_argument("--solver", choices=SOLVERS, help="constraint solver (default: the scene's, else xpbd with 3 substeps)")
    p.add_argument("--iterations", type=int, help="relaxation iterations per step, gauss-seidel and jacobi (>= 1)")
    p.add_argument("--substeps", type=int, help="xpbd substeps per step (>= 1)")
    from clothlab.app.scene.config import RATES

    p.add_argument("--rate", type=int, choices=[int(r) for r in RATES],
                   help="fixed steps per second (default 100)")
    from clothlab.app.scene.config import seed_arg

    p.add_argument("--seed", type=seed_arg, help="seed of the scene's initial jitter, 0..2^32-1 (default 0)")
    from clothlab.app.offscreen.export import FORMATS

    p.add_argument("--export", choices=FORMATS, help="also write the cloth mesh every K steps as "
                   "DIR/cloth_NNNNN.FMT and the colliders once as DIR/colliders.FMT (obj, ply or npz)")
    p.add_argument("--every", type=int, default=1, metavar="K", help="with --export: every K-th step (default 1)")
    add_arch(p)
    p.set_defaults(func=run)


def run(args):
    if not (args.seconds > 0 and math.isfinite(args.seconds)) or args.seconds > 1e5:
        raise UserError(f"--seconds must be a positive number of simulated seconds (<= 1e5), got {args.seconds}")
    for name in ("iterations", "substeps"):
        v = getattr(args, name)
        if v is not None and not (1 <= v <= 1000):
            raise UserError(f"--{name} must be in 1..1000, got {v}")
    if args.res is not None and not (2 <= args.res <= 1024):
        raise UserError(f"--res must be in 2..1024, got {args.res}")
    if not (1 <= args.every <= 1_000_000):
        raise UserError(f"--every must be in 1..1000000 steps, got {args.every}")
    from clothlab.app.offscreen.atomic import atomic_dir, check_out_place, dump_json

    from clothlab.app.offscreen.out_rule import check_apart, scene_file, scene_inputs

    out = check_out_place(args.out, "--out", "dir", inputs=[("--scene", scene_file(args.scene))])

    from clothlab.app.scene.scene_file import load_scene
    scene = load_scene(args.scene, res=args.res, seed=args.seed, solver=args.solver, iterations=args.iterations,
                       substeps=args.substeps, rate=None if args.rate is None else float(args.rate),
                       where="clothlab simulate")
    check_apart(out, scene_inputs(scene), "--out")      # the files the scene names (mask, height map)

    from clothlab.app.taichi_tuning import codegen
    from clothlab.app.taichi_tuning.tiinit import init_taichi
    n = check_steps(args.seconds, scene)
    if args.export:
        from clothlab.app.offscreen.budget import check_work

        check_work(f"--export every {args.every} steps of {n}", frames=n // args.every)
    init_taichi(args.arch, codegen=codegen.for_run(steps=n))
    import numpy as np
    from clothlab.sim.world import World

    world = World(scene, arch=current_arch())
    from clothlab.app.offscreen.budget import Sliced, step_bar

    bar = step_bar(n, "simulate")
    advance = Sliced(world.advance, on_slice=bar.update)

    def sliced(k):              # bounded launches, so that Ctrl-C is seen (app/offscreen/budget.py)
        try:
            advance(k)
        except BaseException:
            bar.close()         # the bar's last line ends before the error's
            raise
    # the whole of DIR is written into a temporary beside it, which then replaces it (app/offscreen/atomic.py)
    with atomic_dir(out) as d:
        if args.export:
            from clothlab.app.offscreen.export import Exporter

            ex = Exporter(d, args.export)
            for _ in range(n // args.every):
                sliced(args.every)
                ex.frame(world)
            sliced(n % args.every)
        else:
            sliced(n)
        bar.close()
        metrics = world.metrics()
        metrics["scene"] = scene.name
        metrics["seconds"] = float(args.seconds)
        x = world.cloth.x.to_numpy().astype(np.float32)
        np.save(d / "positions.npy", x)
        dump_json(metrics, d / "metrics.json")
    print(f"simulated {scene.name} {scene.cloth.nx}x{scene.cloth.ny} for {args.seconds:g} s ({n} steps, "
          f"{metrics['wall_s']:.2f} s wall): mean stretch {_fmt(metrics['stretch_mean_pct'])} %, "
          f"max speed {_fmt(metrics['max_speed'])} m/s -> {out}/positions.npy, metrics.json")
    return 0


def check_steps(seconds, scene):
    """The steps --seconds asks for at the scene's rate: at least one, within the work budget."""
    from clothlab.app.offscreen.budget import check_work

    rate = scene.params.rate
    steps = seconds * rate
    check_work(f"--seconds {seconds:g} at {rate:g} steps/s on a {scene.cloth.nx}x{scene.cloth.ny} cloth", steps=steps,
               particles=scene.cloth.nx * scene.cloth.ny)
    n = int(round(steps))
    if n < 1:
        raise UserError(f"--seconds {seconds:g} is less than one step (at least {1 / rate:g} s at {rate:g} steps/s)")
    return n


def _fmt(v):
    return "nan" if v is None or not math.isfinite(v) else f"{v:.3f}"
