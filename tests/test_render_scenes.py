"""The renderer's scene tables ([camera], [[light]], [render]) of the bundled scenes, and the day-night cycle."""
import numpy as np
import pytest

from clothlab.app.scene.scene_render import lights_for
from clothlab.render.lights import TYPE_DIRECTIONAL, TYPE_POINT, TYPE_SPOT, day_night
from clothlab.app.scene.scene_render import camera_for
from clothlab.app.scene.scene_render import settings_for_scene

SCENES = ["drape", "hang", "wind", "terrain", "tear", "box", "cylinder"]


@pytest.mark.parametrize("name", SCENES)
def test_scene_tables_give_camera_lights_settings(name):
    from clothlab.app.scene.scene_file import load_scene

    scene = load_scene(name)
    st = settings_for_scene(scene)
    cam = camera_for(scene, st)
    # the camera sees the cloth: its centre projects inside the image, in front of the camera
    c = np.append(np.asarray(scene.cloth.center, float), 1.0)
    clip = cam.view_proj(st.width / st.height) @ c
    assert clip[3] > 0 and np.all(np.abs(clip[:2] / clip[3]) < 0.9)
    st.light = "all"
    kinds = sorted({lt.kind for lt in lights_for(scene, st).lights})
    assert kinds == [TYPE_DIRECTIONAL, TYPE_POINT, TYPE_SPOT]
    for only, kind in (("sun", TYPE_DIRECTIONAL), ("point", TYPE_POINT), ("spot", TYPE_SPOT)):
        st.light = only
        assert {lt.kind for lt in lights_for(scene, st).lights} == {kind}


def test_day_night_cycle():
    noon, dusk, night = day_night(12.0), day_night(17.5), day_night(0.0)
    sun_n, moon_n = noon.lights
    assert -sun_n.direction[1] > 0.8 and sun_n.intensity == pytest.approx(1.0) and moon_n.intensity == 0.0
    sun_0, moon_0 = night.lights
    assert sun_0.intensity == 0.0 and moon_0.intensity > 0 and -moon_0.direction[1] > 0.8
    assert np.allclose(sun_0.direction, -np.asarray(moon_0.direction))           # the moon is opposite
    sun_d = dusk.lights[0]
    assert sun_d.intensity > 0 and sun_d.color[2] < sun_n.color[2] - 0.2         # warmer near the horizon
    assert day_night(6.0 + 3).lights[0].direction[0] < 0 < day_night(18.0 - 3).lights[0].direction[0]  # east→west
    assert np.mean(night.ambient) < np.mean(noon.ambient) and np.mean(night.sky_zenith) < np.mean(noon.sky_zenith)
