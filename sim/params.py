"""Simulation parameters (thesis defaults, docs/theory.md chapter 3) as one dataclass.

Everything here may change between steps (the window's panel edits it): `World.set_params(**changes)`
applies a change; bend_distance / extra_ring rebuild the link set, the rest are kernel arguments.
"""
from dataclasses import dataclass, field

SOLVERS = ("gauss-seidel", "jacobi", "xpbd", "explicit")


@dataclass
class SimParams:
    """What the simulator does each step (the comments at each field say more; docs/theory.md chapter 3 the why).

    solver: "gauss-seidel", "jacobi", "xpbd" or "explicit" (SOLVERS). iterations: relaxation iterations per step
    (gauss-seidel, jacobi). substeps: xpbd Verlet substeps per fixed step. rate: fixed steps per second (dt =
    1/rate). damping: Verlet velocity factor per 1/100 s (eq. 3.14). gravity: acceleration (x, y, z) in m/s^2.
    bend_distance: grid distance of the bend links (fig. 3.4); extra_ring: the diagonal ring at that distance
    (fig. 3.8). tear_threshold: strain l/l0 - 1 above which a stretch link breaks (0 = no tearing).
    self_collision: cloth-cloth separation, at distance min(thickness, rest spacing); thickness in metres.
    compliance: xpbd compliance (m/N, 0 = rigid). spring_k: N/m per link (explicit). mass: kg of the whole cloth.
    wind_strength, wind_direction: s and r of eq. 3.5. collision_tolerance: metres kept off colliders.
    friction: Coulomb coefficient on colliders. direct_chains: rows and columns of stretch links solved exactly.
    jacobi_omega: over-relaxation of the Jacobi average. tethers: long-range attachments to pinned particles
    (off while tearing). speed_limit: m/s cap on the implied Verlet velocity. max_catchup_steps: FixedClock's
    cap per frame. serial_max_particles: grids up to this size step on one thread in one launch.
    `check_params` refuses (SimError naming the field) values the kernels cannot use.
    """
    # Solver of the distance constraints (eq. 3.3-3.4):
    #   gauss-seidel: the thesis's relaxation, links coloured into independent sets (plain stores, no atomics)
    #   jacobi:       the same projections gathered per particle (double buffered), averaged and over-relaxed
    #   xpbd:         `substeps` small Verlet steps with one coloured Gauss-Seidel pass each, compliance below
    #   explicit:     the foil: springs (eq. 3.1) + explicit Euler (eq. 3.9-3.10); explodes for dt > 2 sqrt(m/k)
    solver: str = "xpbd"
    # The thesis's 1 iteration of relaxation per 1/100 s step leaves ~3 % mean stretch on a 32x32 drape
    # (cloth hanging from a sphere is loaded along long chains). Cutting the step into 3 Verlet substeps of
    # 1 iteration each (XPBD "small steps", compliance 0 = Jakobsen's rigid rods), with the stretch links
    # projected last (sim/gauss_seidel.py `order`), is the cheapest setting reaching <= 1 % at 32², 64² and
    # 128² (0.09 / 0.15-0.18 / 0.46 %; 2 substeps: 0.17 / 0.27 / 2.8 %; Gauss-Seidel with 3 iterations:
    # 1.4 % at 64²). The thesis setting is solver="gauss-seidel", iterations=1.
    iterations: int = 1          # relaxation iterations per step (gauss-seidel, jacobi)
    substeps: int = 3            # xpbd: Verlet substeps per fixed step (1 iteration each)
    rate: float = 100.0          # fixed steps per second (60 or 100 in the CLI); dt = 1/rate
    damping: float = 0.99        # Verlet velocity factor per 1/100 s (eq. 3.14); 1 = no air resistance
    gravity: tuple = (0.0, -9.81, 0.0)
    bend_distance: int = 2       # grid distance k of the 4 bend links (fig. 3.4; 4, 6 are stiffer, fig. 3.8)
    extra_ring: bool = False     # 4 further (diagonal) links at distance k (fig. 3.8 right)
    tear_threshold: float = 0.0  # a stretch link breaks when l/l0 - 1 exceeds this (0 = tearing off)
    self_collision: bool = False
    thickness: float = 0.01      # m; self-collision distance = min(thickness, rest spacing)
    compliance: float = 0.0      # xpbd compliance alpha (m/N); 0 = rigid rods as in Jakobsen
    spring_k: float = 1000.0     # N/m per link for the explicit Euler spring integrator
    mass: float = 1.0            # kg of the whole cloth (explicit Euler and xpbd compliance need masses)
    wind_strength: float = 0.0   # s of eq. 3.5 (m/s^2)
    wind_direction: tuple = (0.0, 0.0, -1.0)  # r of eq. 3.5 (normalised when used)
    collision_tolerance: float = 0.005  # m kept between cloth and colliders (avoids z-fighting)
    friction: float = 0.5        # Coulomb coefficient mu of cloth on colliders (position-based friction)
    direct_chains: bool = True   # gauss-seidel/xpbd: solve each row/column of stretch links exactly (tridiagonal)
    jacobi_omega: float = 1.5    # over-relaxation of the averaged Jacobi update (1 = plain average)
    # Long-range attachments (sim/tethers.py): each free particle stays within its rest distance of the
    # pinned / grabbed particles. Off while tearing is on.
    tethers: bool = True
    speed_limit: float = 100.0   # m/s; caps the implied Verlet velocity so a 10 m teleport cannot fling the cloth away
    max_catchup_steps: int = 10  # FixedClock: at most this many steps per frame when behind
    # Grids up to this many particles (128²) run the whole step on one thread in one launch: on these 2
    # shared cores the thread-pool hand-off and cache traffic cost more than the second core gives
    # (measured, same process: 64² 525 vs 325 steps/s, 128² 182 vs 133, serial vs parallel).
    serial_max_particles: int = 16384

    @property
    def dt(self) -> float:
        """The fixed step in seconds, 1 / rate."""
        return 1.0 / self.rate


