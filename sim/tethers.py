"""Long-range attachments (tethers): every free particle is held within its rest distance of the pinned and
grabbed particles (the anchors), so a long hanging cloth cannot stretch however few passes the solver makes.

A tether is unilateral: it acts only when the particle is farther from its anchor than the rest distance L,
and then moves the particle (the anchor is kinematic, r = 0) onto the sphere of radius L around it:

    x_i <- a + L (x_i - a) / |x_i - a|        if |x_i - a| > L                                (eq. T.1)

L is the Euclidean distance of the two in the rest shape (a flat start: it never exceeds the distance along
the cloth, so a tether never holds a particle closer than the cloth would).

Tethers never pull a particle apart: two tethers of one particle, to anchors a and b (rest positions a0, b0),
act only while the anchors are no farther apart than in the rest shape (SLACK: what float rounding and a
start jitter may add),

    |a - b| <= (1 + SLACK) |a0 - b0|                                                          (eq. T.2)

Anchors pulled farther apart (a grab dragged beyond the cloth's reach from a pin) must stretch the cloth
between them whatever the tethers do; tethers to both sides would each project the particle in turn and put
all of that stretch into the links beside the grab. So neither acts, and the links alone carry the particle,
as without tethers.

Anchors are grouped into pieces (4-connected anchor particles: a clip, an edge, a grab); each free particle
is tied to the nearest anchor of each group, at most MAX_TETHERS groups (further groups share slots by
group number, so a particle is still tied to one of them). Only particles of the same connected piece of
cloth (through its stretch links: holes part pieces) are tied to an anchor. The tethers are rebuilt when the
pins, grabs, hole mask or rest shape change (`Cloth.tethers_stale`). While tearing is on they stay off (a tether
would hold a torn-off piece on an invisible thread).
"""
import numpy as np
import taichi as ti

MAX_TETHERS = 4
SLACK = 0.01        # eq. T.2: anchors up to 1 % farther apart than at rest still tie a particle to both
_DI, _DJ = (1, 0, -1, 0), (0, 1, 0, -1)     # the 4 grid neighbours


@ti.func
def _holds_with_all(q: ti.template(), r: ti.template(), tied: ti.template(), s: ti.template(), slots: ti.template()):
    """Whether tether s of a particle holds together with its others (eq. T.2): its anchor is no farther from
    each other tether's anchor than in the rest shape (with SLACK). q, r: the anchors' positions now and in the
    rest shape; tied: 1 where the slot is in use."""
    ok = tied[s] == 1
    for t in ti.static(range(slots)):
        if ti.static(t != s):
            reach = (r[s] - r[t]).norm_sqr() * ((1.0 + SLACK) * (1.0 + SLACK))
            ok = ok & ((tied[t] == 0) | ((q[s] - q[t]).norm_sqr() <= reach))
    return ok


