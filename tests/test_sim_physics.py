"""Physics of the simulator: each test checks a closed form or an invariant that a bug would break."""
import math

import numpy as np
import pytest

from clothlab.sim.colliders import Box, Cylinder, Plane, Sphere, Terrain, terrain_model
from clothlab.app.scene.scene_file import load_scene
from clothlab.sim.unpenetrate import clear_of
from clothlab.sim.world import World
from sim_helpers import link_lengths, make_scene, make_world, world_for


def test_pinned_particles_stay_exactly_put():
    w = world_for(load_scene("hang", res=12))
    pins = [0, 5 * 12 + 7, 12 * 12 - 1, 11]          # corners of the scene + two arbitrary ones
    w.set_pins(pins + w.pins)
    w.set_wind(50.0, (0.3, 0.2, -1.0))
    x0 = w.cloth.x.to_numpy().reshape(-1, 3)[pins].copy()
    w.advance(60)
    x = w.cloth.x.to_numpy().reshape(-1, 3)
    assert np.array_equal(x[pins], x0)                  # bit for bit, not approximately
    free = np.setdiff1d(np.arange(144), pins + w.pins)
    assert np.abs(x[free] - w.cloth.x_init_np.reshape(-1, 3)[free]).max() > 0.01   # the rest did move


@pytest.mark.parametrize("solver", ["gauss-seidel", "jacobi", "xpbd"])
def test_free_fall_is_half_g_t_squared_without_deformation(solver):
    w = make_world(nx=12, ny=12, damping=1.0, solver=solver, substeps=3)
    x0 = w.cloth.x.to_numpy()
    n = 50
    w.advance(n)
    x = w.cloth.x.to_numpy()
    dy = x[..., 1] - x0[..., 1]
    sub = 3 if solver == "xpbd" else 1
    h = 0.01 / sub
    steps = n * sub
    exact = -9.81 * h * h * steps * (steps + 1) / 2      # Verlet from rest: sum of k g h^2, k = 1..steps
    np.testing.assert_allclose(dy, exact, rtol=2e-4)
    t = n * 0.01
    assert abs(exact / (-0.5 * 9.81 * t * t) - 1) <= 1.0 / steps + 1e-9  # -> 1/2 g t^2 as h -> 0
    assert np.abs(x[..., [0, 2]] - x0[..., [0, 2]]).max() < 1e-6       # straight down
    np.testing.assert_allclose(link_lengths(x), link_lengths(x0), atol=2e-5)   # no deformation


@pytest.mark.parametrize("direct", [True, False])
def test_one_relaxation_lowers_error_and_keeps_centre_of_mass(direct):
    w = make_world(nx=12, ny=12, direct_chains=direct)
    rng = np.random.default_rng(3)
    x = w.cloth.x.to_numpy() + rng.normal(0, 0.01, (12, 12, 3)).astype(np.float32)
    w.cloth.x.from_numpy(x)
    e0 = w.constraint_error()
    com0 = x.reshape(-1, 3).astype(np.float64).mean(0)
    w.relax(1)
    e1 = w.constraint_error()
    com1 = w.cloth.x.to_numpy().reshape(-1, 3).astype(np.float64).mean(0)
    assert e1 < 0.5 * e0
    np.testing.assert_allclose(com1, com0, atol=2e-6)


def _obstacle_world():
    terr = Terrain(np.tile(np.linspace(0.2, 1.0, 16, dtype=np.float32), (16, 1)),
                   terrain_model((2.0, 0.0, -1.0), (2.0, 0.5, 2.0)))
    cols = [Plane(-0.5), Sphere((-2.0, 0.3, 0.0), 0.6), Box((-0.6, 0.0, -0.6), (0.6, 0.5, 0.6)),
            Cylinder((0.0, 0.0, 2.2), 0.4, 0.8), terr]
    # a 6 m x 6 m cloth at y = 0.3 cuts through every obstacle at once
    return make_world(nx=32, ny=32, size=(6.0, 6.0), center=(0.5, 0.3, 0.5), colliders=cols), cols


def _inside(x, cols, slack=1e-4):
    plane, sph, box, cyl, terr = cols
    bad = {}
    bad["ground"] = int((x[:, 1] < plane.y - slack).sum())
    bad["sphere"] = int((np.linalg.norm(x - sph.center, axis=1) < sph.radius - slack).sum())
    lo, hi = np.array(box.lo) + slack, np.array(box.hi) - slack
    bad["box"] = int(np.all((x > lo) & (x < hi), axis=1).sum())
    rho = np.hypot(x[:, 0] - cyl.center[0], x[:, 2] - cyl.center[2])
    bad["cylinder"] = int(((rho < cyl.radius - slack) & (x[:, 1] > cyl.center[1] + slack)
                           & (x[:, 1] < cyl.center[1] + cyl.height - slack)).sum())
    _, above = terr.surface_y(x)
    bad["terrain"] = int((np.nan_to_num(above, nan=1.0) < -slack).sum())
    return bad


