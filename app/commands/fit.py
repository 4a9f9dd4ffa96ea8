"""`clothlab fit STACK --out DIR`: normal, ambient and specular maps from a BTF / photometric stack."""
from pathlib import Path

import numpy as np

from clothlab.app.errors import UserError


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


GT_MAX_TEXELS = 8192 * 8192       # as an image of the stack (fit/safe_io.py)


def _ground_truth(name):
    """--gt: a ground-truth normal map (H, W, 3): a .npy array (its header read before its data), a DiLiGenT
    Normal_gt.mat or an RGB .png; zero-length normals (outside the object) are left out of the error."""
    from clothlab.fit.diligent_reader import load_normals
    from clothlab.fit.errors import FitError

    gp = Path(name)
    if gp.suffix.lower() in (".mat", ".png"):
        try:
            gt = load_normals(gp)
        except FitError as e:
            raise UserError(f"--gt {e}") from None
    else:
        gt = _npy_ground_truth(gp)
    with np.errstate(all="ignore"):
        bad = gt.ndim != 3 or gt.shape[-1] != 3 or not np.all(np.isfinite(gt)) or \
            not np.any(np.linalg.norm(gt.astype(np.float64), axis=-1) > 1e-6)
    if bad:
        raise UserError(f"--gt {gp}: needs finite normals of shape (H, W, 3), not all zero (zero-length ones, "
                        f"e.g. outside the object, are left out), got {gt.dtype} {gt.shape}")
    return gt


