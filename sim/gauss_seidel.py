"""Coloured Gauss-Seidel sweeps of the distance constraints (eq. 3.3-3.4), one link direction at a time.

Independent sets: the links of one direction d (offset o = DIRS[d]) form disjoint chains — rows for (1, 0),
columns for (0, 1), diagonals for the shear links, every k-th particle of a row/column for the bend links.
Chains of one direction share no particle, so they may run in any order or in parallel with plain stores;
each chain is walked in order, so a correction travels a whole row in one pass (which is what makes one
pass per direction converge far faster than red/black parity colouring).

Wavefront order: instead of walking chain after chain (every link waits for the previous link's sqrt and
divisions: latency bound), the sweep walks *all* chains of a direction one link at a time — step t projects
link t of every chain. Links of one step share no particle, and the result is bit-identical to the
chain-by-chain order: each chain still sees its links in sequence and chains do not interact. For o = (a, b)
with a > 0 step t is grid row i = t (chains are indexed by c = j - (b/a) i, constant along a chain); for
o = (0, b) it is column j = t.

Vector loops: the inner loop of a step (over the chains) is what LLVM vectorizes, 8 links at a time, and it
does so only when (1) the positions are laid out SOA (sim/cloth.py: with xyz interleaved, its run-time alias
check finds the x, y and z ranges of one row overlapping and always takes the scalar loop), (2) the loop
reads memory contiguously (the column directions sweep a column-major copy, see `sweep`), and (3) no load or
store sits under a branch that depends on the chain (`sweep_direct` uses selects). Drape 64², one sweep of
~4000 links: ~3-5 ns a link vectorized, 15-25 ns scalar.

Parallel: the chains of a direction are cut into `parts` contiguous ranges of c (or i); part p sweeps its
own chains only, so parts never touch the same particle.

Direct chains (stretch directions 0 and 1): the linearised constraints of a whole row/column,
C_k + grad C_k . dp = 0 with dp = W J^T lambda, are a tridiagonal system in lambda, solved by the Thomas
algorithm — in the same wavefront order, with the per-link state in ch_n / ch_cp / ch_dp.
"""
import taichi as ti

from .constraints import clamped


@ti.func
def _pos(c: ti.template(), tr: ti.template(), i, j):
    """Position of particle (i, j): from x, or (tr) from its column-major copy xT (see `sweep`)."""
    if ti.static(tr):
        return c.xT[j, i]
    else:
        return c.x[i, j]


@ti.func
def _set_pos(c: ti.template(), tr: ti.template(), i, j, p):
    if ti.static(tr):
        c.xT[j, i] = p
    else:
        c.x[i, j] = p


@ti.func
def _w(c: ti.template(), tr: ti.template(), i, j):
    if ti.static(tr):
        return c.wT[j, i]
    else:
        return c.inv_mass[i, j]


@ti.func
def _on(c: ti.template(), d: ti.template(), tr: ti.template(), i, j):
    if ti.static(tr):
        return c.onT[COLUMN_SLOT[d], j, i]
    else:
        return c.link_on[d, i, j]


@ti.func
def _rest(c: ti.template(), d: ti.template(), tr: ti.template(), i, j):
    if ti.static(tr):
        return c.restT[COLUMN_SLOT[d], j, i]
    else:
        return c.rest[d, i, j]


@ti.func
def project_link(c: ti.template(), d: ti.template(), i, j, alpha_hat, tr: ti.template()):
    """Jakobsen projection (eq. 3.3-3.4) of link d owned by particle (i, j):
    x_i += r_i s (x_j - x_i), x_j -= r_j s (x_j - x_i) with s = (l - l0) / (l (r_i + r_j + alpha~)).
    tr: the positions are read from and written to the column-major copy xT."""
    if _on(c, d, tr, i, j) == 1:
        o = c.dirs[d]
        ii, jj = i + o[0], j + o[1]
        ri, rj = _w(c, tr, i, j), _w(c, tr, ii, jj)
        den = ri + rj + alpha_hat
        pi, pj = _pos(c, tr, i, j), _pos(c, tr, ii, jj)
        delta = pj - pi
        l = delta.norm()
        if den > 0.0 and l > 1e-9:            # coincident particles: no direction to push along
            corr = (l - _rest(c, d, tr, i, j)) / (l * den) * delta
            _set_pos(c, tr, i, j, pi + ri * corr)
            _set_pos(c, tr, ii, jj, pj - rj * corr)


# slots in onT / restT: the column directions (every plan) and the diagonal ones (the serial step's sweep_all)
COLUMN_SLOT = {1: 0, 5: 1, 2: 2, 3: 3, 6: 4, 7: 5}

