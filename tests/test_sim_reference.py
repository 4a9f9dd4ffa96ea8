"""The fast step (World.step: sim/solver.py, sim/gauss_seidel.py) held to the plain reference of algorithm 3.1
(sim/reference.py).

Where the fast path projects link by link (direct_chains off) it runs the reference's operations in the
reference's order, so the two agree to float32 round-off after 20 steps, Gauss-Seidel and XPBD: max |dx| <= 1e-5 m
hanging from two pins in the wind (to the bit on x86-64 today), <= 3e-5 m draped over a sphere onto the ground (the
fast collision pass is vector code, whose sphere contact may round its last bit differently, sim/colliders.py
project_flat, and sliding contact with friction carries such a bit on). Where it solves the stretch
chains directly (the default) the order differs; then both obey the same physics: free fall as Verlet's closed
form, pinned particles exactly in place, a constraint error no larger than the reference's.
"""
import dataclasses

import numpy as np
import pytest

from clothlab.sim.colliders import Plane, Sphere
from clothlab.sim.reference import ClothState, constraint_error, reference_step, reference_steps
from sim_helpers import make_world

N = 12
STEPS = 20
TOL = 1e-5                      # m: float32 round-off over STEPS steps of a 12 x 12 cloth
TOL_CONTACT = 3e-5              # m: the same, in sliding contact with a sphere
PINS = {"corners": ["top-left", "top-right"]}
HANGING = dict(pins=PINS, plane="xy", wind_strength=3.0, wind_direction=(0.3, 0.0, -1.0))
DRAPE = dict(colliders=[Plane(0.0), Sphere((0.0, 0.6, 0.0), 0.3)], center=(0.05, 0.95, 0.02))
EXACT = dict(tethers=False, direct_chains=False)       # the settings whose order the fast path matches


def run_both(steps, **kw):
    """(fast positions after `steps` World.step calls, the start state, the world) from the same start."""
    w = make_world(nx=N, ny=N, **kw)
    s0 = ClothState.of(w.cloth)
    for _ in range(steps):
        w.step()
    return w.cloth.x.to_numpy(), s0, w


@pytest.mark.parametrize("scene", ["hanging", "drape"])
@pytest.mark.parametrize("solver", [dict(solver="gauss-seidel", iterations=2),
                                    dict(solver="xpbd", substeps=3, compliance=1e-5)])
def test_fast_step_equals_reference(scene, solver):
    kw = dict(HANGING if scene == "hanging" else DRAPE, **EXACT, **solver)
    x, s0, w = run_both(STEPS, **kw)
    ref = reference_steps(s0, w.params, w.colliders, STEPS)
    assert np.abs(x - s0.x).max() > 0.05                  # the cloth really moved
    assert np.abs(x - ref.x).max() <= (TOL if scene == "hanging" else TOL_CONTACT)
    assert np.abs(w.cloth.normal.to_numpy() - ref.normal).max() <= 1e-3
    assert constraint_error(ref) == pytest.approx(w.constraint_error(), rel=1e-3, abs=1e-9)
    if scene == "drape":                                  # it reached the sphere: the collision phase counts
        d = np.linalg.norm(ref.x - np.array([0.0, 0.6, 0.0]), axis=-1)
        assert d.min() == pytest.approx(0.3 + w.params.collision_tolerance, abs=2e-3)


@pytest.mark.parametrize("phase", ["relaxation", "collisions", "wind"])
def test_reference_without_a_phase_differs(phase):
    """The comparison can fail: the reference with one phase taken out is far from the fast step."""
    scene = DRAPE if phase == "collisions" else HANGING
    x, s0, w = run_both(STEPS, **scene, **EXACT, solver="gauss-seidel")
    params, colliders, state = w.params, w.colliders, s0
    if phase == "relaxation":
        state = dataclasses.replace(s0, link_on=np.zeros_like(s0.link_on))
    elif phase == "collisions":
        colliders = []
    else:
        params = dataclasses.replace(params, wind_strength=0.0)
    ref = reference_steps(state, params, colliders, STEPS)
    assert np.abs(x - ref.x).max() > 1e-3


@pytest.mark.parametrize("solver", ["gauss-seidel", "xpbd"])
def test_free_fall_is_verlet_closed_form(solver):
    """No links stretched, no damping: every particle falls g dt_s^2 n (n + 1) / 2 after n substeps of dt_s,
    which tends to g t^2 / 2; the fast step (direct chains) and the reference alike."""
    steps = 30
    x, s0, w = run_both(steps, solver=solver, damping=1.0)
    p = w.params
    nsub = p.substeps if solver == "xpbd" else 1
    n, dts = steps * nsub, p.dt / nsub
    drop = -9.81 * dts * dts * n * (n + 1) / 2
    ref = reference_steps(s0, p, [], steps)
    for got in (x, ref.x):
        assert np.abs(got[..., 1] - s0.x[..., 1] - drop).max() <= 1e-4
        assert np.abs(got[..., [0, 2]] - s0.x[..., [0, 2]]).max() <= 1e-5
    t = steps * p.dt
    assert abs(drop + 9.81 * t * t / 2) <= 9.81 * t * dts      # Verlet's sum vs 1/2 g t^2: O(dt)


@pytest.mark.parametrize("solver", ["gauss-seidel", "xpbd"])
def test_direct_chains_hold_the_same_physics(solver):
    """With the stretch chains solved directly the order is not the reference's; pins stay exactly put in both,
    the cloth sags the same way, and the direct solve leaves no more constraint error than link-by-link."""
    steps = 60
    x, s0, w = run_both(steps, pins=PINS, plane="xy", tethers=False, direct_chains=True, solver=solver)
    ref = reference_steps(s0, w.params, w.colliders, steps)
    pinned = s0.inv_mass == 0
    assert pinned.sum() == 2
    assert np.array_equal(x[pinned], s0.x[pinned]) and np.array_equal(ref.x[pinned], s0.x[pinned])
    sag_fast, sag_ref = s0.x[..., 1].mean() - x[..., 1].mean(), s0.x[..., 1].mean() - ref.x[..., 1].mean()
    assert 0 < sag_fast <= sag_ref + 1e-4                 # the stiffer solve sags less, never more
    assert np.abs(x - ref.x).max() < 0.1                  # the same shape, within the stretch difference
    assert w.constraint_error() <= constraint_error(ref) * 1.05


def test_reference_refuses_what_it_leaves_out():
    x, s0, w = run_both(0, pins=PINS, solver="gauss-seidel")          # tethers on by default
    with pytest.raises(ValueError, match="tethers"):
        reference_step(s0, w.params)
    p = dataclasses.replace(w.params, tethers=False)
    for bad in (dict(solver="jacobi"), dict(tear_threshold=0.5), dict(self_collision=True)):
        with pytest.raises(ValueError):
            reference_step(s0, dataclasses.replace(p, **bad))
    with pytest.raises(ValueError, match="colliders"):
        reference_step(s0, p, [Plane(0.0), Plane(1.0)])
    out = reference_step(s0, p)
    assert not np.array_equal(out.x, s0.x) and np.array_equal(ClothState.of(w.cloth).x, s0.x)   # a new state
