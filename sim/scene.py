"""Scenes: TOML files in assets/scenes/NAME.toml -> validated dataclasses (errors name the file and field).

Tables read here: [cloth] [sim] [wind] [sphere] [ground] [terrain] [[box]] [[cylinder]] [pins].
[camera], [[light]], [render] belong to the renderer and are accepted untouched; Scene.raw keeps it all.
"""
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app import config as C
from app.errors import UserError
from sim.colliders import Box, Cylinder, Plane, Sphere, Terrain
from sim.params import SOLVERS, SimParams, check_params

TOP_LEVEL = {"name", "description", "cloth", "sim", "wind", "sphere", "ground", "terrain", "box", "cylinder", "pins",
             "camera", "light", "render"}
CORNERS = ("bottom-left", "bottom-right", "top-left", "top-right")
EDGES = ("bottom", "top", "left", "right")


@dataclass
class ClothSpec:
    nx: int = 32
    ny: int = 32
    size: tuple = (1.6, 1.6)       # metres along u and v
    center: tuple = (0.0, 1.2, 0.0)
    plane: str = "xz"              # "xz": lying flat, u -> +x, v -> -z (normal up); "xy": hanging, u -> +x, v -> +y
    jitter: float = 0.0            # m of seeded random offset along the normal (breaks the symmetry of a drape)
    mask: Path = None              # hole mask PNG (white = cloth, black = hole)
    holes: bool = True             # holes of the mask in effect

    def rest_positions(self):
        """(nx, ny, 3) rest shape: a regular grid (SPEC §1 'Model')."""
        u = np.linspace(-0.5, 0.5, self.nx) if self.nx > 1 else np.zeros(1)
        v = np.linspace(-0.5, 0.5, self.ny) if self.ny > 1 else np.zeros(1)
        U, V = np.meshgrid(u * self.size[0], v * self.size[1], indexing="ij")
        x = np.zeros((self.nx, self.ny, 3))
        c = np.asarray(self.center, float)
        if self.plane == "xz":
            x[..., 0], x[..., 1], x[..., 2] = c[0] + U, c[1], c[2] - V
        else:
            x[..., 0], x[..., 1], x[..., 2] = c[0] + U, c[1] + V, c[2]
        return x.astype(np.float32)

    def normal(self):
        return np.array([0, 1, 0] if self.plane == "xz" else [0, 0, 1], np.float32)


@dataclass
class Scene:
    name: str
    path: Path = None
    cloth: ClothSpec = field(default_factory=ClothSpec)
    params: SimParams = field(default_factory=SimParams)
    colliders: list = field(default_factory=list)
    pins: dict = field(default_factory=dict)     # {"corners": [...], "edges": [...], "ids": [...]}
    seed: int = 0
    raw: dict = field(default_factory=dict)

    def pin_ids(self):
        nx, ny = self.cloth.nx, self.cloth.ny
        ids = set(int(i) for i in self.pins.get("ids", []))
        corner = {"bottom-left": (0, 0), "bottom-right": (nx - 1, 0), "top-left": (0, ny - 1), "top-right": (nx - 1, ny - 1)}
        # A corner pin holds a k x k patch (corner_size k, default 1): a clip rather than a single particle.
        # Why: the whole cloth's weight hanging on the 3 links of one particle is a stress singularity that
        # a few relaxation passes cannot resolve (links next to a one-particle pin stretch by 100 %+ at 64^2).
        k = int(self.pins.get("corner_size", 1))
        for name in self.pins.get("corners", []):
            ci, cj = corner[name]
            si = 1 if ci == 0 else -1
            sj = 1 if cj == 0 else -1
            for a in range(min(k, nx)):
                for b in range(min(k, ny)):
                    ids.add((ci + si * a) * ny + (cj + sj * b))
        for e in self.pins.get("edges", []):
            if e in ("bottom", "top"):
                j = 0 if e == "bottom" else ny - 1
                ids.update(i * ny + j for i in range(nx))
            else:
                i = 0 if e == "left" else nx - 1
                ids.update(i * ny + j for j in range(ny))
        return sorted(i for i in ids if 0 <= i < nx * ny)

    def initial_positions(self):
        x = self.cloth.rest_positions()
        if self.cloth.jitter > 0:
            rng = np.random.default_rng(self.seed)
            x = x + rng.uniform(-1, 1, x.shape[:2])[..., None] * self.cloth.jitter * self.cloth.normal()
        return x.astype(np.float32)


def _asset(path_str, folder, where, base):
    p = Path(path_str)
    for cand in (p, base / p, C.ASSETS / folder / p, C.ASSETS / p):
        if cand.is_file():
            return cand
    raise UserError(f"{where}: file {path_str!r} not found (looked next to the scene and in assets/{folder}/)")


def _sim_params(tab, where):
    d = SimParams()
    fields = {f.name for f in dataclasses.fields(SimParams)} - {"wind_strength", "wind_direction"}
    C.check_keys(tab, fields, where)
    kw = {}
    for k, v in tab.items():
        if k == "solver":
            kw[k] = C.get_choice(tab, k, where, SOLVERS)
        elif k == "gravity":
            kw[k] = C.get_vec(tab, k, where)
        elif k in ("extra_ring", "self_collision"):
            kw[k] = C.get_bool(tab, k, where)
        elif k in ("iterations", "substeps", "bend_distance", "max_catchup_steps", "serial_max_particles"):
            kw[k] = C.get_number(tab, k, where, integer=True, lo={"bend_distance": 2, "serial_max_particles": 0}.get(k, 1))
        elif k == "direct_chains":
            kw[k] = C.get_bool(tab, k, where)
        else:
            kw[k] = C.get_number(tab, k, where, lo=0.0 if k != "rate" else 1.0)
    return dataclasses.replace(d, **kw)