@ti.func
def _anchors_of(c: ti.template(), i, j, slots: ti.template()):
    """The positions now and in the rest shape of the anchors of particle (i, j), and 1 for each slot in use."""
    a = [ti.max(c.tether_id[s, i, j], 0) for s in ti.static(range(slots))]
    q = [c.x[a[s] // c.ny, a[s] % c.ny] for s in ti.static(range(slots))]
    r = [c.x_rest[a[s] // c.ny, a[s] % c.ny] for s in ti.static(range(slots))]
    tied = [ti.select(c.tether_id[s, i, j] >= 0, 1, 0) for s in ti.static(range(slots))]
    return q, r, tied


@ti.func
def _pull(p, q, ll, ok):
    """eq. T.1 for one tether: p moved onto the sphere of radius ll around q if it is outside and ok."""
    d = p - q
    d2 = d.norm_sqr()
    pull = ok & (d2 > ll * ll)
    return ti.select(pull, q + d * (ll / ti.sqrt(ti.max(d2, 1e-30))), p)


@ti.func
def tether_particle(c: ti.template(), i, j, slots: ti.template()):
    """eq. T.1 for the `slots` tethers of particle (i, j) that can hold together (eq. T.2); reads only kinematic
    anchors, writes only (i, j)."""
    if ti.static(slots > 0):
        if c.active[i, j] == 1 and c.inv_mass[i, j] > 0.0:
            q, r, tied = _anchors_of(c, i, j, slots)
            p = c.x[i, j]
            for s in ti.static(range(slots)):
                p = _pull(p, q[s], c.tether_len[s, i, j], _holds_with_all(q, r, tied, s, slots))
            c.x[i, j] = p


@ti.func
def gather_anchors(c: ti.template(), i, slots: ti.template()):
    """Row i: the position of each tether's anchor into c.tether_ax, and whether the tether can hold together
    with the particle's others (eq. T.2) into c.tether_ok (the serial step, once a step after its first Verlet
    predict: anchors are kinematic, so both hold through the step's substeps). Scalar on purpose: loads by index
    would be gathers as vector code, slower on this host than scalar loads."""
    for j in range(c.ny):
        q, r, tied = _anchors_of(c, i, j, slots)
        for s in ti.static(range(slots)):
            c.tether_ax[s, i, j] = q[s]
            c.tether_ok[s, i, j] = ti.select(_holds_with_all(q, r, tied, s, slots), 1, 0)
        if j > c.ny:        # never: an exit keeps LLVM from vectorizing this loop
            break


@ti.func
def tether_particle_flat(c: ti.template(), i, j, slots: ti.template()):
    """tether_particle with the anchors and their eq. T.2 flags from c.tether_ax / c.tether_ok (gather_anchors)
    and without branches: a loop over a row is vector code. The same arithmetic in the same order."""
    p0 = c.x[i, j]
    p = p0
    for s in ti.static(range(slots)):
        p = _pull(p, c.tether_ax[s, i, j], c.tether_len[s, i, j], c.tether_ok[s, i, j] == 1)
    free = (c.active[i, j] == 1) & (c.inv_mass[i, j] > 0.0)
    c.x[i, j] = ti.select(free, p, p0)


@ti.kernel
def _label(c: ti.template(), lab: ti.template(), anchors: ti.i32):
    """Connected pieces by label propagation (serial forward/backward sweeps until nothing changes):
    anchors = 0: active particles joined by live stretch links; anchors = 1: anchor particles that touch."""
    for i, j in lab:
        lab[i, j] = -1
        if c.active[i, j] == 1 and (anchors == 0 or c.inv_mass[i, j] == 0.0):
            lab[i, j] = i * c.ny + j
    ti.loop_config(serialize=True)
    for _ in range(1):
        changed = 1
        while changed == 1:
            changed = 0
            for t in range(c.nx * c.ny * 2):
                k = t
                if t >= c.nx * c.ny:
                    k = 2 * c.nx * c.ny - 1 - t          # the backward sweep
                i, j = k // c.ny, k % c.ny
                if lab[i, j] >= 0:
                    for d in ti.static(range(4)):
                        ii, jj = i + ti.static(_DI[d]), j + ti.static(_DJ[d])
                        if 0 <= ii < c.nx and 0 <= jj < c.ny:
                            if lab[ii, jj] >= 0 and lab[ii, jj] < lab[i, j]:
                                joined = 0
                                if anchors == 1:
                                    joined = 1
                                else:
                                    a, b = ti.min(i, ii), ti.min(j, jj)
                                    joined = c.link_on[ti.static(0 if _DI[d] != 0 else 1), a, b]
                                if joined == 1:
                                    lab[i, j] = lab[ii, jj]
                                    changed = 1


@ti.kernel
def _tie(c: ti.template(), piece: ti.template(), anchors: ti.types.ndarray(dtype=ti.i32, ndim=2),
         slot: ti.types.ndarray(dtype=ti.i32, ndim=1)):
    """Each free particle: the nearest anchor (rest shape) of every slot's group, in its own piece of cloth."""
    for s, i, j in c.tether_id:
        c.tether_id[s, i, j] = -1
        c.tether_len[s, i, j] = 0.0
    for i, j in piece:
        if c.active[i, j] == 1 and c.inv_mass[i, j] > 0.0:
            xr = c.x_rest[i, j]
            for k in range(anchors.shape[0]):
                ai, aj = anchors[k, 0], anchors[k, 1]
                if piece[ai, aj] == piece[i, j]:
                    s = slot[k]
                    d = (c.x_rest[ai, aj] - xr).norm()
                    if c.tether_id[s, i, j] < 0 or d < c.tether_len[s, i, j]:
                        c.tether_id[s, i, j] = ai * c.ny + aj
                        c.tether_len[s, i, j] = d


@ti.kernel
def _anchors(c: ti.template(), out: ti.types.ndarray(dtype=ti.i32, ndim=2)):
    """out[i, j] = 1 for an anchor: a particle in the simulation with r = 0 (pinned or grabbed)."""
    for i, j in c.inv_mass:
        out[i, j] = 1 if c.active[i, j] == 1 and c.inv_mass[i, j] == 0.0 else 0


@ti.data_oriented
class Tethers:
    """The tether fields of one cloth (c.tether_id: flat anchor id or -1, c.tether_len: rest distance L)."""

    def __init__(self, cloth):
        self.cloth = cloth
        shape = (cloth.nx, cloth.ny)
        self.piece = ti.field(ti.i32, shape=shape)
        self.group = ti.field(ti.i32, shape=shape)
        self.slots = 0          # tether slots in use (0: no anchors, no tether pass is compiled in)

    def rebuild(self):
        """Tie every free particle to its anchors again (pins, grabs, mask or rest shape changed)."""
        c = self.cloth
        c.tethers_stale = False
        anchor = np.empty((c.nx, c.ny), np.int32)
        _anchors(c, anchor)
        anchor = anchor == 1
        if not anchor.any() or anchor.all():
            self.slots = 0
            return
        _label(c, self.piece, 0)
        _label(c, self.group, 1)
        ai, aj = np.nonzero(anchor)
        groups = self.group.to_numpy()[ai, aj]
        _, gid = np.unique(groups, return_inverse=True)
        slot = (gid % MAX_TETHERS).astype(np.int32)
        _tie(c, self.piece, np.ascontiguousarray(np.stack([ai, aj], 1).astype(np.int32)), slot)
        self.slots = int(min(MAX_TETHERS, gid.max() + 1))
