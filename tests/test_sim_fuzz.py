"""Seeded fuzz: random scenes, parameters and abuse (dt up to 0.1 s, 10 m grab teleports, wind up to 100,
everything pinned, coincident particles, starting inside the sphere or under the terrain, all masked):
positions must stay finite and bounded. Worlds are reused per grid size, so scenarios cost only steps."""
import numpy as np
import pytest

from clothlab.sim.colliders import Box, Cylinder, Plane, Sphere, Terrain, terrain_model
from clothlab.sim.params import SimParams
from clothlab.sim.scene import ClothSpec, Scene
from sim_helpers import world_for

BOUND = 1e4   # metres: "bounded" = no particle flung to infinity
TERRAIN = Terrain(np.random.default_rng(9).uniform(0, 1, (8, 8)).astype(np.float32),
                  terrain_model((-1.5, -0.2, -1.5), (3.0, 0.6, 3.0)))


def _scenario(rng, nx, ny):
    p = SimParams(
        solver=str(rng.choice(["gauss-seidel", "jacobi", "xpbd"])),
        iterations=int(rng.integers(1, 5)), substeps=int(rng.integers(1, 4)),
        rate=float(rng.choice([10.0, 30.0, 60.0, 100.0, 240.0])),          # dt up to 0.1 s
        damping=float(rng.uniform(0.9, 1.0)), bend_distance=int(rng.choice([2, 4, 6])),
        extra_ring=bool(rng.random() < 0.3), self_collision=bool(rng.random() < 0.3),
        tear_threshold=float(rng.choice([0.0, 0.0, 0.05, 0.5])), compliance=float(rng.choice([0.0, 1e-4])),
        direct_chains=bool(rng.random() < 0.7), friction=float(rng.uniform(0, 1)),
        wind_strength=float(rng.uniform(-100, 100)), wind_direction=tuple(rng.normal(size=3)),
    )
    cols = [Plane(float(rng.uniform(-1, 0.5)))]
    if rng.random() < 0.6:
        cols.append(Sphere(tuple(rng.uniform(-0.5, 0.5, 3)), float(rng.uniform(0.05, 1.0))))
    if rng.random() < 0.4:
        cols.append(TERRAIN)
    if rng.random() < 0.3:
        lo = rng.uniform(-1, 0.5, 3)
        cols.append(Box(tuple(lo), tuple(lo + rng.uniform(0.1, 1, 3))))
    if rng.random() < 0.3:
        cols.append(Cylinder(tuple(rng.uniform(-0.5, 0.5, 3)), float(rng.uniform(0.05, 0.5)), float(rng.uniform(0.1, 1))))
    size = tuple(rng.uniform(0.2, 3.0, 2))
    cloth = ClothSpec(nx=nx, ny=ny, size=size, center=tuple(rng.uniform(-0.5, 1.0, 3)),
                      plane=str(rng.choice(["xz", "xy"])), jitter=float(rng.choice([0.0, 0.01])))
    return Scene(name="fuzz", cloth=cloth, params=p, colliders=cols, seed=int(rng.integers(1 << 30)))


def _run(seed, nx, ny, steps=6):
    rng = np.random.default_rng(seed)
    w = world_for(_scenario(rng, nx, ny))
    c, n = w.cloth, nx * ny
    abuse = rng.integers(0, 7)
    if abuse == 0:                                           # everything pinned
        w.set_pins(range(n))
    elif abuse == 1:                                         # coincident particles: zero rest lengths
        x = np.zeros((nx, ny, 3), np.float32) + rng.uniform(-1, 1, 3).astype(np.float32)
        c.set_rest_shape(x)
        c.x.from_numpy(x)
        c.x_prev.from_numpy(x)
    elif abuse == 2:                                         # every particle masked
        w.set_mask(np.zeros((4, 4), np.float32))
    elif abuse == 3:                                         # random holes
        w.set_mask((rng.random((9, 9)) > 0.3).astype(np.float32))
    elif abuse == 4:                                         # start inside the sphere / under the terrain
        x = rng.uniform(-0.3, 0.3, (nx, ny, 3)).astype(np.float32) + np.array([0, -0.3, 0], np.float32)
        c.x.from_numpy(x)
        c.x_prev.from_numpy(x)
    else:
        w.set_pins(rng.choice(n, size=int(rng.integers(0, 4)), replace=False))
    for s in range(steps):
        r = rng.random()
        if r < 0.25:                                         # grab teleporting up to 10 m
            ids = rng.choice(n, size=int(rng.integers(1, min(n, 6))), replace=False)
            w.grab(ids, rng.uniform(-10, 10, (len(ids), 3)))
        elif r < 0.35:
            w.move_grab(rng.uniform(-10, 10, (1, 3)))
        elif r < 0.45:
            w.release()
        elif r < 0.5:
            w.set_params(bend_distance=int(rng.choice([2, 4])), extra_ring=bool(rng.random() < 0.5))
        w.step()
    x = c.x.to_numpy()
    assert np.isfinite(x).all(), f"seed {seed}: non-finite positions"
    assert np.abs(x).max() < BOUND, f"seed {seed}: |x| = {np.abs(x).max()}"
    m = w.metrics()
    assert m["finite"] and (m["max_speed"] is not None)


def test_fuzz_default_suite():
    for seed in range(100):                                  # 100 scenarios on one (non-square) grid: one JIT
        _run(seed, 6, 7)


@pytest.mark.slow
def test_fuzz_long():
    for seed in range(1000, 4000):
        _run(seed, *((6, 7) if seed % 3 else (12, 5)), steps=20)
