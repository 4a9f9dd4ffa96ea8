"""`clothlab synth NAME --out DIR`: synthetic test material with ground truth.

A fabric (Bonn-layout zip, 81 lights, two views) or a glossy curved object (sphere, bumps: a lights.json stack of
8/16-bit PNGs with a Blinn-Phong lobe, cast shadows, optional ambient, Bonn's 81 or a generic hemisphere of lights).
Both write normal_gt.npy and albedo_gt.npy for `clothlab fit --gt`.
"""
import math
from pathlib import Path

from clothlab.app.errors import UserError


def register(sub):
    from clothlab.app.commands.cli import add_arch
    from clothlab.fit.synth import MATERIALS
    from clothlab.fit.synth_objects import LIGHT_SETS, OBJECTS

    p = sub.add_parser("synth", help="render a synthetic fabric (Bonn-layout zip) or glossy object (lights.json "
                                     "stack), with ground-truth normal_gt.npy + albedo_gt.npy",
                       description="Fabrics: UBO_<NAME><size>.zip. Objects (sphere, bumps): img_XXX.png + "
                                   "lights.json. Refused with one line and exit code 2, nothing written: an --out "
                                   "that cannot be written, is a symbolic link or a folder holding anything clothlab "
                                   "did not write there (the folder rule), out-of-range or non-finite options. DIR "
                                   "(with .clothlab-manifest.json: what clothlab wrote) is replaced as a whole when "
                                   "complete; a killed run's hidden .DIR.clothlab-tmp-PID-* beside DIR "
                                   "is removed by the next run; permissions follow the umask.")
    p.add_argument("material", choices=MATERIALS + OBJECTS, metavar="NAME",
                   help=f"fabric ({', '.join(MATERIALS)}) or object ({', '.join(OBJECTS)})")
    p.add_argument("--out", required=True, help="output folder (replaced as a whole if it is empty or holds only "
                   "what clothlab wrote there)")
    from clothlab.app.scene.config import seed_arg

    p.add_argument("--seed", type=seed_arg, default=0, help="seed of the synthetic material, 0..2^32-1 (default 0)")
    p.add_argument("--size", type=int, default=None, help="texels per side (default: fabrics 256, objects 128)")
    g = p.add_argument_group("objects only")
    g.add_argument("--lights", choices=LIGHT_SETS, default="hemi50",
                   help="hemi50: 50 directions spread over the hemisphere down to 75 degrees; bonn81: Bonn's 81")
    g.add_argument("--exponent", type=float, default=50.0, help="Blinn-Phong exponent, 1-1000 (default 50)")
    g.add_argument("--peak", type=float, default=1.0, help="peak specular over peak diffuse, 0-10 (default 1)")
    g.add_argument("--ambient", type=float, default=0.0, help="ambient level times the albedo, 0-1 (default 0)")
    g.add_argument("--no-shadows", action="store_true", help="no cast shadows")
    g.add_argument("--bits", type=int, choices=[8, 16], default=16, help="PNG bit depth (default 16)")
    g.add_argument("--grey", action="store_true", help="one-channel PNGs (grey albedo)")
    g.add_argument("--intensities", action="store_true", help="per-light intensities (0.6-1) in lights.json")
    add_arch(p)
    p.set_defaults(func=run)


def _check(name, v, lo, hi):
    if not (math.isfinite(v) and lo <= v <= hi):
        raise UserError(f"--{name} must be a finite number in [{lo:g}, {hi:g}], got {v}")


def run(args):
    from clothlab.app.offscreen.atomic import atomic_dir, check_out_place
    from clothlab.app.taichi_tuning.tiinit import init_taichi
    from clothlab.fit.synth import MATERIALS, write_bonn
    from clothlab.fit.synth_objects import ObjectParams, write_object_stack

    obj = args.material not in MATERIALS
    size = args.size if args.size is not None else (128 if obj else 256)
    if not 8 <= size <= 2048:
        raise UserError(f"--size must be between 8 and 2048, got {size}")
    _check("exponent", args.exponent, 1.0, 1000.0)
    _check("peak", args.peak, 0.0, 10.0)
    _check("ambient", args.ambient, 0.0, 1.0)
    check_out_place(args.out, "--out", "dir")
    init_taichi(args.arch, codegen="quick")       # each kernel of the synthesis runs a few times (app/taichi_tuning/codegen.py)
    with atomic_dir(args.out) as d:           # DIR replaced as a whole when complete
        if obj:
            p = ObjectParams(exponent=args.exponent, peak=args.peak, shadows=not args.no_shadows,
                             ambient=args.ambient, lights=args.lights, bits=args.bits, grey=args.grey,
                             intensities=args.intensities)
            write_object_stack(d, args.material, N=size, seed=args.seed, p=p)
            main = "lights.json"
        else:
            main = write_bonn(d, args.material, N=size, seed=args.seed).name
    out = Path(args.out)
    print(f"synth {args.material} {size}x{size} seed {args.seed} -> {out / main}, {out / 'normal_gt.npy'}, "
          f"{out / 'albedo_gt.npy'}")
