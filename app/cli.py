"""`clothlab` command line: argparse subcommands, one module per subcommand.

Each module `app/cmd_<name>.py` defines `register(subparsers)` that adds its
parser and sets `func=run`. User errors (`app.errors.UserError`, argparse
errors) become one line on stderr and exit code 2 — never a traceback.
"""
import argparse
import importlib
import os
import sys

# Taichi prints a version banner to stdout at import; keep the CLI's output to what it says.
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from app.errors import INPUT_ERRORS, UserError

# name -> module; order is the order `clothlab --help` lists them.
COMMANDS = {
    "demo": "app.cmd_demo",          # the main job: window if a display exists, else offscreen demo
    "run": "app.cmd_run",            # interactive GGUI window
    "simulate": "app.cmd_simulate",  # offscreen simulation -> positions.npy + metrics.json
    "render": "app.cmd_render",      # offscreen rendering (+ input scripts, video)
    "synth": "app.cmd_synth",        # synthetic BTF materials with ground truth
    "fit": "app.cmd_fit",            # BTF / photometric-stack fitting
    "figures": "app.cmd_figures",    # the thesis's figures, regenerated
    "bench": "app.cmd_bench",        # benchmarks: speed vs accuracy, stability, peers
}


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports bad arguments as a single line and exit code 2."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        sys.exit(2)


def add_arch(p):
    from app.tiinit import ARCHES

    p.add_argument("--arch", choices=list(ARCHES), default="cpu",
                   help="Taichi backend: cpu, gpu (Taichi's pick of the GPU backends this machine has), or one "
                        "backend by name (default: cpu)")


def build_parser(only=None):
    """The whole command line, or with `only` = a command's name just that command's parser (what a run of
    that command needs: the other commands' modules, and what they import, stay unloaded)."""
    parser = OneLineParser(
        prog="clothlab",
        description="clothlab: interactive Verlet cloth sandbox on Taichi "
                    "(Jakobsen constraints, per-pixel lighting, normal & shadow maps, BTF fitting).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name, modname in COMMANDS.items():
        if only is not None and name != only:
            continue
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name != modname:
                raise
            continue  # subcommand not built yet
        mod.register(sub)
    return parser


def main(argv=None):
    import gc

    # Start-up makes a few million short-lived objects (Taichi's front end walks every kernel's AST): with the
    # default thresholds the collector runs thousands of times over the whole heap of taichi, numpy and
    # matplotlib (~60 ms of a one-frame render). What is loaded now is never garbage: frozen out of its scans.
    gc.freeze()
    gc.set_threshold(50_000, 20, 20)
    from app.ti_frontend import install

    install()        # a cheaper Taichi front end, before the commands' kernels are even decorated
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=argv[0] if argv and argv[0] in COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if os.environ.get("CLOTHLAB_STARTUP_PROFILE"):
        from app import startup_profile

        startup_profile.install(os.environ["CLOTHLAB_STARTUP_PROFILE"])   # before a command imports its readers
    try:
        rc = args.func(args)
    except INPUT_ERRORS as e:
        sys.stderr.write(f"clothlab {args.command}: error: {e}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    return 0 if rc is None else int(rc)


if __name__ == "__main__":
    sys.exit(main())
