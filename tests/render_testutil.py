"""Shared helpers of the renderer tests: one Renderer per image size per test process, reused
(set_meshes / set_material / settings), so the kernels compile once instead of once per test."""
import dataclasses

_renderers = {}


def get_renderer(width, height, **settings):
    from render.renderer import Renderer
    from render.settings import RenderSettings

    st = RenderSettings(width=width, height=height, **settings).validate()
    r = _renderers.get((width, height))
    if r is None:
        r = _renderers[(width, height)] = Renderer(st)
        r.min_shadow_slots = 7            # sun + a point light's cube: no re-allocation between tests
    r.settings = dataclasses.replace(st)
    return r