# b/a of DIRS[d] for a > 0: 0 (rows, bend along u), +1 ((1,1), (k,k)), -1 ((1,-1), (k,-k))
SLOPE = {0: 0, 2: 1, 3: -1, 4: 0, 6: 1, 7: -1}


@ti.func
def _chain_range(c: ti.template(), d: ti.template(), p, parts):
    """Chains [lo, hi) of part p: chain index c = j - slope*i (a > 0) or i (a = 0)."""
    cmin, cmax = 0, c.nx
    if ti.static(d != 1 and d != 5):
        s = ti.static(SLOPE[d])
        cmin, cmax = 0, c.ny
        if ti.static(s == 1):
            cmin = 1 - c.nx
        if ti.static(s == -1):
            cmax = c.nx + c.ny - 1
    n = cmax - cmin
    return cmin + p * n // parts, cmin + (p + 1) * n // parts


@ti.func
def sweep_projected(c: ti.template(), d: ti.template(), p, parts, rev, alpha_hat):
    """One Gauss-Seidel pass over the chains of part p of direction d; rev = 1 walks them backwards."""
    lo, hi = _chain_range(c, d, p, parts)
    o = c.dirs[d]
    if ti.static(d == 1 or d == 5):          # o = (0, k): chains are columns i, steps are j
        nj = c.ny - o[1]
        for t in range(nj):
            j = t
            if rev == 1:
                j = nj - 1 - t
            for i in range(lo, hi):
                project_link(c, d, i, j, alpha_hat, True)
    else:                                    # o = (a, b), a > 0: steps are rows i
        s = ti.static(SLOPE[d])
        ni = c.nx - o[0]
        for t in range(ni):
            i = t
            if rev == 1:
                i = ni - 1 - t
            # j stops where the partner j + o[1] leaves the grid: those links are never on, and a range that
            # reaches them overlaps the next row in memory, which keeps LLVM's vector loop from running
            j0 = ti.max(lo + s * i, ti.max(0, -o[1]))
            j1 = ti.min(hi + s * i, c.ny - ti.max(0, o[1]))
            for j in range(j0, j1):
                project_link(c, d, i, j, alpha_hat, False)


@ti.func
def _at(d: ti.template(), k, m):
    """Particle k of stretch chain m: rows (d = 0) run along i, columns (d = 1) along j."""
    i, j = k, m
    if ti.static(d == 1):
        i, j = m, k
    return i, j


@ti.func
def _link_row(c: ti.template(), d: ti.template(), k, m):
    """Unit direction n_k (0 = link left out of the system) and -(l_k - l0_k) of link k of stretch chain m,
    into ch_n / ch_dp."""
    i, j = _at(d, k, m)
    ii, jj = _at(d, k + 1, m)
    tr = ti.static(d == 1)
    q = _pos(c, tr, ii, jj) - _pos(c, tr, i, j)
    l = q.norm()
    ok = (_on(c, d, tr, i, j) == 1) & (l >= 1e-9) & (_w(c, tr, i, j) + _w(c, tr, ii, jj) > 0.0)
    c.ch_n[k, m] = ti.select(ok, q / l, ti.Vector([0.0, 0.0, 0.0]))
    c.ch_dp[k, m] = ti.select(ok, _rest(c, d, tr, i, j) - l, 0.0)


