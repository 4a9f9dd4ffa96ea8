"""Dynamic tearing (docs/theory.md "Holes and tears", fig. 2.14): a stretch link whose stretch l/l0 - 1 exceeds the
threshold breaks for good; every shear / bend / ring link that spans the broken one breaks with it, so the
tear opens instead of being held shut by the longer links. cloth.quad_alive follows for the renderer.

"Spans": a horizontal stretch link (a, b)-(a+1, b) is crossed by every link whose i-range covers
[a, a+1] and whose j-range contains b (the two diagonals of both adjacent quads, the bend links of that
row over it, ring links over it); likewise for vertical ones with i and j swapped.
"""
import taichi as ti

from sim.cloth import NDIR


@ti.kernel
def _detect(c: ti.template(), thr: ti.f32) -> ti.i32:
    n = 0
    for s, i, j in c.just_torn:
        c.just_torn[s, i, j] = 0
        if c.link_on[s, i, j] == 1:
            o = c.dirs[s]
            l = (c.x[i + o[0], j + o[1]] - c.x[i, j]).norm()
            l0 = c.rest[s, i, j]
            if l0 > 0.0 and l > (1.0 + thr) * l0:
                c.torn[s, i, j] = 1
                c.link_on[s, i, j] = 0
                c.just_torn[s, i, j] = 1
                n += 1
    return n


@ti.kernel
def _cross(c: ti.template(), ndir: ti.template()):
    nx, ny = c.x.shape[0], c.x.shape[1]
    for d, i, j in c.rest:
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
    for i, j in c.quad_alive:
        c.quad_alive[i, j] = c._quad_ok(i, j)


class Tearing:
    def __init__(self, cloth):
        self.cloth = cloth

    def apply(self, threshold: float) -> int:
        """Break overstretched stretch links (and the links across them); returns how many stretch links broke."""
        n = int(_detect(self.cloth, float(threshold)))
        if n:
            _cross(self.cloth, NDIR if self.cloth.extra_ring else 6)
        return n
