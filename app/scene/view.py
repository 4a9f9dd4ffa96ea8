"""A scene drawn as `clothlab render` draws it: the world bound to a renderer with the scene's own [render]
settings, [camera], [[light]] and material. The command, the README's example and a notebook share it.

    view = SceneView(scene, world, width=320, height=180)
    view.render()            # the current state of the world
    view.save_png("drape.png")
"""
import dataclasses
import sys
from pathlib import Path

from clothlab.app.errors import UserError


class SceneView:
    """The renderer, camera and lights of a scene, bound to a `clothlab.sim.world.World` of that scene.

    scene: a `Scene` (clothlab.load_scene); world: the World simulating it (read by reference: render() draws
    its current positions, no copy). width/height: the image size in pixels (default: the scene's [render]
    size); settings: a full `clothlab.render.settings.RenderSettings` instead (width/height then override
    it); material: a fitted material folder (the --out of `clothlab fit`), "plain", or None for the scene's
    [render] material, else the bundled fitted wool (fitted on first use and cached, as `clothlab render`).
    Refuses (UserError, one line) a material folder without normal.png and bad settings.
    Attributes: renderer (clothlab.render.renderer.Renderer), camera, lights, settings.
    """

    def __init__(self, scene, world, width=None, height=None, settings=None, material=None):
        from clothlab.app.scene.scene_render import camera_for, lights_for, scene_where, settings_for_scene
        from clothlab.app.scene.world_view import bind_world
        from clothlab.render.renderer import Renderer

        s = settings if settings is not None else settings_for_scene(scene)
        changes = {k: int(v) for k, v in (("width", width), ("height", height)) if v is not None}
        self.settings = dataclasses.replace(s, **changes).validate(scene_where(scene))
        self.scene, self.world = scene, world
        self.camera = camera_for(scene, self.settings)
        self.lights = lights_for(scene, self.settings)
        self.renderer = Renderer(self.settings)
        bind_world(self.renderer, world)
        self.renderer.set_material(material_for(scene, material))

    def render(self):
        """Draw the world as it is now; returns self (then `pixels()` or `save_png`)."""
        self.renderer.render(self.camera, self.lights)
        return self

    def pixels(self):
        """The last frame as a float array (height, width, 3), row 0 at the top (image order), linear [0, 1]."""
        return self.renderer.pixels()

    def save_png(self, path):
        """The last frame as an 8-bit PNG at `path` (its folder must exist); returns the path."""
        return self.renderer.save_png(Path(path))


def material_for(scene, material_arg):
    """The material a scene is drawn in. material_arg: a fitted folder (`clothlab fit` output), "plain", or None
    for the scene's [render] material (a folder, a bundled name or "plain"), else the default look: the bundled
    fitted wool (app.scene.bundled.default_material, as the window and the demo show)."""
    from clothlab.render.material import load_material, plain_material

    if material_arg == "plain":
        return plain_material()
    if material_arg:
        return load_material(material_arg)
    m = ((scene.raw or {}).get("render") or {}).get("material")
    if m is None:
        from clothlab.app.scene.bundled import DEFAULT_NAME, DEFAULT_SIZE, default_material, is_cached

        if not is_cached():
            print(f"render: bundled {DEFAULT_NAME} material ({DEFAULT_SIZE}x{DEFAULT_SIZE}) is synthesised and "
                  "fitted on first use, then cached (--material plain skips it)", file=sys.stderr, flush=True)
        return load_material(default_material())
    from clothlab.app.scene.scene_render import scene_where

    if not isinstance(m, str):
        raise UserError(f"{scene_where(scene)}: [render] material must be a string (folder, bundled name or 'plain')")
    if m == "plain":
        return plain_material()
    p = Path(m)
    if not p.is_absolute() and scene.path is not None and (Path(scene.path).parent / p).is_dir():
        p = Path(scene.path).parent / p
    if p.is_dir():
        return load_material(p)
    try:
        from clothlab.app.scene.bundled import bundled_material
    except ImportError:
        raise UserError(f"{scene_where(scene)}: [render] material {m!r} is not a folder and bundled materials "
                        "are not available") from None
    return load_material(bundled_material(m))