def _npy_ground_truth(gp):
    try:
        with open(gp, "rb") as f:
            fmt = np.lib.format
            version = fmt.read_magic(f)
            read_header = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}.get(version)
            if read_header is None:
                raise ValueError(f".npy format version {version[0]}.{version[1]} (clothlab reads 1.0 and 2.0)")
            shape, _, dtype = read_header(f)
    except (OSError, ValueError, EOFError, SyntaxError, TypeError) as e:
        raise UserError(f"--gt {gp}: not a .npy array file ({' '.join(str(e).split()) or type(e).__name__}); "
                        "give the normal_gt.npy of `clothlab synth`, a Normal_gt.mat or a normal .png") from None
    if len(shape) != 3 or shape[-1] != 3 or not (np.issubdtype(dtype, np.floating) or np.issubdtype(dtype, np.integer)) \
            or shape[0] * shape[1] > GT_MAX_TEXELS or 0 in shape:
        raise UserError(f"--gt {gp}: needs real normals of shape (H, W, 3) with H x W <= {GT_MAX_TEXELS}, got "
                        f"{dtype} {shape}")
    try:
        return np.load(gp, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        raise UserError(f"--gt {gp}: cannot be read as a .npy array ({' '.join(str(e).split())})") from None


def register(sub):
    from clothlab.app.commands.cli import add_arch

    from clothlab.fit.methods import ALIASES, AMBIENT_MODES, METHODS

    p = sub.add_parser("fit", help="fit normal/ambient/specular maps to a BTF (Bonn zip/folder), a DiLiGenT folder "
                                   "or a lights.json stack",
                       description="Refused with one line on stderr and exit code 2, nothing written: unreadable, "
                                   "corrupt or inconsistent input, an --out that cannot be written, a Bonn view that "
                                   "lacks light directions (unless --allow-partial), and a stack where most object "
                                   "texels have too few usable samples (saturated or black samples never enter the "
                                   "fit). Refused too: an --out that is a symbolic link, is, holds or lies inside "
                                   "STACK, --gt or --mask, or is a folder holding anything clothlab did not write "
                                   "there (the folder rule). Background (--mask, a DiLiGenT mask.png, else texels "
                                   "dark in every image) is no data: background.png, alpha 0 in normal.png. Written "
                                   "atomically into --out: normal/ambient/diffuse/albedo/specular maps, "
                                   "unusable.png, confidence.png, report.json, report.md, figures and "
                                   ".clothlab-manifest.json (what clothlab wrote). DIR is replaced as a whole when "
                                   "complete; a killed run's hidden .DIR.clothlab-tmp-PID-* beside DIR is removed "
                                   "by the next run; permissions follow the umask.")
    p.add_argument("stack", help="UBO_<MAT>256.zip, an unpacked Bonn folder, a DiLiGenT folder (filenames.txt, "
                                 "light_directions.txt, ...) or a folder with lights.json")
    p.add_argument("--out", required=True,
                   help="output folder (written atomically; replaced as a whole if it is empty or holds only what "
                        "clothlab wrote there)")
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
    p.add_argument("--gt", help="ground-truth normals (H, W, 3): .npy, .mat (MATLAB level 5) or an RGB .png "
                                "(n = 2v - 1) -> angular_error_deg in the report (a DiLiGenT folder's Normal_gt is "
                                "used without it)")
    p.add_argument("--mask", help="object mask PNG (non-zero = object, the stack's size); default: a DiLiGenT "
                                  "folder's mask.png, else the texels dark in every image are background")
    p.add_argument("--allow-partial", action="store_true",
                   help="fit a Bonn view that lacks light directions of its layout (refused without it)")
    p.add_argument("--compare", action="store_true",
                   help="also fit the other method (thesis, or robust for --method thesis) on the same stack: a "
                        "side-by-side table in report.json (\"methods\") and report.md; without it only the chosen "
                        "method's kernels are built")
    p.add_argument("--no-figures", action="store_true", help="skip the matplotlib figures")
    add_arch(p)
    p.set_defaults(func=run)


def run(args):
    from clothlab.app.taichi_tuning.tiinit import init_taichi
    from clothlab.fit.loader import load_stack
    from clothlab.fit.pipeline import FitParams, fit_stack
    from clothlab.app.offscreen.atomic import atomic_dir, check_out_place
    from clothlab.fit.report import write_output
    from clothlab.fit.diligent_reader import check_normals
    from clothlab.fit.errors import FitError
    from clothlab.fit.mask import read_mask

    check_out_place(args.out, "--out", "dir", inputs=[("STACK", args.stack), ("--gt", args.gt),
                                                          ("--mask", args.mask)])
    params = FitParams(method=args.method, view=_view(args.view), exclude_rings=_rings(args.exclude_rings),
                       normal_convention=args.normal_convention, linear=args.linear, ambient=args.ambient,
                       compare=args.compare)
    gt = _ground_truth(args.gt) if args.gt else None
    if args.mask and not Path(args.mask).is_file():
        raise UserError(f"--mask {args.mask}: no such file")
    stack, t_load = load_stack(args.stack, view=params.view, linear=params.linear, allow_partial=args.allow_partial)
    if gt is not None and gt.shape != (*stack.size, 3):
        raise UserError(f"--gt {args.gt}: shape {gt.shape} does not match the stack {args.stack} "
                        f"(need ({stack.size[0]}, {stack.size[1]}, 3))")
    if gt is not None:
        gt = check_normals(gt, stack.size, f"--gt {args.gt}")
    if args.mask:
        try:
            stack.mask, stack.mask_source = read_mask(args.mask, stack.size, f"--mask {args.mask}"), str(args.mask)
        except FitError as e:
            raise UserError(str(e)) from None
    if init_taichi(args.arch, codegen="quick") == "gpu":     # each fit kernel runs a few times (codegen.py)
        from clothlab.app.taichi_tuning.backend_probe import has_f64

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
        ae = rep["angular_error_deg"]
        msg += f", angular error mean {ae['mean']:.2f} / median {ae['median']:.2f} / p99 {ae['p99']:.2f} deg"
    if rep.get("background_texels") or rep.get("undetermined_texels"):
        msg += f", {rep['background_texels']} background and {rep['undetermined_texels']} undetermined texels"
    print(msg + f" -> {args.out}")
