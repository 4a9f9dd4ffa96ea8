"""Small builders shared by the tests/test_sim_*.py files (scenes made in code, not TOML)."""
import numpy as np

from clothlab.sim.params import SimParams
from clothlab.sim.scene import ClothSpec, Scene


def make_scene(nx=8, ny=8, size=(0.7, 0.7), center=(0.0, 1.0, 0.0), plane="xz", colliders=(), pins=None, **params):
    return Scene(name="test", cloth=ClothSpec(nx=nx, ny=ny, size=size, center=center, plane=plane),
                 params=SimParams(**params), colliders=list(colliders), pins=pins or {})


def make_world(**kw):
    return world_for(make_scene(**kw))


def link_lengths(x, dirs=((1, 0), (0, 1), (1, 1), (1, -1))):
    """Lengths of all in-grid links with the given offsets, concatenated (numpy reference)."""
    nx, ny = x.shape[:2]
    out = []
    for a, b in dirs:
        i0, i1 = 0, nx - a
        j0, j1 = max(0, -b), ny - max(0, b)
        p = x[i0:i1, j0:j1]
        q = x[i0 + a:i1 + a, j0 + b:j1 + b]
        out.append(np.linalg.norm(q - p, axis=-1).ravel())
    return np.concatenate(out)


_POOL = {}


def world_for(scene):
    """A World for `scene`, reusing one per grid size in this process (World.load keeps the compiled kernels)."""
    from clothlab.sim.world import World
    key = (scene.cloth.nx, scene.cloth.ny)
    w = _POOL.get(key)
    if w is None:
        w = _POOL[key] = World(scene)
    else:
        w.load(scene)
    return w
