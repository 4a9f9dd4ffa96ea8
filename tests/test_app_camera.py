"""The window's camera rig: orbit keeps the distance, walking follows the terrain, never under the ground."""
import math

import numpy as np
import pytest

from clothlab.app.sandbox.camera_rig import CLEARANCE, CameraRig, ground_height_fn


@pytest.fixture(scope="module")
def terrain_scene():
    from clothlab.app.scene.scene_file import load_scene

    return load_scene("terrain")


def test_walking_keeps_the_height_above_the_terrain(terrain_scene):
    from clothlab.render.camera import Camera

    ground = ground_height_fn(terrain_scene.colliders)
    cam = Camera((-1.5, 1.0, -1.5), (0.0, 0.5, 0.0))
    rig = CameraRig(cam, ground)
    above0 = cam.eye[1] - ground(cam.eye[0], cam.eye[2])
    heights = []
    for _ in range(30):                       # walk across the hills
        rig.fly(0.08, 0.02, 0.0)
        e = np.asarray(cam.eye)
        h = ground(e[0], e[2])
        heights.append(h)
        assert e[1] - h == pytest.approx(max(above0, CLEARANCE), abs=1e-6)
    assert max(heights) - min(heights) > 0.05           # the terrain really varied under the path


def test_no_move_goes_under_the_ground(terrain_scene):
    from clothlab.render.camera import Camera

    ground = ground_height_fn(terrain_scene.colliders)
    cam = Camera((0.5, 0.9, 1.5), (0.0, 0.6, 0.0))
    rig = CameraRig(cam, ground)
    for _ in range(20):
        rig.fly(0.0, 0.0, -0.5)                  # Q: down, far below the surface
        rig.orbit(0.3, -0.4)                     # orbit downwards
        e = np.asarray(cam.eye)
        assert e[1] >= ground(e[0], e[2]) + CLEARANCE - 1e-9
    rig.reset()
    assert np.allclose(cam.eye, (0.5, max(0.9, ground(0.5, 1.5) + CLEARANCE), 1.5))


def test_orbit_keeps_distance_to_target():
    from clothlab.render.camera import Camera

    cam = Camera((0.0, 1.0, 3.0), (0.0, 1.0, 0.0))
    rig = CameraRig(cam)                          # no ground at all
    d0 = np.linalg.norm(np.subtract(cam.eye, cam.target))
    rig.orbit(math.pi / 2, 0.3)
    assert np.linalg.norm(np.subtract(cam.eye, cam.target)) == pytest.approx(d0)
    assert cam.eye[0] != pytest.approx(0.0, abs=0.1) and cam.target == (0.0, 1.0, 0.0)