def test_nothing_inside_a_collider_after_a_step():
    w, cols = _obstacle_world()
    x0 = w.cloth.x_init_np                  # put it back where the scene starts (reset moves a free cloth out whole)
    w.cloth.x.from_numpy(x0)
    w.cloth.x_prev.from_numpy(x0)
    before = _inside(w.cloth.x.to_numpy().reshape(-1, 3), cols)
    assert all(v > 0 for k, v in before.items() if k != "ground"), before   # the start really penetrates
    for n in range(3):
        w.step()
        after = _inside(w.cloth.x.to_numpy().reshape(-1, 3), cols)
        assert after == dict.fromkeys(after, 0), (n, after)
    m = w.metrics()
    assert m["sphere"]["min_distance"] >= 0.6 and m["terrain"]["below_count"] == 0


def test_terrain_kernel_and_numpy_lookup_agree():
    w, cols = _obstacle_world()
    terr = cols[-1]
    # place particles just under the terrain surface on the map: one step lifts them to height + tolerance
    rng = np.random.default_rng(1)
    pts = np.stack([rng.uniform(2.05, 3.95, 1024), np.zeros(1024), rng.uniform(-0.95, 0.95, 1024)], 1)
    surf, _ = terr.surface_y(pts)
    pts[:, 1] = surf - 0.05
    w.cloth.x.from_numpy(pts.reshape(32, 32, 3).astype(np.float32))
    w.cloth.x_prev.from_numpy(pts.reshape(32, 32, 3).astype(np.float32))
    from clothlab.sim import constraints as K
    K.collide_only(w.cloth, w._colset, 0.005, 0.0)
    y = w.cloth.x.to_numpy().reshape(-1, 3)[:, 1]
    np.testing.assert_allclose(y, surf + 0.005, atol=2e-5)


def test_grabbed_particles_sit_at_their_targets():
    w = world_for(load_scene("drape", res=12))
    ids = [0, 1, 2, 55]
    tg = np.array([[0, 2, 0], [0.1, 2, 0], [0.2, 2, 0], [10.0, 12.0, -10.0]], np.float32)   # one 10 m teleport
    w.grab(ids, tg)
    w.advance(3)
    np.testing.assert_array_equal(w.cloth.x.to_numpy().reshape(-1, 3)[ids], tg)
    assert np.all(w.cloth.inv_mass.to_numpy().ravel()[ids] == 0)
    w.move_grab(tg + 1.0)
    w.step()
    np.testing.assert_array_equal(w.cloth.x.to_numpy().reshape(-1, 3)[ids], tg + 1.0)
    w.release()
    assert np.all(w.cloth.inv_mass.to_numpy().ravel()[ids] == 0.5)
    w.advance(5)
    assert np.isfinite(w.cloth.x.to_numpy()).all()


def test_wind_is_zero_where_the_normal_is_perpendicular():
    w = make_world(nx=12, ny=12, gravity=(0.0, 0.0, 0.0), damping=1.0, solver="gauss-seidel")   # normals +y
    x0 = w.cloth.x.to_numpy()
    w.set_wind(100.0, (1.0, 0.0, 0.5))                       # r in the cloth plane: n . r = 0
    w.advance(20)
    np.testing.assert_array_equal(w.cloth.x.to_numpy(), x0)
    w.set_wind(100.0, (0.0, 1.0, 0.0))                       # along the normal: w = s n, a uniform push
    w.advance(20)
    dy = w.cloth.x.to_numpy()[..., 1] - x0[..., 1]
    np.testing.assert_allclose(dy, 100.0 * 1e-4 * 20 * 21 / 2 * np.ones_like(dy), rtol=0.02)


def test_masked_particles_are_untouched_and_their_links_ignored():
    w = world_for(load_scene("tear", res=32, tear_threshold=0.0))
    act = w.cloth.active.to_numpy().astype(bool)
    assert 0 < (~act).sum() < act.size * 0.5                   # the mask cuts real holes
    # move the masked particles far away: if any link to them were used, the cloth would be dragged along
    x = w.cloth.x.to_numpy()
    x[~act] += np.array([5.0, 5.0, 5.0], np.float32)
    w.cloth.x.from_numpy(x)
    w.cloth.x_prev.from_numpy(x)
    w.advance(40)
    x1 = w.cloth.x.to_numpy()
    np.testing.assert_array_equal(x1[~act], x[~act])
    assert np.abs(x1[act] - w.cloth.x_init_np[act]).max() < 1.0
    on = w.cloth.link_on.to_numpy()
    offs = w.cloth.dirs.to_numpy()
    for d in range(6):
        a, b = offs[d]
        for i, j in zip(*np.nonzero(on[d])):
            assert act[i, j] and act[i + a, j + b]
    # holes off: every particle simulated again
    w.set_holes(False)
    assert w.cloth.active.to_numpy().all()


