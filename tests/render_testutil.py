"""Shared helpers of the renderer tests: one Renderer per image size per test process, reused
(set_meshes / set_material / settings), so the kernels compile once instead of once per test."""
import dataclasses

_renderers = {}


def get_renderer(width, height, **settings):
    from clothlab.render.renderer import Renderer
    from clothlab.render.settings import RenderSettings

    st = RenderSettings(width=width, height=height, **settings).validate()
    r = _renderers.get((width, height))
    if r is None:
        r = _renderers[(width, height)] = Renderer(st)
        r.min_shadow_slots = 7            # sun + a point light's cube: no re-allocation between tests
    r.settings = dataclasses.replace(st)
    r.set_render_scale(1.0)               # a test that drew at another render scale leaves none behind
    return r


def drape(width, height, light, pcf, settle_steps, shadow_size=512):
    """The drape scene (16² cloth) after settle_steps, and the shared renderer of that size bound to it, with the
    scene's camera and lights: (world, renderer, camera, light rig)."""
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.app.scene.scene_render import camera_for, lights_for, settings_for_scene
    from clothlab.app.scene.world_view import bind_world
    from clothlab.sim.world import World

    scene = load_scene("drape", res=16)
    world = World(scene)
    world.advance(settle_steps)
    r = get_renderer(width, height, shadow_size=shadow_size, pcf=pcf, light=light)
    st = settings_for_scene(scene)
    st.light = light
    rig, cam = lights_for(scene, st), camera_for(scene, st)
    bind_world(r, world)
    return world, r, cam, rig
