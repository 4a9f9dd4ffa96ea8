"""`clothlab fit STACK --out DIR`: normal, ambient and specular maps from a BTF / photometric stack (issue 3)."""
from pathlib import Path

import numpy as np

from app.errors import UserError


def _view(s):
    try:
        t, p = (int(x) for x in s.split(","))
        return t, p
    except ValueError:
        raise UserError(f"--view must be THETA,PHI in whole degrees (e.g. 0,0), got {s!r}") from None


def _rings(vals):
    out = []
    for v in vals or []:
        for part in str(v).split(","):
            if part.strip():
                try:
                    out.append(int(part))
                except ValueError:
                    raise UserError(f"--exclude-rings: {part!r} is not a whole theta in degrees (e.g. 60,75)") from None
    return tuple(sorted(set(out)))


def register(sub):
    from app.cli import add_arch

    from fit.methods import ALIASES, AMBIENT_MODES, METHODS

    p = sub.add_parser("fit", help="fit normal/ambient/specular maps to a BTF (Bonn zip/folder) or lights.json stack",
                       description="Refused with one line on stderr and exit code 2, nothing written: unreadable, "
                                   "corrupt or inconsistent input, an --out that cannot be written, and a stack where "
                                   "most texels have too few usable samples (saturated or black samples never enter "
                                   "the fit). Written atomically into --out: normal/ambient/diffuse/albedo/specular "
                                   "maps, unusable.png, report.json, report.md, figures. DIR is replaced as a whole when "
                                   "complete; a killed run's hidden .DIR.clothlab-tmp-PID-* beside DIR is removed by "
                                   "the next run; permissions follow the umask.")
    p.add_argument("stack", help="UBO_<MAT>256.zip, an unpacked Bonn folder, or a folder with lights.json")
    p.add_argument("--out", required=True, help="output folder (written atomically)")
    p.add_argument("--method", choices=list(METHODS) + list(ALIASES), default="thesis",
                   help="thesis: least squares (eq. 4.21-4.27); trimmed: drop each texel's darkest and brightest 30%% "
                        "of samples, least squares on the rest; trimmed-irls (= robust): that, then IRLS with "
                        "max() restored; ls-irls: IRLS from the thesis start (fails on glossy, shadowed surfaces)")
    p.add_argument("--ambient", choices=list(AMBIENT_MODES), default="auto",
                   help="robust methods: fit the ambient term, hold it at 0, or auto (held at 0 when at least 5 %% "
                        "of the texels have black samples, i.e. shadows are black: no ambient light; the check "
                        "is recorded in report.json)")
    p.add_argument("--view", default="0,0", help="camera view THETA,PHI of the Bonn data (default 0,0)")
    p.add_argument("--exclude-rings", nargs="*", default=[], metavar="THETA",
                   help="light rings left out of the fit, e.g. 60,75")
    p.add_argument("--normal-convention", choices=["opengl", "directx"], default="opengl",
                   help="green channel of normal.png: +y up (opengl, default) or down (directx)")
    p.add_argument("--linear", action="store_true", help="convert sRGB input to linear before fitting")
    p.add_argument("--gt", help="ground-truth normals (H, W, 3) .npy -> angular_error_deg in the report")
    p.add_argument("--compare", action="store_true",
                   help="also fit the other method (thesis, or robust for --method thesis) on the same stack: a "
                        "side-by-side table in report.json (\"methods\") and report.md; without it only the chosen "
                        "method's kernels are built")
    p.add_argument("--no-figures", action="store_true", help="skip the matplotlib figures")
    add_arch(p)
    p.set_defaults(func=run)


def run(args):
    from app.tiinit import init_taichi
    from fit.loader import load_stack
    from fit.pipeline import FitParams, fit_stack
    from app.atomic import atomic_dir, check_out_place
    from fit.report import write_output

    check_out_place(args.out, "--out", "dir")
    params = FitParams(method=args.method, view=_view(args.view), exclude_rings=_rings(args.exclude_rings),
                       normal_convention=args.normal_convention, linear=args.linear, ambient=args.ambient,
                       compare=args.compare)
    gt = None
    if args.gt:
        gp = Path(args.gt)
        try:
            gt = np.load(gp)
        except (OSError, ValueError) as e:
            raise UserError(f"--gt {gp}: cannot be read as a .npy array ({e})") from None
        if gt.ndim != 3 or gt.shape[-1] != 3 or not np.issubdtype(gt.dtype, np.number) or \
                not np.all(np.isfinite(gt)) or np.any(np.linalg.norm(gt, axis=-1) < 1e-6):
            raise UserError(f"--gt {gp}: needs finite non-zero normals of shape (H, W, 3), got {gt.dtype} {gt.shape}")
    stack, t_load = load_stack(args.stack, view=params.view, linear=params.linear)
    if gt is not None and gt.shape != (*stack.size, 3):
        raise UserError(f"--gt {args.gt}: shape {gt.shape} does not match the stack {args.stack} "
                        f"(need ({stack.size[0]}, {stack.size[1]}, 3))")
    if init_taichi(args.arch, codegen="quick") == "gpu":     # each fit kernel runs a few times (app/codegen.py)
        from app.backend_probe import has_f64

        if not has_f64():
            raise UserError(f"--arch {args.arch}: this backend has no float64, which the fit's sums need; "
                            "try --arch cpu")
    res = fit_stack(stack, params, gt=gt, load_seconds=t_load)
    with atomic_dir(args.out) as d:           # DIR replaced as a whole when complete
        write_output(res, d, params.normal_convention, figures=not args.no_figures)
    rep = res.report
    msg = (f"fit {rep['method']}: {rep['samples']} samples {rep['size'][0]}x{rep['size'][1]}, deviation "
           f"{rep['total_deviation_pct']['none']:.4f}% / {rep['total_deviation_pct']['thesis']:.4f}% (n={rep['exponent']['thesis']}) / "
           f"{rep['total_deviation_pct']['improved']:.4f}% (n={rep['exponent']['improved']})")
    if "angular_error_deg" in rep:
        msg += f", angular error mean {rep['angular_error_deg']['mean']:.2f} deg"
    print(msg + f" -> {args.out}")
