"""`clothlab figures --out DIR [--quick]`: the thesis's figures regenerated from the running code."""
from clothlab.app.commands.cli import add_arch


def register(sub):
    p = sub.add_parser("figures", help="regenerate the thesis's figures (DIR/index.md with captions)",
                       description="Regenerate the thesis's figures 2.3, 2.7, 2.9, 2.12, 2.14, 3.6, 3.7, 3.8, 4.7, "
                                   "4.9-4.17, 4.11 and tables 4.1-4.3 from the running simulator, renderer and fit, "
                                   "and 3.A-3.C (solvers against passes, 1/4/16 iterations, explicit Euler against "
                                   "Verlet stability); each has a caption naming what it shows and which equation. "
                                   "DIR/index.md shows them side by side, DIR/figures.json holds the numbers behind "
                                   "the charts and tables. The synthetic materials are fitted on first use and cached "
                                   "($CLOTHLAB_CACHE, default ~/.cache/clothlab). Refused (one line, exit 2, before "
                                   "any work): an --out that is a file, lies under a file, cannot be created, is a "
                                   "symbolic link, is, holds or lies inside the material cache, or holds anything "
                                   "clothlab did not write there (the folder rule). Written: every figure, "
                                   "DIR/index.md, DIR/figures.json and DIR/.clothlab-manifest.json; DIR is replaced as a whole when "
                                   "every figure is done; a killed run's hidden "
                                   "temporary beside DIR is removed by the next run.")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (replaced as a whole when complete, if it is empty or holds only what "
                        "clothlab wrote there)")
    p.add_argument("--quick", action="store_true", help="small sizes (CI): 256x160 renders, 24x24 cloth, small fits")
    add_arch(p)
    p.set_defaults(func=run)


def run(args):
    import time

    from clothlab.app.offscreen.atomic import check_out_place
    from clothlab.app.figures import make_figures
    from clothlab.app.taichi_tuning.tiinit import init_taichi

    from clothlab.app.offscreen.out_rule import cache_input

    check_out_place(args.out, "--out", "dir", inputs=cache_input())      # before any work

    init_taichi(args.arch)
    t0 = time.time()
    index, figs = make_figures(args.out, quick=args.quick)
    n = sum(len([p for _, p in f.panels if p]) for f in figs)
    print(f"clothlab figures: {len(figs)} figures ({n} images) in {time.time() - t0:.0f} s -> {index}")
    return 0
