"""A free cloth that starts inside a collider is moved out the shortest way and comes to rest
(sim/unpenetrate.py): after 5 s nothing moves faster than 0.1 m/s and no particle is inside a collider."""
import numpy as np
import pytest

from clothlab.sim.colliders import Box, Cylinder, Plane, Sphere, Terrain, terrain_model
from sim_helpers import make_world


def _bump(n=33):
    u = np.linspace(-1.0, 1.0, n)
    X, Z = np.meshgrid(u, u)
    return (1.0 - 0.5 * (X ** 2 + Z ** 2)).astype(np.float32)


CASES = {
    # the drape through its sphere, just below the centre: the sheet leaves upwards and drapes over it
    "sphere": [Plane(0.0), Sphere((0.0, 1.19, 0.0), 0.5)],
    # a table top and a round table the cloth is stuck in
    "box": [Plane(0.0), Box((-0.7, 0.9, -0.7), (0.7, 1.3, 0.7))],
    "cylinder": [Plane(0.0), Cylinder((0.0, 0.9, 0.0), 0.8, 0.4)],
    # a broad hill whose top is 0.1 m above the cloth
    "terrain": [Terrain(_bump(), terrain_model((-3.0, 0.0, -3.0), (6.0, 1.3, 6.0)))],
}


def _inside(x, cols, slack=1e-3):
    n = 0
    for c in cols:
        if isinstance(c, Plane):
            n += int((x[:, 1] < c.y - slack).sum())
        elif isinstance(c, Sphere):
            n += int((np.linalg.norm(x - c.center, axis=1) < c.radius - slack).sum())
        elif isinstance(c, Box):
            n += int(np.all((x > np.array(c.lo) + slack) & (x < np.array(c.hi) - slack), axis=1).sum())
        elif isinstance(c, Cylinder):
            rho = np.hypot(x[:, 0] - c.center[0], x[:, 2] - c.center[2])
            n += int(((rho < c.radius - slack) & (x[:, 1] > c.center[1] + slack)
                      & (x[:, 1] < c.center[1] + c.height - slack)).sum())
        else:
            _, above = c.surface_y(x)
            n += int((np.nan_to_num(above, nan=1.0) < -slack).sum())
    return n


@pytest.mark.parametrize("kind", list(CASES))
def test_a_cloth_started_inside_a_collider_comes_to_rest_outside(kind):
    cols = CASES[kind]
    w = make_world(nx=32, ny=32, size=(1.6, 1.6), center=(0.0, 1.2, 0.0), colliders=cols)
    start = w.cloth.x_init_np.reshape(-1, 3)
    assert _inside(start, cols) > 0                           # the scene really starts inside
    x = w.cloth.x.to_numpy().reshape(-1, 3)
    assert _inside(x, cols) == 0                              # moved out before the first step ...
    shift = x - start
    np.testing.assert_allclose(shift, shift[:1].repeat(len(shift), 0), atol=1e-5)   # ... as a whole
    w.advance(500)
    m = w.metrics()
    assert m["finite"]
    assert m["max_speed"] <= 0.1, m
    assert _inside(w.cloth.x.to_numpy().reshape(-1, 3), cols) == 0
    assert m["stretch_mean_pct"] <= 2.0, m


def test_the_shortest_way_out_of_a_sphere():
    """A sheet just above the sphere's centre leaves upwards by r - h (plus the tolerance), not downwards."""
    w = make_world(nx=16, ny=16, size=(2.0, 2.0), center=(0.0, 1.1, 0.0),
                   colliders=[Sphere((0.0, 1.0, 0.0), 0.5)])
    x = w.cloth.x.to_numpy()
    dy = float(x[..., 1].mean() - 1.1)
    assert np.abs(x[..., [0, 2]] - w.cloth.x_init_np[..., [0, 2]]).max() < 1e-6
    # every particle outside r + tol: the one nearest the axis decides, at height 1 + sqrt((r+tol)^2 - rho^2)
    rho = np.hypot(x[..., 0], x[..., 2]).min()
    need = 1.0 + np.sqrt(0.505 ** 2 - rho ** 2) - 1.1
    assert need <= dy <= need + 0.26 * 0.5, (dy, need)
