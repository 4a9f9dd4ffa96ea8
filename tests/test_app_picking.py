"""Picking: the Taichi ray–triangle kernel finds the nearest cloth hit and the particle under it."""
import numpy as np
import pytest

from clothlab.app.sandbox.picking import Picker, ray_plane, side_ids


def _cloth(pos):
    from clothlab.sim.cloth import Cloth

    nx, ny = pos.shape[:2]
    return Cloth(nx, ny, pos.astype(np.float32))


def _flat(nx=8, ny=6):
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pos = np.zeros((nx, ny, 3))
    pos[..., 0] = i / (nx - 1)
    pos[..., 1] = j / (ny - 1)
    return pos


def test_pick_returns_particle_nearest_the_hit_on_a_flat_cloth():
    pos = _flat()
    cloth = _cloth(pos)
    rng = np.random.default_rng(1)
    picker = Picker()
    for _ in range(20):
        x, y = rng.uniform(0.02, 0.98, size=2)
        pid, hit, t = picker.pick(cloth, (x, y, 2.0), (0.0, 0.0, -1.0))
        assert np.allclose(hit, (x, y, 0.0), atol=1e-5)
        assert t == pytest.approx(2.0, abs=1e-5)
        d = np.linalg.norm(pos.reshape(-1, 3) - hit, axis=1)
        assert d[pid] == pytest.approx(d.min(), abs=1e-6)


def test_pick_misses_outside_and_takes_the_nearest_of_two_layers():
    nx, ny = 8, 6
    pos = _flat(nx, ny)
    # fold: the second half of the cloth lies 0.5 m behind the first half, under it in x
    back = np.arange(nx) >= nx // 2
    pos[back, :, 0] = pos[nx - 1 - np.arange(nx)[back], :, 0] + 0.01
    pos[back, :, 2] = -0.5
    cloth = _cloth(pos)
    picker = Picker()
    assert picker.pick(cloth, (3.0, 0.5, 2.0), (0, 0, -1)) is None
    pid, hit, _ = picker.pick(cloth, (0.2, 0.5, 2.0), (0, 0, -1))
    assert hit[2] == pytest.approx(0.0, abs=1e-5) and pid // ny < nx // 2
    # from behind, the back layer is the nearest
    pid, hit, _ = picker.pick(cloth, (0.2, 0.5, -2.0), (0, 0, 1))
    assert hit[2] == pytest.approx(-0.5, abs=1e-5) and pid // ny >= nx // 2


def test_dead_quads_are_not_picked():
    pos = _flat()
    cloth = _cloth(pos)
    qa = cloth.quad_alive.to_numpy()
    qa[:] = 0
    cloth.quad_alive.from_numpy(qa)
    assert Picker().pick(cloth, (0.5, 0.5, 2.0), (0, 0, -1)) is None


def test_side_ids_are_the_nearest_grid_edge_and_ray_plane_lies_on_both():
    nx, ny = 8, 6
    assert list(side_ids(1 * ny + 3, nx, ny)) == [0 * ny + j for j in range(ny)]        # i = 1: edge i = 0
    assert list(side_ids(4 * ny + 5, nx, ny)) == [i * ny + 5 for i in range(nx)]        # j = 5: edge j = ny-1
    active = np.ones(nx * ny, int)
    active[2 * ny] = 0
    assert 2 * ny not in side_ids(3 * ny, nx, ny, active)
    q = ray_plane((0, 0, 5), (0.1, 0.2, -1.0), (1, 1, 1), (0, 0, 1))
    assert q[2] == pytest.approx(1.0) and np.allclose(np.cross(q - [0, 0, 5], [0.1, 0.2, -1.0]), 0, atol=1e-9)
    assert ray_plane((0, 0, 5), (1, 0, 0), (1, 1, 1), (0, 0, 1)) is None