def check_params(p: SimParams, where: str = "sim"):
    """Raise SimError for values the kernels cannot use (used by the scene loader and the CLI)."""
    from .errors import SimError

    if p.solver not in SOLVERS:
        raise SimError(f"{where}: field 'solver' must be one of {', '.join(SOLVERS)}, got {p.solver!r}")
    checks = [
        ("iterations", p.iterations, 1, 1000), ("substeps", p.substeps, 1, 1000),
        ("rate", p.rate, 1e-3, 1e6), ("damping", p.damping, 0.0, 1.0),
        ("bend_distance", p.bend_distance, 2, 64), ("tear_threshold", p.tear_threshold, 0.0, 1e6),
        ("thickness", p.thickness, 0.0, 1e3), ("compliance", p.compliance, 0.0, 1e6),
        ("spring_k", p.spring_k, 0.0, 1e12), ("mass", p.mass, 1e-9, 1e9),
        ("wind_strength", p.wind_strength, -1e4, 1e4), ("collision_tolerance", p.collision_tolerance, 0.0, 1.0),
        ("friction", p.friction, 0.0, 10.0), ("jacobi_omega", p.jacobi_omega, 0.1, 2.0),
        ("speed_limit", p.speed_limit, 1e-3, 1e6), ("serial_max_particles", p.serial_max_particles, 0, 1 << 30), ("max_catchup_steps", p.max_catchup_steps, 1, 10000),
    ]
    for name, v, lo, hi in checks:
        if not (lo <= v <= hi):
            raise SimError(f"{where}: field {name!r} must be in [{lo}, {hi}], got {v!r}")
    for name in ("iterations", "substeps", "bend_distance", "max_catchup_steps", "serial_max_particles"):
        if int(getattr(p, name)) != getattr(p, name):
            raise SimError(f"{where}: field {name!r} must be an integer, got {getattr(p, name)!r}")
