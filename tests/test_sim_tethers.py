"""Tethers (long-range attachments, sim/tethers.py): a hanging cloth comes to rest unstretched at any size, a
dragged cloth follows without overstretching, and the constraint is exactly the unilateral eq. T.1."""
import numpy as np
import pytest

from clothlab.app.scene.scene_file import load_scene
from sim_helpers import make_world, world_for


@pytest.mark.parametrize("res", [64, 128, pytest.param(256, marks=pytest.mark.slow)])
def test_hang_comes_to_rest_unstretched_at_the_defaults(res):
    """Default solver (no overrides): after 5 s the mean stretch is <= 1 % and nothing moves faster than
    5 cm/s. Without tethers 128² hangs at ~5 % mean stretch and buzzes at ~8 m/s."""
    w = world_for(load_scene("hang", res=res))
    assert w.params.tethers
    w.advance(500)
    m = w.metrics()
    assert m["finite"]
    assert m["stretch_mean_pct"] <= 1.0, m
    assert m["max_speed"] <= 0.05, m


def _drag_corner(tethers):
    """A free 32² cloth lying on the ground; one corner particle is grabbed and dragged 3 m away and 2 m up in
    1 s, then held for 1 s: the cloth hangs from that one particle. -> (metrics, worst mean and max stretch
    during the last 0.5 s, positions, start positions)."""
    from clothlab.sim.colliders import Plane

    w = make_world(nx=32, ny=32, size=(1.0, 1.0), center=(0.0, 0.02, 0.0), colliders=[Plane(0.0)],
                   tethers=tethers)
    x0 = w.cloth.x.to_numpy().reshape(-1, 3)
    corner = 0
    w.grab([corner], x0[corner])
    worst_mean = worst_max = 0.0
    for k in range(1, 201):
        t = min(k / 100.0, 1.0)
        w.move_grab(x0[corner] + np.array([-3.0 * t, 2.0 * t, 0.0], np.float32))
        w.step()
        if k > 150:
            m = w.metrics()
            worst_mean, worst_max = max(worst_mean, m["stretch_mean_pct"]), max(worst_max, m["stretch_max_pct"])
    x = w.cloth.x.to_numpy().reshape(-1, 3)
    return w.metrics(), worst_mean, worst_max, x, x0


def test_a_dragged_corner_pulls_the_cloth_along_without_overstretching():
    m_on, mean_on, max_on, x, x0 = _drag_corner(True)
    m_off, mean_off, max_off, _, _ = _drag_corner(False)
    assert m_on["finite"] and m_off["finite"]
    # the whole cloth came along: every particle within the cloth's diagonal of the grabbed corner
    assert np.linalg.norm(x - x[0], axis=1).max() <= np.sqrt(2.0) * 1.01
    assert mean_on <= 1.0, (mean_on, m_on)                   # hanging from one particle, hardly stretched
    assert max_on <= 0.5 * max_off, (max_on, max_off)        # the links at the grab: what the tethers prevent
    assert max_on <= 20.0, max_on