@ti.func
def sweep_direct(c: ti.template(), d: ti.template(), p, parts, alpha_hat):
    """Solve the stretch chains (d = 0 rows, d = 1 columns) of part p exactly (linearised, Thomas algorithm).

    Every inner loop (over the chains m) is free of branches around loads and stores: conditions on k hold
    for the whole loop and stand outside it, per-chain ones are selects. Either kind of `if` inside keeps
    LLVM from vectorizing the loop; the selects compute the same values (~3x faster)."""
    lo, hi = _chain_range(c, d, p, parts)
    tr = ti.static(d == 1)
    n = c.nx - 1                               # links per chain
    if ti.static(d == 1):
        n = c.ny - 1
    zero = ti.Vector([0.0, 0.0, 0.0])
    # forward sweep over rows k = (a_k, b_k, c_k | rhs_k), eliminating the sub-diagonal; the link normal
    # n_k and right-hand side -(l_k - l0_k) of link k + 1 are computed one step ahead (c_k needs n_{k+1})
    if n > 0:
        for m in range(lo, hi):
            _link_row(c, d, 0, m)
    for k in range(n):
        if k + 1 < n:
            for m in range(lo, hi):
                _link_row(c, d, k + 1, m)
        kp = ti.max(k - 1, 0)                  # row k - 1 (read only for k > 0)
        for m in range(lo, hi):
            i, j = _at(d, k, m)
            ii, jj = _at(d, k + 1, m)
            n_ahead = ti.select(k + 1 < n, c.ch_n[k + 1, m], zero)
            nk = c.ch_n[k, m]
            rhs = c.ch_dp[k, m]
            wa, wb = _w(c, tr, i, j), _w(c, tr, ii, jj)
            cp_prev = ti.select(k > 0, c.ch_cp[kp, m], 0.0)
            dp_prev = ti.select(k > 0, c.ch_dp[kp, m], 0.0)
            a = ti.select(k > 0, -wa * c.ch_n[kp, m].dot(nk), 0.0)
            on = nk.norm_sqr() > 0.0
            b = ti.select(on, wa + wb + alpha_hat, 1.0)
            cc = ti.select(on, -wb * nk.dot(n_ahead), 0.0)
            mden = b - a * cp_prev
            bad = ti.abs(mden) < 1e-6          # degenerate (folded) chain: leave this link out
            mden = ti.select(bad, 1.0, mden)
            cc = ti.select(bad, 0.0, cc)
            rhs = ti.select(bad, 0.0, rhs)
            a = ti.select(bad, 0.0, a)
            c.ch_n[k, m] = ti.select(bad, zero, nk)
            inv = 1.0 / mden
            c.ch_cp[k, m] = cc * inv
            c.ch_dp[k, m] = (rhs - a * dp_prev) * inv
    # back substitution lambda_k = d'_k - c'_k lambda_{k+1} (kept in ch_dp), applying dp = W J^T lambda:
    # dp_{k+1} = w_{k+1} (lambda_k n_k - lambda_{k+1} n_{k+1}), dp_0 = -w_0 lambda_0 n_0 (after the loop: it
    # moves particle 0 only, which no other link of the chain touches)
    lim = c.rest_spacing_f[None]               # guard for wild linearisations (folded chains)
    for t in range(n):
        k = n - 1 - t
        for m in range(lo, hi):
            ii, jj = _at(d, k + 1, m)
            lam_next = ti.select(k + 1 < n, c.ch_dp[k + 1, m], 0.0)
            n_next = ti.select(k + 1 < n, c.ch_n[k + 1, m], zero)
            lam = c.ch_dp[k, m] - c.ch_cp[k, m] * lam_next
            c.ch_dp[k, m] = lam
            nk = c.ch_n[k, m]
            _set_pos(c, tr, ii, jj, _pos(c, tr, ii, jj) + clamped(_w(c, tr, ii, jj) * (lam * nk - lam_next * n_next), lim))
    if n > 0:
        for m in range(lo, hi):
            i, j = _at(d, 0, m)
            _set_pos(c, tr, i, j, _pos(c, tr, i, j) + clamped(-_w(c, tr, i, j) * c.ch_dp[0, m] * c.ch_n[0, m], lim))


@ti.func
def column_link_data(c: ti.template(), lo, hi, ndir: ti.template()):
    """Copy what the sweeps on xT read of columns [lo, hi) besides positions — inverse masses, the links' on
    flags and rest lengths — into their column-major copies (wT, onT, restT). Run at the start of every step
    (and relaxation): these change only between steps (pins, grabs, tears, holes, a reset)."""
    for j in range(c.ny):
        for i in range(lo, hi):
            c.wT[j, i] = c.inv_mass[i, j]
            for d in ti.static(tuple(COLUMN_SLOT)):
                if ti.static(d < ndir):
                    c.onT[COLUMN_SLOT[d], j, i] = c.link_on[d, i, j]
                    c.restT[COLUMN_SLOT[d], j, i] = c.rest[d, i, j]


@ti.func
def _columns_in(c: ti.template(), lo, hi):
    """Copy the positions of columns [lo, hi) into xT (xT[j, i] = x[i, j])."""
    for j in range(c.ny):
        for i in range(lo, hi):
            c.xT[j, i] = c.x[i, j]


@ti.func
def _columns_out(c: ti.template(), lo, hi):
    for i in range(lo, hi):
        for j in range(c.ny):
            c.x[i, j] = c.xT[j, i]


@ti.func
def _sweep_columns(c: ti.template(), d: ti.template(), p, parts, rev, alpha_hat, direct: ti.template()):
    """Column direction d (1 or 5) of part p on xT (the copy must hold its columns)."""
    if ti.static(d == 1):
        if ti.static(direct):
            sweep_direct(c, d, p, parts, alpha_hat)
        else:
            sweep_projected(c, d, p, parts, rev, alpha_hat)
    else:
        sweep_projected(c, d, p, parts, rev, alpha_hat)


