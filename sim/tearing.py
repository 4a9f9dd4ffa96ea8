"""Dynamic tearing (docs/theory.md "Holes and tears", fig. 2.14): a stretch link whose stretch l/l0 - 1 exceeds the
threshold breaks for good; every shear / bend / ring link that spans the broken one breaks with it, so the
tear opens instead of being held shut by the longer links. cloth.quad_alive follows for the renderer.

"Spans": a horizontal stretch link (a, b)-(a+1, b) is crossed by every link whose i-range covers
[a, a+1] and whose j-range contains b (the two diagonals of both adjacent quads, the bend links of that
row over it, ring links over it); likewise for vertical ones with i and j swapped.

The check runs once per fixed step, after the step kernel. Grids that step on one thread (sim/solver.py
`serial_step_kernel`) check on that thread too, detection and crossing in one launch: a parallel loop over
the ~2 n^2 stretch links is a few microseconds of work, and the thread-pool hand-off of two parallel
launches cost more than the whole check (measured at 64²: 0.09 ms at best, ~1 ms on average on the 2 busy
cores, against ~0.03 ms serial).
"""
import taichi as ti

from sim.cloth import NDIR


@ti.func
def _detect_link(c: ti.template(), s, i, j, thr):
    """Break stretch link s of (i, j) if overstretched; returns 1 if it broke now."""
    c.just_torn[s, i, j] = 0
    out = 0
    if c.link_on[s, i, j] == 1:
        o = c.dirs[s]
        l = (c.x[i + o[0], j + o[1]] - c.x[i, j]).norm()
        l0 = c.rest[s, i, j]
        if l0 > 0.0 and l > (1.0 + thr) * l0:
            c.torn[s, i, j] = 1
            c.link_on[s, i, j] = 0
            c.just_torn[s, i, j] = 1
            out = 1
    return out


@ti.func
def _cross_link(c: ti.template(), ndir: ti.template(), d, i, j):
    """Break shear / bend / ring link d of (i, j) if it spans a stretch link that broke this step."""
    if d >= 2 and d < ndir and c.rest[d, i, j] >= 0.0 and c.torn[d, i, j] == 0:
        o = c.dirs[d]
        i0, i1 = ti.min(i, i + o[0]), ti.max(i, i + o[0])
        j0, j1 = ti.min(j, j + o[1]), ti.max(j, j + o[1])
        hit = 0
        for a in range(i0, i1):              # horizontal stretch links under the span
            for b in range(j0, j1 + 1):
                if c.just_torn[0, a, b] == 1:
                    hit = 1
        for a in range(i0, i1 + 1):          # vertical ones
            for b in range(j0, j1):
                if c.just_torn[1, a, b] == 1:
                    hit = 1
        if hit == 1:
            c.torn[d, i, j] = 1
            c.link_on[d, i, j] = 0


@ti.kernel
def _detect(c: ti.template(), thr: ti.f32) -> ti.i32:
    n = 0
    for s, i, j in c.just_torn:
        n += _detect_link(c, s, i, j, thr)
    return n


@ti.kernel
def _cross(c: ti.template(), ndir: ti.template()):
    for d, i, j in c.rest:
        _cross_link(c, ndir, d, i, j)
    for i, j in c.quad_alive:
        c.quad_alive[i, j] = c.quad_ok(i, j)


@ti.kernel
def _tear_serial(c: ti.template(), ndir: ti.template(), count: ti.template(), thr: ti.f32):
    """_detect, then (only if a link broke) _cross, on the calling thread in one launch; count[None] = breaks."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        n = 0
        for s in range(2):
            for i in range(c.nx):
                for j in range(c.ny):
                    n += _detect_link(c, s, i, j, thr)
        if n > 0:
            for d in range(NDIR):
                for i in range(c.nx):
                    for j in range(c.ny):
                        _cross_link(c, ndir, d, i, j)
            for i in range(c.quad_alive.shape[0]):
                for j in range(c.quad_alive.shape[1]):
                    c.quad_alive[i, j] = c.quad_ok(i, j)
        count[None] = n


class Tearing:
    def __init__(self, cloth):
        self.cloth = cloth
        self.count = ti.field(ti.i32, shape=())

    def apply(self, threshold: float, serial: bool = False) -> int:
        """Break overstretched stretch links (and the links across them); returns how many stretch links broke.
        serial: check on the calling thread in one launch (the grids that step serially)."""
        ndir = NDIR if self.cloth.extra_ring else 6
        if serial:
            _tear_serial(self.cloth, ndir, self.count, float(threshold))
            return int(self.count[None])
        n = int(_detect(self.cloth, float(threshold)))
        if n:
            _cross(self.cloth, ndir)
        return n
