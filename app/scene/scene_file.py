"""Scene files: a TOML file (assets/scenes/NAME.toml or any path) -> `sim.scene.Scene`, validated.

This is the one place that reads the simulator's tables of a scene file: [cloth] [sim] [wind]
[sphere] [ground] [terrain] [[box]] [[cylinder]] [pins]. [camera], [[light]] and [render] are the
renderer's (`app/scene/scene_render.py`); `Scene.raw` keeps the whole file. Errors name the file and field.
"""
import dataclasses
from pathlib import Path

from clothlab.app.scene import config as C
from clothlab.app.errors import UserError
from clothlab.app.scene.settings_table import SETTINGS
from clothlab.sim.colliders import Box, Cylinder, Plane, Sphere, Terrain
from clothlab.sim.errors import SimError
from clothlab.sim.params import SOLVERS, SimParams, check_params
from clothlab.sim.scene import CORNERS, EDGES, ClothSpec, Scene

GRAVITY_LIMIT = 1e3
"""m/s^2 per component of [sim] gravity (about 100 g): beyond it one step's fall outruns every collider."""

TOP_LEVEL = {"name", "description", "cloth", "sim", "wind", "sphere", "ground", "terrain", "box", "cylinder", "pins",
             "camera", "light", "render"}


def _asset(path_str, folder, where, base):
    if not isinstance(path_str, str) or not path_str:
        raise UserError(f"{where}: a file name (in assets/{folder}/ or next to the scene) is wanted, got {path_str!r}")
    p = Path(path_str)
    for cand in (p, base / p, C.ASSETS / folder / p, C.ASSETS / p):
        if cand.is_file():
            return cand
    raise UserError(f"{where}: file {path_str!r} not found (looked next to the scene and in assets/{folder}/)")


def _mask(path_str, where, base):
    """[cloth] mask: an image file, decoded now (the cloth reads it again once Taichi runs)."""
    p = _asset(path_str, "masks", where, base)
    C.open_image(p, f"{where}: field 'mask'").close()
    return p


def _sim_params(tab, where):
    d = SimParams()
    fields = {f.name for f in dataclasses.fields(SimParams)} - {"wind_strength", "wind_direction"}
    C.check_keys(tab, fields, where)
    kw = {}
    for k, v in tab.items():
        if k == "solver":
            kw[k] = C.get_choice(tab, k, where, SOLVERS)
        elif k == "gravity":
            kw[k] = C.get_vec(tab, k, where, limit=GRAVITY_LIMIT)
        elif k == "rate":
            kw[k] = C.get_rate(tab, k, where)
        elif k in ("extra_ring", "self_collision", "tethers"):
            kw[k] = C.get_bool(tab, k, where)
        elif k in ("iterations", "substeps", "bend_distance", "max_catchup_steps", "serial_max_particles"):
            kw[k] = C.get_number(tab, k, where, integer=True, lo={"bend_distance": 2, "serial_max_particles": 0}.get(k, 1))
        elif k == "direct_chains":
            kw[k] = C.get_bool(tab, k, where)
        else:
            kw[k] = C.get_number(tab, k, where, lo=0.0)
    return dataclasses.replace(d, **kw)


