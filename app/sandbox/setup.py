"""Builds a `Sandbox` (scene -> World, Renderer, Camera, lights, material) for the window, the demo and the figures."""
from clothlab.app.taichi_tuning.tiinit import current_arch
from pathlib import Path

from clothlab.app.errors import UserError


def camera_for(scene, settings):
    """The scene's [camera], else a view framing the cloth (the renderer's reader: one place for both)."""
    from clothlab.app.scene import scene_render

    return scene_render.camera_for(scene, settings)


def bundled_materials_found():
    """Fitted material folders already in the cache that load (never fits anything here: the window must start
    fast); a damaged entry is left out here and healed when `app.scene.bundled` is asked for it."""
    from clothlab.app.scene.bundled import cache_root, damage

    root = cache_root()
    try:
        if not root.is_dir():
            return []
        found = [p.parent for p in root.rglob("normal.png") if (p.parent / "report.json").is_file()]
    except OSError:
        return []
    return sorted(str(d.resolve()) for d in found if damage(d) is None)


def material_choices(current):
    """What the panel's material button cycles through: plain + every fitted folder found (+ the current one)."""
    opts = ["plain"] + bundled_materials_found()
    if current not in opts:
        opts.append(current)
    return opts


def build_sandbox(scene_name, width, height, material=None, res=None, arch="cpu", seed=None,
                  default_material=False, settings_overrides=None, sim_overrides=None):
    """scene name/path -> (Sandbox, CameraRig). material: a fitted folder, 'plain' or None."""
    from clothlab.app.taichi_tuning.tiinit import init_taichi

    init_taichi(arch)
    from clothlab.app.sandbox.actions import Sandbox
    from clothlab.app.sandbox.camera_rig import CameraRig, ground_height_fn
    from clothlab.app.scene.scene_render import lights_for
    from clothlab.render.renderer import Renderer
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.sim.world import World

    scene = load_scene(scene_name, res=res, seed=seed, **(sim_overrides or {}), where="command line")
    settings = render_settings_for(scene, width, height, **(settings_overrides or {}))
    world = World(scene, arch=current_arch())
    renderer = Renderer(settings)
    from clothlab.app.scene.world_view import bind_world
    bind_world(renderer, world)
    camera = camera_for(scene, settings)
    if material is None and default_material:
        from clothlab.app.scene import bundled

        if bundled.is_cached():          # the default look (as `clothlab render` and the demo), when fitted
            material = str(bundled.default_material())
        else:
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
    """RenderSettings from the scene's [render] table plus size/overrides."""
    import dataclasses

    from clothlab.app.scene.scene_render import scene_where, settings_for_scene

    s = dataclasses.replace(settings_for_scene(scene), width=int(width), height=int(height), **changes)
    return s.validate(scene_where(scene))