@ti.func
def _sweep_diagonal_T(c: ti.template(), d: ti.template(), rev, alpha_hat):
    """Diagonal direction d (offset (k, s k), s = +-1) of every chain, on xT: step t is the owners' column
    j = a (a row of xT), so the inner loop over i reads xT contiguously. Along a chain i and j move together
    (s = 1) or oppositely (s = -1), so walking a upwards (s = 1) or downwards (s = -1) keeps each chain's order
    of sweep_projected's row walk: the same links in the same order, bit for bit."""
    s = ti.static(SLOPE[d])
    o = c.dirs[d]
    k = o[0]
    a0 = ti.max(0, -o[1])                      # owner columns whose partner j + s k is on the grid
    na = c.ny - ti.max(0, o[1]) - a0
    for t in range(na):
        up = rev == 0
        if ti.static(s == -1):
            up = rev == 1
        a = a0 + t
        if not up:
            a = a0 + na - 1 - t
        for i in range(c.nx - k):
            project_link(c, d, i, a, alpha_hat, True)


@ti.func
def sweep_all(c: ti.template(), ndir: ti.template(), rev, alpha_hat, direct: ti.template()):
    """One iteration of every direction, whole grid, in `order(ndir)` (the serial step kernel's). The
    directions between the first (bend u) and the last (stretch u) — bend v, the rings, shear, stretch v —
    all run on one column-major copy, the diagonals too (`_sweep_diagonal_T`): one copy in and out per
    iteration instead of one per column direction."""
    od = ti.static(order(ndir))
    ti.static_assert(od[0] == 4 and od[-1] == 0)
    sweep(c, 4, 0, 1, rev, alpha_hat, direct)
    _columns_in(c, 0, c.nx)
    for d in ti.static(od[1:-1]):
        if ti.static(d == 1 or d == 5):
            _sweep_columns(c, d, 0, 1, rev, alpha_hat, direct)
        else:
            _sweep_diagonal_T(c, d, rev, alpha_hat)
    _columns_out(c, 0, c.nx)
    sweep(c, 0, 0, 1, rev, alpha_hat, direct)


@ti.func
def sweep(c: ti.template(), d: ti.template(), p, parts, rev, alpha_hat, direct: ti.template()):
    """Direction d of one Gauss-Seidel iteration, part p of `parts`.

    The column directions (d = 1, 5: chains along j) run on a column-major copy of their chains' positions.
    Why: the wavefront's inner loop runs across chains, which in x are ny floats apart; there LLVM's vector
    loop cannot run (its run-time check sees the strided store and load ranges overlap) and each position is
    three cache lines. On the copy the inner loop is contiguous like a row direction's; the two copies cost
    less than the strided sweep (drape 64²: ~3x faster column sweeps with the copies), and the arithmetic is
    the same, so the result is bit-identical."""
    if ti.static(d == 1 or d == 5):
        lo, hi = _chain_range(c, d, p, parts)
        _columns_in(c, lo, hi)
        _sweep_columns(c, d, p, parts, rev, alpha_hat, direct)
        _columns_out(c, lo, hi)
    elif ti.static(d == 0):
        if ti.static(direct):
            sweep_direct(c, d, p, parts, alpha_hat)
        else:
            sweep_projected(c, d, p, parts, rev, alpha_hat)
    else:
        sweep_projected(c, d, p, parts, rev, alpha_hat)


def order(ndir):
    """The order of the link directions in one iteration: bend (and ring), shear, then stretch. Gauss-Seidel
    satisfies best what it projects last; projecting the stretch links last — what makes cloth look like
    cloth (it bends and shears easily but hardly stretches) — cuts the mean stretch of the drape 3-6x at
    the same cost (0.9 % -> 0.15 % at 64², 1.3 % -> 0.5 % at 128², 3 substeps), for ~15 % more shear/bend
    error (see README)."""
    return tuple(d for d in (4, 5, 6, 7, 2, 3, 1, 0) if d < ndir)


@ti.kernel
def relax_gauss_seidel(c: ti.template(), ndir: ti.template(), alpha_hat: ti.f32, direct: ti.template(), rev: ti.i32):
    """One relaxation iteration over all links (tests / World.relax); collisions follow in collide_only."""
    for p in range(2):
        column_link_data(c, p * c.nx // 2, (p + 1) * c.nx // 2, ndir)
    for d in ti.static(order(ndir)):
        for p in range(2):
            sweep(c, d, p, 2, rev, alpha_hat, direct)