def parse_scene(raw: dict, name: str, path: Path = None, where="command line", **overrides) -> Scene:
    """A scene file's tables (raw) -> Scene; errors name the file (or the scene's name), table and field."""
    label = f"scene {path.name if path else name}"
    base = path.parent if path else C.SCENES_DIR
    C.check_keys(raw, TOP_LEVEL, label)
    for t in ("cloth", "sim", "wind", "sphere", "ground", "terrain", "pins", "camera", "render"):
        if t in raw and not isinstance(raw[t], dict):
            raise UserError(f"{label}: [{t}] must be a table, got {raw[t]!r}")
    for t in ("box", "cylinder", "light"):
        if t in raw and (not isinstance(raw[t], list) or not all(isinstance(x, dict) for x in raw[t])):
            raise UserError(f"{label}: [[{t}]] must be an array of tables ([[{t}]] headers), got {raw[t]!r}")
    for t in ("name", "description"):
        if t in raw and not isinstance(raw[t], str):
            raise UserError(f"{label}: field {t!r} must be a string, got {raw[t]!r}")
    # [cloth]
    ct = raw.get("cloth", {})
    w = f"{label}: [cloth]"
    C.check_keys(ct, {"res", "nx", "ny", "size", "center", "plane", "jitter", "mask", "holes"}, w)
    res = C.get_number(ct, "res", w, default=32, integer=True, lo=2, hi=1024)
    cloth = ClothSpec(
        nx=C.get_number(ct, "nx", w, default=res, integer=True, lo=2, hi=1024),
        ny=C.get_number(ct, "ny", w, default=res, integer=True, lo=2, hi=1024),
        size=C.get_vec(ct, "size", w, n=2, default=(1.6, 1.6)),
        center=C.get_vec(ct, "center", w, default=(0.0, 1.2, 0.0)),  # m, components within +-VEC_LIMIT
        plane=C.get_choice(ct, "plane", w, ("xz", "xy"), default="xz"),
        jitter=C.get_number(ct, "jitter", w, default=0.0, lo=0.0, hi=1.0),
        mask=_mask(ct["mask"], w, base) if "mask" in ct else None,
        holes=C.get_bool(ct, "holes", w, default=True),
    )
    if min(cloth.size) <= 0:
        raise UserError(f"{w}: field 'size' must be two positive lengths in metres, got {list(cloth.size)}")
    # [sim] and [wind]
    params = _sim_params(raw.get("sim", {}), f"{label}: [sim]")
    check_params(params, f"{label}: [sim]")
    wt = raw.get("wind", {})
    w = f"{label}: [wind]"
    C.check_keys(wt, {"strength", "direction"}, w)
    ws = SETTINGS["wind_strength"]          # one rule for the wind, here, in scripts and in the panel
    params.wind_strength = C.get_number(wt, "strength", w, default=0.0, lo=ws.lo, hi=ws.hi)
    params.wind_direction = C.get_vec(wt, "direction", w, default=params.wind_direction, nonzero=True)
    # colliders
    colliders = []
    if "ground" in raw:
        w = f"{label}: [ground]"
        C.check_keys(raw["ground"], {"y"}, w)
        colliders.append(Plane(C.get_number(raw["ground"], "y", w, default=0.0, lo=-C.VEC_LIMIT, hi=C.VEC_LIMIT)))
    if "sphere" in raw:
        w = f"{label}: [sphere]"
        C.check_keys(raw["sphere"], {"center", "radius"}, w)
        colliders.append(Sphere(C.get_vec(raw["sphere"], "center", w),
                                C.get_number(raw["sphere"], "radius", w, lo=0.0, lo_open=True, hi=C.VEC_LIMIT)))
    if "terrain" in raw:
        t = raw["terrain"]
        w = f"{label}: [terrain]"
        C.check_keys(t, {"heightmap", "origin", "size"}, w)
        if "heightmap" not in t:
            raise UserError(f"{w}: field 'heightmap' is required (a PNG in assets/heightmaps/)")
        hp = _asset(t["heightmap"], "heightmaps", w, base)
        C.open_image(hp, f"{w}: field 'heightmap'").close()      # its declared size, before the library decodes it
        size = C.get_vec(t, "size", w, default=(4.0, 0.5, 4.0))
        if min(size) <= 0:
            raise UserError(f"{w}: field 'size' must be three positive lengths, got {list(size)}")
        from PIL import Image

        try:
            colliders.append(Terrain.from_png(hp, C.get_vec(t, "origin", w, default=(-2.0, 0.0, -2.0)), size))
        except (OSError, ValueError, Image.DecompressionBombError) as e:   # not an image, too large, bad texels
            if isinstance(e, SimError):
                raise SimError(f"{w}: {e}") from None
            raise UserError(f"{w}: cannot read height map {hp} ({e})") from None
    for kind, cls, keys in (("box", Box, ("lo", "hi")), ("cylinder", Cylinder, ("center", "radius", "height"))):
        items = raw.get(kind, [])
        if not isinstance(items, list):
            raise UserError(f"{label}: [[{kind}]] must be an array of tables")
        for n, tab in enumerate(items):
            w = f"{label}: [[{kind}]] #{n + 1}"
            C.check_keys(tab, set(keys), w)
            if kind == "box":
                lo, hi = C.get_vec(tab, "lo", w), C.get_vec(tab, "hi", w)
                if any(a >= b for a, b in zip(lo, hi)):
                    raise UserError(f"{w}: field 'hi' must exceed 'lo' on every axis, got lo={list(lo)} hi={list(hi)}")
                colliders.append(Box(lo, hi))
            else:
                colliders.append(Cylinder(C.get_vec(tab, "center", w),
                                          C.get_number(tab, "radius", w, lo=0.0, lo_open=True, hi=C.VEC_LIMIT),
                                          C.get_number(tab, "height", w, lo=0.0, lo_open=True, hi=C.VEC_LIMIT)))
    # [pins]
    pt = raw.get("pins", {})
    w = f"{label}: [pins]"
    C.check_keys(pt, {"corners", "edges", "ids", "corner_size"}, w)
    pins = {}
    for key, choices in (("corners", CORNERS), ("edges", EDGES)):
        vals = pt.get(key, [])
        if not isinstance(vals, list) or any(v not in choices for v in vals):
            raise UserError(f"{w}: field {key!r} must be a list drawn from {', '.join(choices)}, got {vals!r}")
        pins[key] = list(vals)
    ids = pt.get("ids", [])
    if not isinstance(ids, list) or any(isinstance(i, bool) or not isinstance(i, int) or i < 0 for i in ids):
        raise UserError(f"{w}: field 'ids' must be a list of particle ids (i*ny + j), got {ids!r}")
    pins["ids"] = ids
    pins["corner_size"] = C.get_number(pt, "corner_size", w, default=1, lo=1, hi=64, integer=True)
    scene = Scene(name=str(raw.get("name", name)), path=path, cloth=cloth, params=params,
                  colliders=colliders, pins=pins, raw=raw)
    return apply_overrides(scene, **overrides, where=where, scene_where=f"{label}: [sim]")


