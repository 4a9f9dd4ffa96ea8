"""Everything clothlab does to Taichi beyond a plain `ti.init`, in one place, applied by the command line only.

- `apply()`: the cheaper Python front end (frontend.py, checked against the shape of the Taichi it was written
  for: shape.py) and, from then on, the lean or quick LLVM code generation that `init_taichi` sets up before
  `ti.init` on the CPU (codegen.py) and Taichi's CFG optimization left off. `clothlab` (app/commands/cli.py)
  calls it first thing; importing `clothlab.sim`, `clothlab.render` or `clothlab.fit` never does, so a notebook's
  own kernels run on stock Taichi.
- `init_taichi(arch)` (tiinit.py): the app's one `ti.init`.
- `CLOTHLAB_TUNING=off`: `apply()` does nothing; the command runs on stock Taichi (same results, slower start).
- startup_profile.py: where a command's start-up time goes (`clothlab bench startup`).
"""
import os

_state = {"applied": False}


def enabled() -> bool:
    """False when CLOTHLAB_TUNING=off asks for stock Taichi."""
    return os.environ.get("CLOTHLAB_TUNING", "on").strip().lower() != "off"


def apply() -> bool:
    """Tune Taichi for this process (the CLI's; idempotent). True if the tuning is in place."""
    if not enabled():
        return False
    from .frontend import install

    install()
    _state["applied"] = True
    return True


def applied() -> bool:
    """Whether `apply()` tuned this process (init_taichi then sets the code-generation level)."""
    return _state["applied"]
