"""Soak (slow): 100,000 fixed steps of the tear and the wind scenes with a scripted drag every 3 simulated
seconds. Every value stays finite, the energy stays bounded (no growth from the first tenth of the run to
the last), the torn count only grows, and the process's memory does not grow.

    .venv/bin/python -m pytest -m slow tests/test_soak.py -s     # prints the figures docs/contracts.md quotes
"""
import json
import os

import numpy as np
import pytest

from clothlab.app.scene.scene_file import load_scene
from clothlab.sim.world import World

STEPS = 100_000
CHUNK = 100             # steps between checks
DRAG_EVERY = 300        # 3 s at 100 steps/s
DRAG_STEPS = 100        # held for 1 s: pulled out over the first half, then held


def rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def energy_per_kg(world, x, x_prev):
    """Kinetic + potential energy per kg of the active particles (Verlet velocity of the last substep)."""
    p = world.params
    dt = p.dt / (p.substeps if p.solver == "xpbd" else 1)
    act = world.cloth.active.to_numpy().astype(bool)
    v = (x - x_prev)[act] / dt
    g = np.asarray(p.gravity, float)
    return float(np.mean(0.5 * np.sum(v * v, axis=-1) - x[act] @ g))


def soak(name):
    scene = load_scene(name, res=32)                # the size docs/contracts.md quotes
    world = World(scene, arch="cpu")
    nx, ny = scene.cloth.nx, scene.cloth.ny
    grab_id = (nx // 2) * ny + 0                  # the middle of the free (bottom) edge
    pull = np.array([0.35, 0.25, 0.45], np.float32)
    energies, torn, rss = [], [], []
    max_speed = 0.0
    start = None
    for k in range(0, STEPS, CHUNK):
        for s in range(k, k + CHUNK, 10):
            phase = s % DRAG_EVERY
            if phase == 0:
                start = world.cloth.x.to_numpy().reshape(-1, 3)[grab_id].copy()
                if np.isfinite(start).all():
                    world.grab([grab_id], start[None])
            elif phase < DRAG_STEPS and start is not None:
                world.move_grab((start + pull * min(1.0, 2.0 * phase / DRAG_STEPS))[None])
            elif phase == DRAG_STEPS:
                world.release()
            world.advance(10)
        x = world.cloth.x.to_numpy()
        xp = world.cloth.x_prev.to_numpy()
        assert np.isfinite(x).all() and np.isfinite(xp).all(), f"{name}: non-finite at step {world.steps}"
        m = world.metrics()
        max_speed = max(max_speed, m["max_speed"])
        energies.append(energy_per_kg(world, x, xp))
        torn.append(m["torn_links"])
        if k % (STEPS // 20) == 0:
            rss.append(rss_mb())
    rss.append(rss_mb())
    e = np.asarray(energies)
    tenth = len(e) // 10
    fig = {"scene": name, "steps": int(world.steps), "sim_seconds": world.steps / world.params.rate,
           "energy_J_per_kg": {"min": float(e.min()), "max": float(e.max()),
                               "max_first_tenth": float(e[:tenth].max()), "max_last_tenth": float(e[-tenth:].max())},
           "max_speed_m_s": float(max_speed), "torn_links_end": int(torn[-1]),
           "rss_mb": {"after_first_twentieth": rss[1], "end": rss[-1], "max": max(rss[1:])},
           "wall_s": float(world.wall_s)}
    print(json.dumps(fig))
    return fig, torn, e, rss


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tear", "wind"])
def test_soak_100k_steps_with_drags(name):
    fig, torn, e, rss = soak(name)
    assert fig["steps"] == STEPS
    assert all(b >= a for a, b in zip(torn, torn[1:])), "the torn count went down"
    assert fig["max_speed_m_s"] <= load_scene(name).params.speed_limit + 1e-3
    # bounded: the last tenth never holds more energy than the first tenth's peak (+ 0.5 J/kg of slack)
    assert fig["energy_J_per_kg"]["max_last_tenth"] <= fig["energy_J_per_kg"]["max_first_tenth"] + 0.5
    # memory: no growth after the first twentieth beyond allocator noise
    assert fig["rss_mb"]["end"] - fig["rss_mb"]["after_first_twentieth"] < 32.0
    if os.environ.get("CLOTHLAB_SOAK_OUT"):
        with open(os.environ["CLOTHLAB_SOAK_OUT"], "a") as f:
            f.write(json.dumps(fig) + "\n")