def parse_scene(raw: dict, name: str, path: Path = None, **overrides) -> Scene:
    label = f"scene {path.name if path else name}"
    base = path.parent if path else C.SCENES_DIR
    C.check_keys(raw, TOP_LEVEL, label)
    for t in ("cloth", "sim", "wind", "sphere", "ground", "terrain", "pins"):
        if t in raw and not isinstance(raw[t], dict):
            raise UserError(f"{label}: [{t}] must be a table")
    # [cloth]
    ct = raw.get("cloth", {})
    w = f"{label}: [cloth]"
    C.check_keys(ct, {"res", "nx", "ny", "size", "center", "plane", "jitter", "mask", "holes"}, w)
    res = C.get_number(ct, "res", w, default=32, integer=True, lo=2, hi=1024)
    cloth = ClothSpec(
        nx=C.get_number(ct, "nx", w, default=res, integer=True, lo=2, hi=1024),
        ny=C.get_number(ct, "ny", w, default=res, integer=True, lo=2, hi=1024),
        size=C.get_vec(ct, "size", w, n=2, default=(1.6, 1.6)),
        center=C.get_vec(ct, "center", w, default=(0.0, 1.2, 0.0)),
        plane=C.get_choice(ct, "plane", w, ("xz", "xy"), default="xz"),
        jitter=C.get_number(ct, "jitter", w, default=0.0, lo=0.0, hi=1.0),
        mask=_asset(ct["mask"], "masks", w, base) if "mask" in ct else None,
        holes=C.get_bool(ct, "holes", w, default=True),
    )
    if min(cloth.size) <= 0:
        raise UserError(f"{w}: field 'size' must be two positive lengths in metres, got {list(cloth.size)}")
    # [sim] and [wind]
    params = _sim_params(raw.get("sim", {}), f"{label}: [sim]")
    wt = raw.get("wind", {})
    w = f"{label}: [wind]"
    C.check_keys(wt, {"strength", "direction"}, w)
    params.wind_strength = C.get_number(wt, "strength", w, default=0.0, lo=-1e4, hi=1e4)
    params.wind_direction = C.get_vec(wt, "direction", w, default=params.wind_direction)
    # colliders
    colliders = []
    if "ground" in raw:
        w = f"{label}: [ground]"
        C.check_keys(raw["ground"], {"y"}, w)
        colliders.append(Plane(C.get_number(raw["ground"], "y", w, default=0.0)))
    if "sphere" in raw:
        w = f"{label}: [sphere]"
        C.check_keys(raw["sphere"], {"center", "radius"}, w)
        colliders.append(Sphere(C.get_vec(raw["sphere"], "center", w),
                                C.get_number(raw["sphere"], "radius", w, lo=0.0, lo_open=True)))
    if "terrain" in raw:
        t = raw["terrain"]
        w = f"{label}: [terrain]"
        C.check_keys(t, {"heightmap", "origin", "size"}, w)
        if "heightmap" not in t:
            raise UserError(f"{w}: field 'heightmap' is required (a PNG in assets/heightmaps/)")
        hp = _asset(t["heightmap"], "heightmaps", w, base)
        size = C.get_vec(t, "size", w, default=(4.0, 0.5, 4.0))
        if min(size) <= 0:
            raise UserError(f"{w}: field 'size' must be three positive lengths, got {list(size)}")
        try:
            colliders.append(Terrain.from_png(hp, C.get_vec(t, "origin", w, default=(-2.0, 0.0, -2.0)), size))
        except OSError as e:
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
                                          C.get_number(tab, "radius", w, lo=0.0, lo_open=True),
                                          C.get_number(tab, "height", w, lo=0.0, lo_open=True)))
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
    return apply_overrides(scene, **overrides)


def apply_overrides(scene: Scene, res=None, seed=None, where="command line", **changes) -> Scene:
    """--res / --seed / SimParams fields (--solver, --iterations, --substeps, --rate ...) on top of a scene."""
    changes = {k: v for k, v in changes.items() if v is not None}
    if res is not None:
        if not (isinstance(res, int) and 2 <= res <= 1024):
            raise UserError(f"{where}: --res must be an integer in 2..1024, got {res!r}")
        scene.cloth = dataclasses.replace(scene.cloth, nx=res, ny=res)
    if seed is not None:
        scene.seed = int(seed)
    if changes:
        scene.params = C.replace_checked(scene.params, where, **changes)
    check_params(scene.params, where if changes else f"scene {scene.name}: [sim]")
    return scene


def load_scene(name_or_path, **overrides) -> Scene:
    """A scene by name (assets/scenes/NAME.toml) or path; overrides: res, seed, and SimParams fields."""
    path = C.scene_path(name_or_path)
    raw = C.read_toml(path)
    return parse_scene(raw, path.stem, path, **overrides)
