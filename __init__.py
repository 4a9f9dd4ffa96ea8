"""clothlab: an interactive cloth sandbox on Taichi.

The parts are `clothlab.sim` (the cloth: particles, links, solvers, colliders), `clothlab.render` (the per-pixel
renderer), `clothlab.fit` (normal, ambient and specular maps fitted to BTF photographs) and `clothlab.app` (the
command line, the window, the lesson and the benchmarks, which join them). Importing any of them leaves Taichi as
it is: only the `clothlab` command tunes it (clothlab.app.taichi_tuning).

The names below are the public API (docs/api.md), loaded on first use. Call `ti.init` yourself first:

    import taichi as ti
    ti.init(arch=ti.cpu)
    import clothlab
    scene = clothlab.load_scene("drape")           # a bundled scene, a .toml path or a dict of its tables
    world = clothlab.World(scene)
    world.advance(100)                             # 100 fixed steps (1 s at the scene's 100 steps/s)
    x = world.positions()                          # (nx, ny, 3) float32 numpy array, metres, y up
    clothlab.export_cloth(world, "drape.obj")      # OBJ, PLY or NPZ by the suffix
    clothlab.SceneView(scene, world, 320, 180).render().save_png("drape.png")
"""
from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("clothlab")
except _metadata.PackageNotFoundError:       # a checkout that was never installed
    __version__ = "0+unknown"

_API = {
    "load_scene": "clothlab.app.scene.scene_file",     # scene name / .toml / dict -> Scene
    "World": "clothlab.sim.world",                     # the simulation
    "SimParams": "clothlab.sim.params",
    "SceneView": "clothlab.app.scene.view",            # the scene's renderer, camera, lights and material
    "export_cloth": "clothlab.app.offscreen.export",   # the cloth as OBJ / PLY / NPZ
    "Renderer": "clothlab.render.renderer",
    "RenderSettings": "clothlab.render.settings",
    "load_material": "clothlab.render.material",
    "load_stack": "clothlab.fit.loader",               # a BTF zip or photometric stack -> Stack
    "fit_stack": "clothlab.fit.pipeline",              # Stack -> FitResult (maps + report)
    "FitParams": "clothlab.fit.pipeline",
    "write_fit": "clothlab.fit.report:write_output",   # FitResult -> a material folder (what load_material reads)
    "write_bonn": "clothlab.fit.synth",                # a synthetic BTF in the Bonn layout
}
__all__ = sorted(_API)


def __getattr__(name):
    where = _API.get(name)
    if where is None:
        raise AttributeError(f"module 'clothlab' has no attribute {name!r}")
    import importlib

    mod, _, attr = where.partition(":")
    value = getattr(importlib.import_module(mod), attr or name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
