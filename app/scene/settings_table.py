"""The sandbox's adjustable values: one table shared by the panel, the input scripts and the controller.

Every value the GGUI panel can change is a row here, so a script `{"set": {...}}` accepts
exactly what the panel offers and both are validated the same way (the error names the field).
"""
import math
from dataclasses import dataclass

from clothlab.app.errors import UserError

SOLVERS = ("gauss-seidel", "jacobi", "xpbd", "explicit")
PIN_PRESETS = ("scene", "none", "top-corners", "top-edge", "corners")
LIGHTS = ("sun", "point", "spot", "all")


@dataclass(frozen=True)
class Setting:
    name: str
    kind: str              # "bool" | "int" | "float" | "choice" | "str" | "vec3"
    help: str
    choices: tuple = ()
    lo: float = None
    hi: float = None


SETTINGS = {s.name: s for s in [
    Setting("paused", "bool", "pause the simulation (rendering goes on)"),
    Setting("solver", "choice", "constraint solver", choices=SOLVERS),
    Setting("iterations", "int", "relaxation iterations per step (eq. 3.4)", lo=1, hi=64),
    Setting("substeps", "int", "substeps per fixed step (XPBD-style)", lo=1, hi=64),
    Setting("bend_distance", "choice", "bend-link grid distance k (fig. 3.8)", choices=(2, 4, 6)),
    Setting("extra_ring", "bool", "the extra ring of 4 bend links (fig. 3.8 right)"),
    Setting("pins", "choice", "which particles are pinned", choices=PIN_PRESETS),
    Setting("material", "str", "'plain' or a fitted material folder (clothlab fit --out DIR)"),
    Setting("normal_map", "bool", "tangent-space normal mapping (eq. 2.11-2.13)"),
    Setting("shadows", "bool", "shadow mapping (fig. 2.12)"),
    Setting("pcf", "choice", "PCF kernel taps: 1, 3x3 = 9, Poisson 16", choices=(1, 9, 16)),
    Setting("holes", "bool", "hole mask (fig. 2.14)"),
    Setting("tearing", "bool", "dynamic tearing of over-stretched links"),
    Setting("self_collision", "bool", "particle-particle self-collision"),
    Setting("tethers", "bool", "long-range attachments: free particles stay within rest distance of the pins/grab"),
    Setting("export_format", "choice", "mesh format of the export key / button", choices=("obj", "ply", "npz")),
    Setting("light", "choice", "light set", choices=LIGHTS),
    Setting("antialias", "choice", "coverage samples at edges (render/antialias.py) or off", choices=("edges", "off")),
    Setting("translucency", "float", "fraction of the diffuse light the cloth passes to its other side (eq. 2.10b)",
            lo=0.0, hi=1.0),
    Setting("ambient_model", "choice", "ambient light: sky-and-ground hemisphere (eq. 2.10a) or the thesis's constant",
            choices=("hemisphere", "constant")),
    Setting("thesis_look", "bool", "the thesis's model, eq. 2.10 exactly: constant ambient, opaque cloth, no "
            "anti-aliasing (false: the defaults' look)"),
    Setting("day_speed", "float", "day-night cycle speed in hours per simulated second", lo=0.0, hi=24.0),
    Setting("time_of_day", "float", "hour of the day-night cycle", lo=0.0, hi=24.0),
    Setting("wind_strength", "float", "wind strength s (eq. 3.5)", lo=0.0, hi=100.0),
    Setting("wind_direction", "vec3", "wind direction r (eq. 3.5), any non-zero vector"),
]}


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_wind_direction(v, where):
    """The wind direction's one rule (scene [wind] direction, scripts, the panel): app.scene.config.check_vec."""
    from clothlab.app.scene.config import check_vec

    return check_vec(v, where, 3, nonzero=True)


def check_setting(name, value, where):
    """Validate one `set` entry; `where` names the field, e.g. "script a.json: events[3].set"."""
    s = SETTINGS.get(name)
    if s is None:
        raise UserError(f"{where}: unknown setting {name!r} (allowed: {', '.join(SETTINGS)})")
    field = f"{where}.{name}"
    if s.kind == "bool":
        if not isinstance(value, bool):
            raise UserError(f"{field} must be true or false, got {value!r}")
        return value
    if s.kind == "choice":
        if value not in s.choices or isinstance(value, bool):
            raise UserError(f"{field} must be one of {', '.join(map(str, s.choices))}, got {value!r}")
        return value
    if s.kind in ("int", "float"):
        if not _is_num(value) or (s.kind == "int" and not isinstance(value, int)):
            raise UserError(f"{field} must be {'an integer' if s.kind == 'int' else 'a number'}, got {value!r}")
        if (s.lo is not None and value < s.lo) or (s.hi is not None and value > s.hi):
            raise UserError(f"{field} must be in {s.lo:g}..{s.hi:g}, got {value!r}")
        return int(value) if s.kind == "int" else float(value)
    if s.kind == "vec3":
        return check_wind_direction(value, field)
    if s.kind == "str":
        if not isinstance(value, str) or not value:
            raise UserError(f"{field} must be a non-empty string, got {value!r}")
        if name == "material" and value != "plain":
            from pathlib import Path

            if not (Path(value) / "normal.png").is_file():
                raise UserError(f"{field}: {value} is not a fitted material folder (no normal.png; "
                                "make one with `clothlab fit STACK --out DIR`, or use \"plain\")")
        return value
    raise AssertionError(s.kind)
