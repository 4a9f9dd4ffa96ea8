"""Self-collision (the thesis's future work, docs/theory.md): particle-particle separation with a spatial hash that is
rebuilt every step. Two particles closer than h = min(thickness, rest spacing) are pushed apart to h; as
h never exceeds a link's rest length, this never fights the distance constraints.

Hash build = counting sort: count per cell (atomic increments — the only atomics in the simulator, on
integers), an exclusive prefix sum, then a scatter. The separation is a Jacobi gather per particle over
the 27 neighbouring cells (no atomics on positions) followed by an apply loop.
"""
import taichi as ti


@ti.func
def _cell(p, inv_h):
    q = ti.math.clamp(p * inv_h, -1.0e6, 1.0e6)     # far-away particles must not overflow the cast
    return ti.Vector([ti.cast(ti.floor(q[0]), ti.i32), ti.cast(ti.floor(q[1]), ti.i32),
                      ti.cast(ti.floor(q[2]), ti.i32)])


@ti.func
def _hash(cell, mask):
    return ((cell[0] * 73856093) ^ (cell[1] * 19349663) ^ (cell[2] * 83492791)) & mask


@ti.data_oriented
class SelfCollision:
    """Cloth-cloth separation: particles closer than h = min(thickness, rest spacing) that are not grid
    neighbours are pushed apart, found through a spatial hash of cell size h (build, then separate)."""

    def __init__(self, cloth):
        self.cloth = cloth
        n = cloth.nx * cloth.ny
        size = 1
        while size < 2 * n:
            size *= 2
        self.table = size
        self.cell_start = ti.field(ti.i32, shape=size + 1)
        self.cell_count = ti.field(ti.i32, shape=size)
        self.sorted_ids = ti.field(ti.i32, shape=n)
        self.h = 0.0

    def build(self, thickness: float):
        """Rebuild the hash for this step (cell size = collision distance h)."""
        self.h = min(float(thickness), float(self.cloth.rest_spacing))
        if self.h > 1e-9:
            self._build(1.0 / self.h)

    def separate(self):
        """One separation pass (run after each relaxation iteration, before the collider pass)."""
        if self.h > 1e-9:
            self._separate(self.h, 1.0 / self.h)

    def apply(self, thickness: float):
        """build(thickness), then one separate() pass."""
        self.build(thickness)
        self.separate()

    @ti.kernel
    def _build(self, inv_h: ti.f32):
        c = self.cloth
        ny = c.x.shape[1]
        mask = self.table - 1
        for k in self.cell_count:
            self.cell_count[k] = 0
        for i, j in c.x:
            if c.active[i, j] == 1:
                ti.atomic_add(self.cell_count[_hash(_cell(c.x[i, j], inv_h), mask)], 1)
        ti.loop_config(serialize=True)
        for k in range(1):                     # exclusive prefix sum (serial: table is ~2 x particles)
            acc = 0
            for m in range(self.table):
                self.cell_start[m] = acc
                acc += self.cell_count[m]
            self.cell_start[self.table] = acc
        for k in self.cell_count:
            self.cell_count[k] = 0
        for i, j in c.x:
            if c.active[i, j] == 1:
                hsh = _hash(_cell(c.x[i, j], inv_h), mask)
                slot = self.cell_start[hsh] + ti.atomic_add(self.cell_count[hsh], 1)
                self.sorted_ids[slot] = i * ny + j

    @ti.kernel
    def _separate(self, h: ti.f32, inv_h: ti.f32):
        c = self.cloth
        ny = c.x.shape[1]
        mask = self.table - 1
        for i, j in c.x:
            acc = ti.Vector([0.0, 0.0, 0.0])
            cnt = 0
            if c.active[i, j] == 1 and c.inv_mass[i, j] > 0.0:
                p = c.x[i, j]
                base = _cell(p, inv_h)
                me = i * ny + j
                for dx, dy, dz in ti.static(ti.ndrange((-1, 2), (-1, 2), (-1, 2))):
                    hsh = _hash(base + ti.Vector([dx, dy, dz]), mask)
                    for s in range(self.cell_start[hsh], self.cell_start[hsh + 1]):
                        q = self.sorted_ids[s]
                        if q != me:
                            d = p - c.x[q // ny, q % ny]
                            l = d.norm()
                            if l < h:
                                # each side of the pair moves half the overlap (a pinned partner: all of it)
                                share = 0.5 if c.inv_mass[q // ny, q % ny] > 0.0 else 1.0
                                nrm = ti.Vector([0.0, 1.0, 0.0])
                                if l > 1e-9:
                                    nrm = d / l
                                elif me < q:
                                    nrm = ti.Vector([0.0, -1.0, 0.0])
                                acc += share * (h - l) * nrm
                                cnt += 1
            c.delta[i, j] = acc / ti.max(cnt, 1)
        for i, j in c.x:
            c.x[i, j] += c.delta[i, j]
