"""`clothlab bench sim|fit|render|startup|window|all [--quick|--tiny] --out DIR`: speed charted against accuracy.

Writes DIR/<part>.json, DIR/<part>_*.png charts and DIR/defaults.json (the defaults rule and the
values it picks from the measurements). All ratios are measured in the same run.
"""
import importlib
import sys
import time
from pathlib import Path

from clothlab.app.commands.cli import add_arch

PARTS = ("sim", "fit", "render", "startup", "window")
ONLY = {"resolution": "sim", "loops": "fit", "look": "render"}   # parts run alone: --only NAME -> its part
# every name bench writes in DIR: PART.json, PART_*.json, PART*.png, defaults.json, summary.md
BENCH_NAMES = rf"^(({'|'.join(PARTS)})(_[^/]*)?\.(json|png)|defaults\.json|summary\.md)$"
PART_MODULES = {"sim": "clothlab.app.bench.sim.part", "fit": "clothlab.app.bench.fit.part",
                "render": "clothlab.app.bench.render.part", "startup": "clothlab.app.bench.startup.part",
                "window": "clothlab.app.bench.render.window_frame"}


def register(sub):
    p = sub.add_parser("bench", help="benchmarks: speed vs accuracy, stability maps, peers side by side",
                       description="Benchmarks of the simulator, the fit and the renderer. Writes DIR/<part>.json, "
                                   "DIR/<part>_*.png and DIR/defaults.json, each file renamed into place when "
                                   "complete (valid JSON: a value that is not finite is null), and "
                                   "DIR/.clothlab-manifest.json listing them; other files in DIR stay. Refused (one "
                                   "line, exit 2, before any work): an --out that is a file, lies under a file, "
                                   "cannot be created or is a symbolic link, and a DIR holding a file of one of "
                                   "those names that bench did not write there.")
    p.add_argument("part", choices=PARTS + ("all",), help="which part to benchmark")
    p.add_argument("--quick", action="store_true", help="reduced grid (10-16 minutes on 2 cores)")
    p.add_argument("--tiny", action="store_true",
                   help="every part on tiny inputs: the code paths end to end, figures meaningless (what CI runs)")
    p.add_argument("--only", choices=tuple(ONLY), default=None,
                   help="run just this part: resolution (bench sim: each scene's size, the rule's pick), loops "
                        "(bench fit: the fit's loop idioms against plain loops), look (bench render: what the "
                        "look beyond the thesis costs, the incremental and full-redraw frames against "
                        "RenderSettings.thesis())")
    p.add_argument("--out", default="out/bench", metavar="DIR", help="output folder (default out/bench)")
    add_arch(p)
    p.set_defaults(func=run)


def run(args):
    from clothlab.app.bench.common import Mode, log
    from clothlab.app.offscreen.atomic import check_out_place
    from clothlab.app.taichi_tuning.tiinit import init_taichi

    if args.only and args.part != ONLY[args.only]:
        from clothlab.app.errors import UserError

        raise UserError(f"--only {args.only}: a part of `clothlab bench {ONLY[args.only]}`, not of {args.part}")
    out = Path(check_out_place(args.out, "--out", "into"))   # before any work; each file is written atomically
    from clothlab.app.offscreen.out_rule import check_names, start_manifest

    check_names(out, BENCH_NAMES, "--out")     # a file of bench's names that bench did not write is refused
    out.mkdir(parents=True, exist_ok=True)
    start_manifest(out)                        # lists each file bench writes here (app/atomic.atomic_file)
    mode = Mode("tiny" if args.tiny else "quick" if args.quick else "full")
    init_taichi(args.arch)
    parts = PARTS if args.part == "all" else (args.part,)
    t0 = time.perf_counter()
    for part in parts:
        log(f"{part} ({mode.name}) -> {out}/{part}{'_' + args.only if args.only else ''}.json")
        mod = importlib.import_module(PART_MODULES[part])
        res = mod.run(mode, out, only=args.only) if args.only else mod.run(mode, out)
        for name, t in res.get("targets", {}).items():
            log(f"target {name}: {t['value']:.3g} -> {'met' if t['met'] else 'NOT met'}"
                if isinstance(t.get("value"), (int, float)) else f"target {name}: {t}")
        from clothlab.app.bench.summary import summary
        summary(out)                 # DIR/summary.md: the README's tables
    log(f"done in {time.perf_counter() - t0:.0f} s; command: clothlab {' '.join(sys.argv[1:])}")
    return 0