def test_a_torn_link_stays_torn():
    w = world_for(load_scene("hang", res=12, tear_threshold=0.2))
    right = [i * 12 + 11 for i in range(12)]                   # particles of the top edge j = 11
    x = w.cloth.x.to_numpy().reshape(-1, 3)
    w.grab(right[6:], x[right[6:]] + np.array([1.5, 0, 0], np.float32))   # rip the top edge apart sideways
    w.advance(5)
    torn = w.cloth.torn.to_numpy()
    assert torn[0].sum() >= 1
    hi, hj = np.argwhere(torn[0] == 1)[0]
    w.release()
    w.grab(right[6:], x[right[6:]])                           # bring it back: the link is short again
    w.advance(30)
    w.release()
    w.advance(30)
    t2 = w.cloth.torn.to_numpy()
    assert np.all(t2[torn == 1] == 1)                         # nothing mends
    assert w.cloth.link_on.to_numpy()[0, hi, hj] == 0
    qa = w.cloth.quad_alive.to_numpy()
    if hj <= 10:
        assert qa[hi, hj] == 0                                # the quads on both sides of it are not drawn
    if hj >= 1:
        assert qa[hi, hj - 1] == 0
    # the shear links across a torn stretch link broke with it
    sh = t2[2:4]
    assert sh.sum() >= 1



def test_the_one_launch_tear_check_breaks_exactly_what_the_parallel_one_does():
    """sim/tearing.py: the serial check (detection + crossing in one launch, the grids that step serially) and
    the parallel pair of kernels break the same stretch links, the same shear/bend links across them and leave
    the same quads alive, on the same overstretched state; and on the next check nothing more breaks."""
    from clothlab.sim.tearing import Tearing

    w = world_for(load_scene("hang", res=12))
    c = w.cloth
    x = c.x.to_numpy()
    rng = np.random.default_rng(3)
    x[6:, :] += np.array([0.06, 0.0, 0.0], np.float32)                # a vertical rip: row links i = 5 -> 6 stretch
    x += rng.normal(0.0, 0.002, x.shape).astype(np.float32)
    out = {}
    for serial in (True, False):
        c.reset()
        c.x.from_numpy(x)
        tear = Tearing(c)
        n = tear.apply(0.2, serial=serial)
        again = tear.apply(0.2, serial=serial)
        out[serial] = (n, again, c.torn.to_numpy().copy(), c.link_on.to_numpy().copy(), c.quad_alive.to_numpy().copy())
    (n1, a1, t1, l1, q1), (n2, a2, t2, l2, q2) = out[True], out[False]
    spacing = c.rest_spacing
    assert n1 == n2 == 12 and 0.06 / spacing > 0.3                 # every row link across the rip, nothing else
    assert int(t1[0, 5].sum()) == 12 and int(t1[0].sum()) == 12 and int(t1[1].sum()) == 0
    assert a1 == a2 == 0
    assert np.array_equal(t1, t2) and np.array_equal(l1, l2) and np.array_equal(q1, q2)
    assert t1[2:4].sum() > 0 and not q1[5].any() and q1[4].all() and q1[6].all()   # shear links across it broke too

def test_self_collision_keeps_two_layers_apart():
    nx, ny = 12, 12
    h = 0.05
    results = {}
    for on in (False, True):
        w = make_world(nx=nx, ny=ny, size=(0.55, 0.55), center=(0, 0.0, 0), colliders=[Plane(0.0)],
                       self_collision=on, thickness=h, collision_tolerance=0.0)
        mask = np.ones((ny, nx), np.float32)
        mask[ny - 1 - 6, :] = 0.0                             # row j = 6 leaves: two separate layers
        w.set_mask(mask)
        x = w.cloth.x.to_numpy()
        # fold: rows j = 7..11 mirrored on top of rows 5..1, 0.2 h above them
        for j in range(7, ny):
            x[:, j] = x[:, 12 - j] + np.array([0, 0.2 * h, 0], np.float32)
        x[:, :6, 1] = 0.0
        w.cloth.x.from_numpy(x)
        w.cloth.x_prev.from_numpy(x)
        w.advance(40)
        x = w.cloth.x.to_numpy()
        top, bottom = x[:, 7:], x[:, 5:0:-1]
        results[on] = float(np.linalg.norm(top - bottom, axis=-1).min())
    assert results[True] >= 0.9 * h
    assert results[False] < 0.5 * h                          # without it the top layer sinks into the bottom one