def test_tethers_are_unilateral_and_exact():
    """eq. T.1 on random positions: a particle within its rest distance L of the anchor is not touched (bit for
    bit); one beyond it lands at exactly L, on the line from the anchor through where it was."""
    import taichi as ti

    from clothlab.sim.tethers import tether_particle

    w = make_world(nx=10, ny=10, size=(0.9, 0.9), center=(0.0, 1.0, 0.0), plane="xy", gravity=(0.0, 0.0, 0.0),
                   pins={"corners": ["top-left"]})
    w.step()                                                  # ties the tethers
    c = w.cloth

    @ti.kernel
    def apply_tethers():
        for i, j in c.x:
            tether_particle(c, i, j, 1)

    rng = np.random.default_rng(5)
    anchor = c.x.to_numpy()[0, 9].copy()
    x = (anchor + rng.uniform(-0.8, 0.8, (10, 10, 3))).astype(np.float32)
    x[0, 9] = anchor
    c.x.from_numpy(x)
    apply_tethers()
    y = c.x.to_numpy()
    L = c.tether_len.to_numpy()[0]
    assert np.all(c.tether_id.to_numpy()[0][L > 0] == 9)      # every free particle is tied to the pin (id 0*10 + 9)
    d0 = np.linalg.norm(x - anchor, axis=-1)
    inside = d0 <= L
    assert 10 < inside.sum() < 90                             # both cases occur
    np.testing.assert_array_equal(y[inside], x[inside])
    out = ~inside
    np.testing.assert_allclose(np.linalg.norm(y[out] - anchor, axis=-1), L[out], rtol=1e-5)
    u0 = (x[out] - anchor) / d0[out][:, None]
    u1 = (y[out] - anchor) / np.linalg.norm(y[out] - anchor, axis=-1)[:, None]
    np.testing.assert_allclose(u1, u0, atol=1e-5)

    # in a step: a particle put 5 m away ends the step within its rest distance of the pin
    w.reset()
    x = w.cloth.x.to_numpy()
    Lc = np.linalg.norm(c.x_rest_np[9, 0] - c.x_rest_np[0, 9])          # the far corner's tether, 1.27 m
    x[9, 0] = x[0, 9] + np.array([0.0, -5.0, 0.0], np.float32)
    c.x.from_numpy(x)
    c.x_prev.from_numpy(x)
    w.step()
    assert np.linalg.norm(c.x.to_numpy()[9, 0] - x[0, 9]) <= Lc * (1 + 1e-5)


def test_tethers_follow_the_pins():
    """Moving the pins re-ties every free particle to the new anchors, at their rest distances."""
    w = world_for(load_scene("hang", res=16))
    w.step()
    n = 16
    w.set_pins([0])                                           # bottom-left corner only
    w.step()
    tid = w.cloth.tether_id.to_numpy()
    tl = w.cloth.tether_len.to_numpy()
    free = np.ones((n, n), bool)
    free[0, 0] = False
    assert np.all(tid[0][free] == 0) and np.all(tid[1:] == -1)
    rest = w.cloth.x_rest_np
    np.testing.assert_allclose(tl[0][free], np.linalg.norm(rest - rest[0, 0], axis=-1)[free], rtol=1e-5)


def _pull_bottom_middle(tethers):
    """hang 16²: the middle of the bottom edge grabbed and pulled 1.08 m down and out over 30 steps, beyond
    the cloth's reach from the pins. -> (max stretch % of the links at the grab, metrics, eq. T.2 flags of the
    tied slots after the first step and after the pull)."""
    w = world_for(load_scene("hang", res=16, tethers=tethers))
    gid, (i, j) = 8 * 16 + 15, (8, 15)
    start = w.cloth.x.to_numpy().reshape(-1, 3)[gid].astype(np.float64)
    w.grab([gid], start[None])
    flags = []
    for k in range(30):
        w.move_grab((start + np.array([0.0, -0.03, 0.02]) * (k + 1))[None])
        w.step()
        if k in (0, 29):
            tied = w.cloth.tether_id.to_numpy() >= 0
            flags.append(w.cloth.tether_ok.to_numpy()[tied])
    x = w.cloth.x.to_numpy()
    h = w.cloth.rest_spacing
    at_grab = max(np.linalg.norm(x[a, b] - x[i, j]) / h - 1.0 for a, b in ((i - 1, j), (i + 1, j), (i, j - 1)))
    return 100.0 * at_grab, w.metrics(), flags


def test_tethers_that_cannot_hold_together_do_not_fight():
    """eq. T.2: a grab pulled farther from the pins than the cloth reaches must stretch the cloth; tethers to
    both the pins and the grab would put that stretch into the links beside the grab (579 % against 223 %
    without tethers before eq. T.2). With eq. T.2 those links stretch no more than without tethers."""
    on, m_on, flags = _pull_bottom_middle(True)
    off, m_off, _ = _pull_bottom_middle(False)
    assert m_on["finite"] and m_off["finite"]
    assert off > 100.0, off                                   # the pull is far: the links alone stretch a lot
    assert on <= off, (on, off)
    assert m_on["stretch_mean_pct"] <= m_off["stretch_mean_pct"] * 1.05, (m_on, m_off)
    assert flags[0].size > 0 and flags[0].all()               # grab still near its start: every tether holds
    assert not flags[1].any()                                 # pulled apart: every particle is tied to both sides
