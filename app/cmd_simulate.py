"""`clothlab simulate`: run a scene offscreen for S simulated seconds -> DIR/positions.npy + DIR/metrics.json."""
from app.tiinit import current_arch
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

from app.errors import UserError
from sim.params import SOLVERS


def register(sub):
    from app.cli import add_arch
    from app.config import list_scenes

    p = sub.add_parser("simulate", help="offscreen cloth simulation -> positions.npy + metrics.json",
                       description="Run a scene for --seconds of simulated time at the fixed rate and write "
                                   "DIR/positions.npy (float32, (res, res, 3)) and DIR/metrics.json.")
    p.add_argument("--scene", required=True, help=f"scene name ({', '.join(list_scenes())}) or path to a .toml")
    p.add_argument("--seconds", required=True, type=float, help="simulated seconds (> 0)")
    p.add_argument("--out", required=True, help="output folder (created; files replaced atomically)")
    p.add_argument("--res", type=int, help="particles per side (overrides the scene; 2..1024)")
    p.add_argument("--solver", choices=SOLVERS, help="constraint solver (default: the scene's, else xpbd with 3 substeps)")
    p.add_argument("--iterations", type=int, help="relaxation iterations per step, gauss-seidel and jacobi (>= 1)")
    p.add_argument("--substeps", type=int, help="xpbd substeps per step (>= 1)")
    p.add_argument("--rate", type=int, choices=[60, 100], help="fixed steps per second (default 100)")
    p.add_argument("--seed", type=int, help="seed of the scene's initial jitter (default 0)")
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
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} exists and is not a folder")

    from app.scene_file import load_scene
    scene = load_scene(args.scene, res=args.res, seed=args.seed, solver=args.solver, iterations=args.iterations,
                       substeps=args.substeps, rate=None if args.rate is None else float(args.rate),
                       where="clothlab simulate")

    from app.tiinit import init_taichi
    init_taichi(args.arch)
    import numpy as np
    from sim.world import World

    world = World(scene, arch=current_arch())
    n = int(round(args.seconds * world.params.rate))
    world.advance(n)
    metrics = world.metrics()
    metrics["scene"] = scene.name
    metrics["seconds"] = float(args.seconds)
    x = world.cloth.x.to_numpy().astype(np.float32)

    # write into a temp folder beside DIR, then move the files in: no half-written output
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".simulate-", dir=out))
    try:
        np.save(tmp / "positions.npy", x)
        with open(tmp / "metrics.json", "w") as f:
            json.dump(metrics, f, indent=2)
        for name in ("positions.npy", "metrics.json"):
            os.replace(tmp / name, out / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"simulated {scene.name} {scene.cloth.nx}x{scene.cloth.ny} for {args.seconds:g} s ({n} steps, "
          f"{metrics['wall_s']:.2f} s wall): mean stretch {_fmt(metrics['stretch_mean_pct'])} %, "
          f"max speed {_fmt(metrics['max_speed'])} m/s -> {out}/positions.npy, metrics.json")
    return 0


def _fmt(v):
    return "nan" if v is None else f"{v:.3f}"