_DRAPE_BUZZ = ("known limit (docs/simulation.md, 'Why a cloth lying on a collider keeps moving'): the link passes "
               "fight on the contact patch by more than friction holds in a substep; at 64² that drives the free skirt "
               "(0.1 m/s), at 128² the patch rings at period two substeps (~1 m/s)")
_RIM_BUZZ = ("known limit (docs/simulation.md, 'A cloth over an edge'): the cloth hanging over the rim keeps moving "
             "(0.3-1 m/s after 8 s) with the scene's compliance as with rigid links")


def _limit(why, slow=False):
    """The marks of a size that does not come to rest yet (a strict xfail; 128²: also slow)."""
    return [pytest.mark.xfail(strict=True, reason=why)] + ([pytest.mark.slow] if slow else [])


@pytest.mark.parametrize("name,res", [
    ("drape", 32), pytest.param("drape", 64, marks=_limit(_DRAPE_BUZZ)),
    pytest.param("drape", 128, marks=_limit(_DRAPE_BUZZ, slow=True)),
    ("terrain", 32), pytest.param("terrain", 64, marks=_limit(_DRAPE_BUZZ)),
    pytest.param("terrain", 128, marks=_limit(_DRAPE_BUZZ, slow=True)),
    ("box", 32), ("box", 64), pytest.param("box", 128, marks=_limit(_RIM_BUZZ, slow=True)),
    ("cylinder", 32), pytest.param("cylinder", 64, marks=_limit(_RIM_BUZZ)),
    pytest.param("cylinder", 128, marks=_limit(_RIM_BUZZ, slow=True)),
])
def test_a_cloth_on_a_collider_comes_to_rest_at_the_scene_settings(name, res):
    """A cloth dropped onto a collider at its scene's settings (the defaults; box and cylinder: their compliance):
    after 8 s max speed <= 0.05 m/s, mean stretch <= 1 %, every particle clear of every collider. The sizes
    that do not come to rest are strict xfails: they fail once they pass."""
    w = world_for(load_scene(name, res=res))
    w.advance(800)                                            # 8 s at 100 Hz
    m = w.metrics()
    assert m["finite"] and m["max_speed"] <= 0.05 and m["stretch_mean_pct"] <= 1.0, m
    assert clear_of(w.colliders, w.positions(), 0.0)


def test_tear_comes_to_rest_and_wind_stays_bounded_at_64():
    """Default solver at 64²: the tear scene tears, then hangs still within 5 s; the wind scene never rests (the
    wind keeps pushing) but stays finite, attached and slower than an explosion."""
    w = world_for(load_scene("tear", res=64))
    w.advance(500)
    m = w.metrics()
    assert m["finite"] and m["torn_links"] > 0, m
    assert m["max_speed"] < 0.05, m
    w = world_for(load_scene("wind", res=64))
    x0 = w.cloth.x.to_numpy()
    reach = float(np.linalg.norm(x0[0, 0] - x0[-1, -1]))     # the cloth's diagonal
    worst = 0.0
    for _ in range(5):
        w.advance(100)
        m = w.metrics()
        assert m["finite"], m
        worst = max(worst, m["max_speed"])
    x = w.cloth.x.to_numpy().reshape(-1, 3)
    pins = x0.reshape(-1, 3)[w.pins]
    assert np.linalg.norm(x[:, None] - pins[None], axis=-1).min(1).max() <= reach * 1.05
    assert worst < 20.0, worst

def test_explicit_euler_explodes_above_its_limit_while_verlet_stays_bounded():
    res = 12
    m = 1.0 / (res * res)                                     # SimParams.mass = 1 kg spread over the particles
    dt = 0.01
    k_unstable = 16.0 * m / dt ** 2                          # dt = 4 sqrt(m/k) > 2 sqrt(m/k): above the limit
    k_stable = 0.1 * m / dt ** 2                             # below even the stiffest mode's limit
    out = {}
    for name, kw in {"explode": dict(solver="explicit", spring_k=k_unstable),
                     "explicit_ok": dict(solver="explicit", spring_k=k_stable),
                     "verlet": dict()}.items():
        w = world_for(load_scene("hang", res=res, **kw))
        w.advance(300)
        x = w.cloth.x.to_numpy()
        out[name] = (bool(np.isfinite(x).all()), float(np.nanmax(np.abs(np.where(np.isfinite(x), x, np.inf)))))
    assert dt > 2 * math.sqrt(m / k_unstable) and dt < 2 * math.sqrt(m / (24 * k_stable))
    assert (not out["explode"][0]) or out["explode"][1] > 1e3, out
    assert out["explicit_ok"][0] and out["explicit_ok"][1] < 100, out
    assert out["verlet"][0] and out["verlet"][1] < 3.0, out