def apply_overrides(scene: Scene, res=None, seed=None, where="command line", scene_where=None, **changes) -> Scene:
    """--res / --seed / SimParams fields (--solver, --iterations, --substeps, --rate ...) on top of a scene.
    Errors name `where` for an override (the command line's flags, or a Python caller's keyword arguments),
    else the scene's file (`scene_where`, e.g. "scene a.toml: [sim]")."""
    flag = (lambda k: f"--{k}") if where == "command line" else (lambda k: f"{k}=")
    changes = {k: v for k, v in changes.items() if v is not None}
    if "rate" in changes:
        changes["rate"] = C.check_rate(changes["rate"], f"{where}: {flag('rate')}")
    if res is not None:
        if not (isinstance(res, int) and not isinstance(res, bool) and 2 <= res <= 1024):
            raise UserError(f"{where}: {flag('res')} must be an integer in 2..1024, got {res!r}")
        scene.cloth = dataclasses.replace(scene.cloth, nx=res, ny=res)
    if seed is not None:
        scene.seed = C.check_seed(seed, f"{where}: --seed")
    if changes:
        scene.params = C.replace_checked(scene.params, where, **changes)
    p = getattr(scene, "path", None)
    label = f"scene {Path(p).name if p else scene.name}"
    if scene_where is None:
        scene_where = f"{label}: [sim]"
    check_params(scene.params, where if changes else scene_where)
    with_res = f" (with --res {res})" if res is not None else ""
    scene.cloth.check(f"{label}: [cloth]{with_res}")
    scene.check_pins(f"{label}: [pins]{with_res}")
    return scene


def load_scene(scene, *, where="load_scene", **overrides) -> Scene:
    """Read a scene into a `clothlab.sim.scene.Scene` (what `clothlab.sim.world.World` takes).

    scene: the name of a bundled scene (drape, hang, wind, terrain, tear, box, cylinder: assets/scenes/NAME.toml), a path to
    a TOML file, or a dict holding the same tables (what `tomllib.load` returns; it is not modified).
    overrides: `res` (particles per side, 2..1024), `seed`, and any `clothlab.sim.params.SimParams` field
    (solver, iterations, substeps, rate, ...). `where` names the overrides in error messages.
    Returns the Scene; its `raw` keeps every table, so the renderer's [render], [camera] and [[light]] are read
    from it too. Refuses (`clothlab.app.errors.UserError`, a ValueError whose one line names the file or
    "scene dict", the table and the field): unknown scenes, tables or fields, and bad values.
    """
    if isinstance(scene, dict):
        import copy

        name = scene.get("name", "dict")
        return parse_scene(copy.deepcopy(scene), name if isinstance(name, str) else "dict", None, where=where,
                           **overrides)
    if not isinstance(scene, (str, Path)):
        raise UserError(f"load_scene: a scene name, a path to a .toml file or a dict of its tables, "
                        f"got {type(scene).__name__}")
    path = C.scene_path(scene)
    raw = C.read_toml(path)
    return parse_scene(raw, path.stem, path, where=where, **overrides)
