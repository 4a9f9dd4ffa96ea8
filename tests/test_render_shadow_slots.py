"""Shadow slots against the shadow maps they index: whatever the lights and the shadow setup were before, the
shading reads only slots the bound maps have (Taichi's debug mode checks every field index)."""
import os
import subprocess
import sys

import numpy as np

# Light setups in turn on one fresh Renderer (its maps start with one slot and only grow): a point light without
# a map beside the shadowed sun (its cube face must not be added to "no slot"), every map off, many maps (sun and
# a point light's six faces), one again, and back.
DEBUG_RUN = """
import taichi as ti
ti.init(arch=ti.cpu, debug=True, offline_cache=False, log_level=ti.ERROR)
from clothlab.render.camera import Camera
from clothlab.render.lights import DirectionalLight, LightRig, PointLight
from clothlab.render.mesh import ground_plane, uv_sphere
from clothlab.render.renderer import Renderer
from clothlab.render.settings import RenderSettings

r = Renderer(RenderSettings(width=32, height=24, shadow_size=16, antialias="off"))
r.set_meshes([ground_plane(cells=2), uv_sphere((0.0, 0.5, 0.0), 0.5, stacks=4, slices=6)])
cam = Camera(eye=(0.0, 2.0, 4.0), target=(0.0, 0.3, 0.0))
sun = DirectionalLight()
lamp = PointLight(position=(0.3, 1.5, 0.2))
bare = PointLight(position=(0.3, 1.5, 0.2), shadows=False)
for lights, shadows in (([sun, bare], True), ([sun, lamp], False), ([sun, lamp], True), ([sun, bare], True),
                        ([sun], True), ([sun, lamp], True)):
    r.settings.shadows = shadows
    img = r.render(cam, LightRig(lights)).to_numpy()
    ti.sync()
    print("slots", r.shadow.n_slots, "finite", bool((img == img).all()), flush=True)
"""


def test_shading_never_reads_a_shadow_slot_past_the_maps_in_debug_mode():
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    r = subprocess.run([sys.executable, "-c", DEBUG_RUN], capture_output=True, text=True, env=env, timeout=500)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [ln.split() for ln in r.stdout.splitlines() if ln.startswith("slots")]
    # the maps grew once, for the point light's cube (1 + 6 slots), and every frame is finite
    assert [int(ln[1]) for ln in lines] == [1, 1, 7, 7, 7, 7]
    assert all(ln[3] == "True" for ln in lines)


def test_the_light_buffer_keeps_no_slot_whose_maps_the_shadow_maps_lack():
    from clothlab.render.lights import DirectionalLight, PointLight
    from clothlab.render.shading import LightBuffer

    lb = LightBuffer()
    sun, lamp = DirectionalLight(), PointLight()
    # a point light needs six slots from its first; a slot at or past n_slots is none
    lb.upload([sun, lamp, DirectionalLight()], [0, 1, 7], [None] * 3, 7)
    assert lb.data.to_numpy()[:3, 0, 1].tolist() == [0, 1, -1]
    lb.upload([sun, lamp], [0, 1], [None] * 2, 1)            # maps of one slot: the cube does not fit
    assert lb.data.to_numpy()[:2, 0, 1].tolist() == [0, -1]
    lb.upload([lamp, sun], [-1, -1], [None] * 2, 1)          # no shadows stays no shadows
    assert np.array_equal(lb.data.to_numpy()[:2, 0, 1], [-1, -1])
