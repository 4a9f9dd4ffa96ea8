"""`clothlab synth MATERIAL --out DIR`: synthetic Bonn-layout BTF with ground truth (issue 3)."""
from app.errors import UserError


def register(sub):
    from app.cli import add_arch
    from fit.synth import MATERIALS

    p = sub.add_parser("synth", help="render a synthetic BTF material (Bonn-layout zip + normal_gt.npy + albedo_gt.npy)")
    p.add_argument("material", choices=MATERIALS)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size", type=int, default=256, help="texels per side (default 256)")
    add_arch(p)
    p.set_defaults(func=run)


def run(args):
    import os
    import shutil
    import tempfile
    from pathlib import Path

    from app.tiinit import init_taichi
    from fit.report import check_out_dir
    from fit.synth import write_bonn

    if not 8 <= args.size <= 2048:
        raise UserError(f"--size must be between 8 and 2048, got {args.size}")
    out = check_out_dir(args.out)
    init_taichi(args.arch)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".synth-", dir=out))
    try:
        z = write_bonn(tmp, args.material, N=args.size, seed=args.seed)
        for f in tmp.iterdir():
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"synth {args.material} {args.size}x{args.size} seed {args.seed} -> {out / z.name}, "
          f"{out / 'normal_gt.npy'}, {out / 'albedo_gt.npy'}")
