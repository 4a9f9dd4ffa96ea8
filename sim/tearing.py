"""Dynamic tearing (docs/theory.md "Holes and tears", fig. 2.14): a stretch link whose stretch l/l0 - 1 exceeds the
threshold breaks for good; every shear / bend / ring link that spans the broken one breaks with it, so the
tear opens instead of being held shut by the longer links. cloth.quad_alive follows for the renderer.

"Spans": a horizontal stretch link (a, b)-(a+1, b) is crossed by every link whose i-range covers
[a, a+1] and whose j-range contains b (the two diagonals of both adjacent quads, the bend links of that
row over it, ring links over it); likewise for vertical ones with i and j swapped.

The check runs once per fixed step, after the step. Grids that step on one thread (sim/solver.py
`serial_step_kernel`) check inside the step kernel, after each step (`serial_check`): a launch of its own and
reading its count back cost more than the check itself (docs/performance.md), and with
the check inside, World.advance runs a tearing scene's steps in one launch too. The parallel plan checks in
two parallel kernels after the step kernel (`Tearing.apply`).
"""
import taichi as ti

from .cloth import NDIR


@ti.func
def _overstretched(c: ti.template(), s: ti.template(), i, j, thr):
    """1 if stretch link s (0: along i, 1: along j) of (i, j) is on and longer than (1 + thr) times its rest
    length (squared lengths: no square root)."""
    q = c.x[i + 1 - s, j + s] - c.x[i, j]
    lim = (1.0 + thr) * c.rest[s, i, j]
    return ti.select((c.link_on[s, i, j] == 1) & (lim > 0.0) & (q.norm_sqr() > lim * lim), 1, 0)


@ti.func
def _count(c: ti.template(), thr):
    """How many stretch links are overstretched now. Loads and a sum only, so LLVM vectorizes it; the links
    are marked broken by a second pass, which runs only when this finds any (stores keep that loop scalar)."""
    n = 0
    for s in ti.static(range(2)):
        for i in range(c.nx - 1 + s):
            for j in range(c.ny - s):
                n += _overstretched(c, s, i, j, thr)
    return n


@ti.func
def _detect_link(c: ti.template(), s: ti.template(), i, j, thr):
    """Break stretch link s of (i, j) if overstretched; just_torn is zero on entry (cleared after the crossing
    pass)."""
    if _overstretched(c, s, i, j, thr) == 1:
        c.torn[s, i, j] = 1
        c.link_on[s, i, j] = 0
        c.just_torn[s, i, j] = 1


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


@ti.func
def _detect_all(c: ti.template(), thr):
    n = 0
    for s in ti.static(range(2)):
        for i, j in ti.ndrange(c.nx - 1 + s, c.ny - s):
            n += _overstretched(c, s, i, j, thr)
    if n > 0:
        for s in ti.static(range(2)):
            for i, j in ti.ndrange(c.nx - 1 + s, c.ny - s):
                _detect_link(c, s, i, j, thr)
    return n


@ti.func
def _cross_all(c: ti.template(), ndir: ti.template()):
    for d, i, j in c.rest:
        _cross_link(c, ndir, d, i, j)
    for i, j in c.quad_alive:
        c.quad_alive[i, j] = c.quad_ok(i, j)
    for s, i, j in c.just_torn:           # zero again for the next check
        c.just_torn[s, i, j] = 0


@ti.func
def serial_check(c: ti.template(), ndir: ti.template(), thr):
    """The whole check on the calling thread (inside a serial loop): count, and only if a link broke, mark,
    cross and clear. Returns how many stretch links broke. The serial step kernel (sim/solver.py) runs it after
    each step when tearing is on, so a tearing step is one launch too."""
    n = _count(c, thr)
    if n > 0:
        for s in ti.static(range(2)):
            for i in range(c.nx - 1 + s):
                for j in range(c.ny - s):
                    _detect_link(c, s, i, j, thr)
        for d in range(NDIR):
            for i in range(c.nx):
                for j in range(c.ny):
                    _cross_link(c, ndir, d, i, j)
        for i in range(c.quad_alive.shape[0]):
            for j in range(c.quad_alive.shape[1]):
                c.quad_alive[i, j] = c.quad_ok(i, j)
        for s in range(2):
            for i in range(c.nx):
                for j in range(c.ny):
                    c.just_torn[s, i, j] = 0
    return n


@ti.func
def _serial_body(c: ti.template(), ndir: ti.template(), count: ti.template(), thr):
    """serial_check in a launch of its own; count[None] = breaks."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        count[None] = serial_check(c, ndir, thr)


def _kernels(c, ndir, count):
    """The check's kernels, closed over the cloth's fields: a template argument holding the cloth costs Python time
    of Python per launch here (Taichi walks the object to key the instantiation), more than the check itself."""
    @ti.kernel
    def detect(thr: ti.f32) -> ti.i32:
        return _detect_all(c, thr)

    @ti.kernel
    def cross():
        _cross_all(c, ndir)

    @ti.kernel
    def serial(thr: ti.f32):
        _serial_body(c, ndir, count, thr)

    return detect, cross, serial


class Tearing:
    """Tearing (section 3.6): stretch links strained past a threshold break, with the links across them."""

    def __init__(self, cloth):
        self.cloth = cloth
        self.count = ti.field(ti.i32, shape=())
        self._k = {}

    def apply(self, threshold: float, serial: bool = False) -> int:
        """Break overstretched stretch links (and the links across them); returns how many stretch links broke.
        serial: check on the calling thread in one launch (the grids that step serially)."""
        ndir = NDIR if self.cloth.extra_ring else 6
        if ndir not in self._k:
            self._k[ndir] = _kernels(self.cloth, ndir, self.count)
        detect, cross, one_launch = self._k[ndir]
        if serial:
            one_launch(float(threshold))
            return int(self.count[None])
        n = int(detect(float(threshold)))
        if n:
            cross()
        return n
