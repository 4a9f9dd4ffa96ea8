"""`clothlab` command line: argparse subcommands, one module per subcommand.

Each module `app/cmd_<name>.py` defines `register(subparsers)` that adds its
parser and sets `func=run`. User errors (`app.errors.UserError`, argparse
errors) become one line on stderr and exit code 2 — never a traceback. Python warnings raised while a
command runs are held back: shown when it ends, dropped when it refuses its input (the refusal is one line).
"""
import argparse
import importlib
import os
import sys
import warnings

# Taichi prints a version banner to stdout at import; keep the CLI's output to what it says.
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from clothlab.app.errors import INPUT_ERRORS, UserError

# name -> module; order is the order `clothlab --help` lists them.
COMMANDS = {
    "demo": "clothlab.app.commands.demo",          # the main job: window if a display exists, else offscreen demo
    "run": "clothlab.app.commands.run",            # interactive GGUI window
    "lesson": "clothlab.app.commands.lesson",      # guided lesson: the window step by step, or a video + handout
    "simulate": "clothlab.app.commands.simulate",  # offscreen simulation -> positions.npy + metrics.json
    "render": "clothlab.app.commands.render",      # offscreen rendering (+ input scripts, video)
    "synth": "clothlab.app.commands.synth",        # synthetic BTF materials with ground truth
    "fit": "clothlab.app.commands.fit",            # BTF / photometric-stack fitting
    "figures": "clothlab.app.commands.figures",    # the thesis's figures, regenerated
    "bench": "clothlab.app.commands.bench",        # benchmarks: speed vs accuracy, stability, peers
}


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports bad arguments as a single line and exit code 2."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        sys.exit(2)


def add_arch(p):
    from clothlab.app.taichi_tuning.tiinit import ARCHES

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


def _printable_streams():
    """A name the terminal's encoding cannot show (an ASCII-only LANG=C or PYTHONIOENCODING=ascii) is printed
    as a backslash escape, never a UnicodeEncodeError."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError):
            pass            # not a text stream that can be reconfigured (a test's capture)


def main(argv=None):
    """The `clothlab` command: 0 done, 2 refused input (one line on stderr), 130 interrupted (Ctrl-C at any
    moment, start-up and argument parsing included)."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130


def _main(argv):
    import gc

    _printable_streams()

    # Start-up makes a few million short-lived objects (Taichi's front end walks every kernel's AST): with the
    # default thresholds the collector runs thousands of times over the whole heap of taichi, numpy and
    # matplotlib (a measurable part of a one-frame render: docs/performance.md). What is loaded now is never
    # garbage: frozen out of its scans.
    gc.freeze()
    gc.set_threshold(50_000, 20, 20)
    from clothlab.app import taichi_tuning

    taichi_tuning.apply()    # the command line's Taichi tuning, before the commands' kernels are even decorated
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=argv[0] if argv and argv[0] in COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if os.environ.get("CLOTHLAB_STARTUP_PROFILE"):
        from clothlab.app.taichi_tuning import startup_profile

        startup_profile.install(os.environ["CLOTHLAB_STARTUP_PROFILE"])   # before a command imports its readers
    from clothlab.app.scene.cache_dirs import CacheNote

    with warnings.catch_warnings(record=True) as said:    # third-party warnings (numpy, PIL): held back
        warnings.simplefilter("always", CacheNote)        # (a note is never an error, whatever -W says)
        try:
            rc = args.func(args)
        except INPUT_ERRORS as e:
            _quiet_taichi()
            sys.stderr.write(f"clothlab {args.command}: error: {' '.join(str(e).split())}\n")
            return 2                                       # a refusal is its one line: the warnings are dropped
        except KeyboardInterrupt:
            sys.stderr.write("interrupted\n")
            return 130
        except BaseException:
            _show(said)
            raise
    _show(said)
    return 0 if rc is None else int(rc)


def _show(said):
    """The warnings held back while a command ran, shown as Python would have shown them; a cache's note
    (app/scene/cache_dirs.py) as one line."""
    from clothlab.app.scene.cache_dirs import CacheNote

    for w in said:
        if issubclass(w.category, CacheNote):
            sys.stderr.write(f"clothlab: {' '.join(str(w.message).split())}\n")
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno, w.file, w.line)


def _quiet_taichi():
    """After a refusal Taichi has nothing to say: its exit-time notes (the kernel cache's lock) stay off stderr."""
    if "taichi" in sys.modules:
        from clothlab.app.taichi_tuning.tiinit import is_initialised

        if is_initialised():
            import taichi as ti

            ti.set_logging_level(ti.ERROR)


if __name__ == "__main__":
    sys.exit(main())
