"""Builds a `Sandbox` (scene -> World, Renderer, Camera, lights, material) for the window, the demo and the figures."""
import os
from pathlib import Path

import numpy as np

from app.errors import UserError


def camera_for(scene, settings):
    """The scene's [camera] (through the renderer's helper when it has one), else a view framing the cloth."""
    from render.camera import Camera

    try:
        from render import scene_view          # the renderer's own scene -> camera reader, if present
        return scene_view.camera_for(scene, settings)
    except (ImportError, AttributeError):
        pass
    cam = (scene.raw or {}).get("camera")
    if isinstance(cam, dict) and "eye" in cam:
        from app.config import get_number, get_vec

        where = f"scene {scene.name}: [camera]"
        return Camera(get_vec(cam, "eye", where), get_vec(cam, "target", where, default=(0.0, 0.8, 0.0)),
                      fov_deg=get_number(cam, "fov_deg", where, 45.0, 5.0, 150.0))
    c = np.asarray(scene.cloth.center, float)
    size = max(scene.cloth.size)
    if scene.cloth.plane == "xz":       # lying cloth (drape): look at it from the front and above
        target = c - [0.0, 0.35 * size, 0.0]
        eye = target + np.array([0.0, 0.75, 1.9]) * size
    else:                               # hanging cloth: straight on, a little above
        target = c
        eye = target + np.array([0.0, 0.25, 2.1]) * size
    return Camera(tuple(eye), tuple(target), fov_deg=45.0)


def bundled_materials_found():
    """Fitted material folders already in the cache (never fits anything here: the window must start fast)."""
    root = Path(os.environ.get("CLOTHLAB_CACHE", Path.home() / ".cache" / "clothlab"))
    if not root.is_dir():
        return []
    return sorted(str(p.parent.resolve()) for p in root.rglob("normal.png") if (p.parent / "report.json").is_file())


def material_choices(current):
    """What the panel's material button cycles through: plain + every fitted folder found (+ the current one)."""
    opts = ["plain"] + bundled_materials_found()
    if current not in opts:
        opts.append(current)
    return opts


def build_sandbox(scene_name, width, height, material=None, res=None, arch="cpu", seed=None,
                  default_material=False, settings_overrides=None, sim_overrides=None):
    """scene name/path -> (Sandbox, CameraRig). material: a fitted folder, 'plain' or None."""
    from app.tiinit import init_taichi

    init_taichi(arch)
    from app.actions import Sandbox
    from app.camera_rig import CameraRig, ground_height_fn
    from render.lights import lights_for
    from render.renderer import Renderer
    from sim.scene import load_scene
    from sim.world import World

    scene = load_scene(scene_name, res=res, seed=seed, **(sim_overrides or {}))
    settings = render_settings_for(scene, width, height, **(settings_overrides or {}))
    world = World(scene)
    renderer = Renderer(settings)
    renderer.set_world(world)
    camera = camera_for(scene, settings)
    if material is None and default_material:
        found = bundled_materials_found()
        material = next((m for m in found if "wool" in m), found[0] if found else None)
    material = str(Path(material).resolve()) if material and material != "plain" else (material or "plain")
    if material != "plain" and not (Path(material) / "normal.png").is_file():
        raise UserError(f"--material {material}: not a fitted material folder (no normal.png); "
                        "give the --out folder of `clothlab fit`, or 'plain'")
    sb = Sandbox(scene, world, renderer, camera, lights_fn=lights_for, material_dir=None)
    sb.set("material", material, where="--material")
    rig = CameraRig(camera, ground_height_fn(world.colliders))
    return sb, rig


def render_settings_for(scene, width, height, **changes):
    """RenderSettings from the scene's [render] table (renderer's reader when present) plus size/overrides."""
    import dataclasses

    from render.settings import RenderSettings

    try:
        from render.settings import settings_for_scene
        s = settings_for_scene(scene)
    except ImportError:
        s = RenderSettings()
    s = dataclasses.replace(s, width=int(width), height=int(height), **changes)
    return s.validate(f"scene {scene.name}")
