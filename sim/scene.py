"""A scene as the simulator takes it: the cloth's grid and placement, parameters, colliders and pins.

Plain dataclasses: build one in code, or let `app.scene.scene_file.load_scene` read it from a TOML file.
`Scene.raw` keeps the file's tables for the parts that are not the simulator's (camera, lights, render).
"""
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SimError
from .params import SimParams

MIN_SPACING = 1e-4
"""m: the shortest rest spacing of the grid (size / (particles - 1) along each side), 0.1 mm. Below it the
float32 positions (a few ulp of 1e-7 m at a metre from the origin) cannot hold the rest lengths."""

CORNERS = ("bottom-left", "bottom-right", "top-left", "top-right")
EDGES = ("bottom", "top", "left", "right")


@dataclass
class ClothSpec:
    """The cloth of a scene: nx x ny particles over size (metres along u and v) around center (x, y, z);
    plane "xz" (lying flat, normal up) or "xy" (hanging); jitter: metres of seeded random offset along the normal;
    mask: a hole-mask PNG (white = cloth) or None; holes: whether the mask is in effect. `check` refuses a rest
    spacing below MIN_SPACING."""
    nx: int = 32
    ny: int = 32
    size: tuple = (1.6, 1.6)       # metres along u and v
    center: tuple = (0.0, 1.2, 0.0)
    plane: str = "xz"              # "xz": lying flat, u -> +x, v -> -z (normal up); "xy": hanging, u -> +x, v -> +y
    jitter: float = 0.0            # m of seeded random offset along the normal (breaks the symmetry of a drape)
    mask: Path = None              # hole mask PNG (white = cloth, black = hole)
    holes: bool = True             # holes of the mask in effect

    def check(self, where="cloth"):
        """Raise SimError for a grid the solver cannot use: a rest spacing below MIN_SPACING."""
        for n, side, axis in ((self.nx, self.size[0], "u"), (self.ny, self.size[1], "v")):
            spacing = side / max(n - 1, 1)
            if not spacing >= MIN_SPACING:
                raise SimError(f"{where}: field 'size' gives a rest spacing of {spacing:g} m along {axis} "
                               f"({side:g} m over {n} particles); it must be at least {MIN_SPACING:g} m "
                               f"(a size of at least {MIN_SPACING * max(n - 1, 1):g} m)")

    def rest_positions(self):
        """(nx, ny, 3) rest shape: a regular grid (docs/theory.md chapter 3)."""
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
        """The rest plane's unit normal: (0, 1, 0) for "xz", (0, 0, 1) for "xy"."""
        return np.array([0, 1, 0] if self.plane == "xz" else [0, 0, 1], np.float32)


@dataclass
class Scene:
    """A scene as read from its TOML (clothlab.load_scene builds one): name; path of the file (None for a dict);
    cloth (ClothSpec); params (SimParams); colliders (Sphere, Plane, Box, Cylinder, Terrain); pins, a dict of
    "corners", "edges", "ids" and "corner_size"; seed of the jitter; raw, the whole file's tables as read
    (the renderer's settings come from its [render] table). `check_pins` refuses ids outside the grid."""
    name: str
    path: Path = None
    cloth: ClothSpec = field(default_factory=ClothSpec)
    params: SimParams = field(default_factory=SimParams)
    colliders: list = field(default_factory=list)
    pins: dict = field(default_factory=dict)     # {"corners": [...], "edges": [...], "ids": [...]}
    seed: int = 0
    raw: dict = field(default_factory=dict)

    def check_pins(self, where="pins"):
        """Raise SimError for pinned particle ids outside the grid (0..nx*ny-1): never silently dropped."""
        n = self.cloth.nx * self.cloth.ny
        bad = [i for i in self.pins.get("ids", []) if not 0 <= int(i) < n]
        if bad:
            raise SimError(f"{where}: field 'ids' must be particle ids i*ny + j inside the {self.cloth.nx}x"
                           f"{self.cloth.ny} grid (0..{n - 1}), got {bad[0]!r}")

    def pin_ids(self):
        """Sorted flat ids (i * ny + j) of the pinned particles: the ids, the corners (corner_size x corner_size
        patches) and whole edges named in pins."""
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
        """(nx, ny, 3) float32 start positions: the rest grid plus the seeded jitter along the normal."""
        x = self.cloth.rest_positions()
        if self.cloth.jitter > 0:
            rng = np.random.default_rng(self.seed)
            x = x + rng.uniform(-1, 1, x.shape[:2])[..., None] * self.cloth.jitter * self.cloth.normal()
        return x.astype(np.float32)
