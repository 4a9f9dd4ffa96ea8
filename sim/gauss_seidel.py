"""Coloured Gauss-Seidel sweeps of the distance constraints (eq. 3.3-3.4), one link direction at a time.

Independent sets: the links of one direction d (offset o = DIRS[d]) form disjoint chains — rows for (1, 0),
columns for (0, 1), diagonals for the shear links, every k-th particle of a row/column for the bend links.
Chains of one direction share no particle, so they may run in any order or in parallel with plain stores;
each chain is walked in order, so a correction travels a whole row in one pass (which is what makes one
pass per direction converge far faster than red/black parity colouring).

Wavefront order: instead of walking chain after chain (every link waits for the previous link's sqrt and
divisions: latency bound, ~20 ns a link), the sweep walks *all* chains of a direction one link at a time —
step t projects link t of every chain. Links of one step share no particle, so the CPU overlaps them
(throughput bound, ~5 ns a link), and the result is bit-identical to the chain-by-chain order: each chain
still sees its links in sequence and chains do not interact. For o = (a, b) with a > 0 step t is grid
row i = t (chains are indexed by c = j - (b/a) i, constant along a chain); for o = (0, b) it is column j = t.

Parallel: the chains of a direction are cut into `parts` contiguous ranges of c (or i); part p sweeps its
own chains only, so parts never touch the same particle.

Direct chains (stretch directions 0 and 1): the linearised constraints of a whole row/column,
C_k + grad C_k . dp = 0 with dp = W J^T lambda, are a tridiagonal system in lambda, solved by the Thomas
algorithm — in the same wavefront order, with the per-link state in ch_n / ch_cp / ch_dp.
"""
import taichi as ti

from sim.constraints import clamped


@ti.func
def project_link(c: ti.template(), d: ti.template(), i, j, alpha_hat):
    """Jakobsen projection (eq. 3.3-3.4) of link d owned by particle (i, j):
    x_i += r_i s (x_j - x_i), x_j -= r_j s (x_j - x_i) with s = (l - l0) / (l (r_i + r_j + alpha~))."""
    if c.link_on[d, i, j] == 1:
        o = c.dirs[d]
        ii, jj = i + o[0], j + o[1]
        ri, rj = c.inv_mass[i, j], c.inv_mass[ii, jj]
        den = ri + rj + alpha_hat
        pi, pj = c.x[i, j], c.x[ii, jj]
        delta = pj - pi
        l = delta.norm()
        if den > 0.0 and l > 1e-9:            # coincident particles: no direction to push along
            corr = (l - c.rest[d, i, j]) / (l * den) * delta
            c.x[i, j] = pi + ri * corr
            c.x[ii, jj] = pj - rj * corr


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
                project_link(c, d, i, j, alpha_hat)
    else:                                    # o = (a, b), a > 0: steps are rows i
        s = ti.static(SLOPE[d])
        ni = c.nx - o[0]
        for t in range(ni):
            i = t
            if rev == 1:
                i = ni - 1 - t
            j0 = ti.max(lo + s * i, 0)
            j1 = ti.min(hi + s * i, c.ny)
            for j in range(j0, j1):
                project_link(c, d, i, j, alpha_hat)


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
    into ch_n / ch_dp; returns n_k."""
    i, j = _at(d, k, m)
    ii, jj = _at(d, k + 1, m)
    q = c.x[ii, jj] - c.x[i, j]
    l = q.norm()
    nk = ti.Vector([0.0, 0.0, 0.0])
    rhs = 0.0
    if c.link_on[d, i, j] == 1 and l >= 1e-9 and c.inv_mass[i, j] + c.inv_mass[ii, jj] > 0.0:
        nk = q / l
        rhs = c.rest[d, i, j] - l
    c.ch_n[i, j] = nk
    c.ch_dp[i, j] = rhs
    return nk


@ti.func
def sweep_direct(c: ti.template(), d: ti.template(), p, parts, alpha_hat):
    """Solve the stretch chains (d = 0 rows, d = 1 columns) of part p exactly (linearised, Thomas algorithm)."""
    lo, hi = _chain_range(c, d, p, parts)
    n = c.nx - 1                               # links per chain
    if ti.static(d == 1):
        n = c.ny - 1
    # forward sweep over rows k = (a_k, b_k, c_k | rhs_k), eliminating the sub-diagonal; the link normal
    # n_k and right-hand side -(l_k - l0_k) of link k + 1 are computed one step ahead (c_k needs n_{k+1})
    if n > 0:
        for m in range(lo, hi):
            _link_row(c, d, 0, m)
    for k in range(n):
        for m in range(lo, hi):
            i, j = _at(d, k, m)
            ii, jj = _at(d, k + 1, m)
            n_ahead = ti.Vector([0.0, 0.0, 0.0])
            if k + 1 < n:
                n_ahead = _link_row(c, d, k + 1, m)
            nk = c.ch_n[i, j]
            rhs = c.ch_dp[i, j]
            a, b, cc = 0.0, 1.0, 0.0
            cp_prev, dp_prev = 0.0, 0.0
            if k > 0:
                ip, jp = _at(d, k - 1, m)
                cp_prev, dp_prev = c.ch_cp[ip, jp], c.ch_dp[ip, jp]
                a = -c.inv_mass[i, j] * c.ch_n[ip, jp].dot(nk)
            if nk.norm_sqr() > 0.0:
                wb = c.inv_mass[ii, jj]
                b = c.inv_mass[i, j] + wb + alpha_hat
                cc = -wb * nk.dot(n_ahead)
            mden = b - a * cp_prev
            if ti.abs(mden) < 1e-6:           # degenerate (folded) chain: leave this link out
                mden, cc, rhs, a = 1.0, 0.0, 0.0, 0.0
                c.ch_n[i, j] = ti.Vector([0.0, 0.0, 0.0])
            inv = 1.0 / mden
            c.ch_cp[i, j] = cc * inv
            c.ch_dp[i, j] = (rhs - a * dp_prev) * inv
    # back substitution lambda_k = d'_k - c'_k lambda_{k+1} (kept in ch_dp), applying dp = W J^T lambda:
    # dp_{k+1} = w_{k+1} (lambda_k n_k - lambda_{k+1} n_{k+1}), dp_0 = -w_0 lambda_0 n_0
    lim = c.rest_spacing_f[None]               # guard for wild linearisations (folded chains)
    for t in range(n):
        k = n - 1 - t
        for m in range(lo, hi):
            i, j = _at(d, k, m)
            ii, jj = _at(d, k + 1, m)
            lam_next = 0.0
            n_next = ti.Vector([0.0, 0.0, 0.0])
            if k + 1 < n:
                lam_next, n_next = c.ch_dp[ii, jj], c.ch_n[ii, jj]
            lam = c.ch_dp[i, j] - c.ch_cp[i, j] * lam_next
            c.ch_dp[i, j] = lam
            nk = c.ch_n[i, j]
            c.x[ii, jj] += clamped(c.inv_mass[ii, jj] * (lam * nk - lam_next * n_next), lim)
            if k == 0:
                c.x[i, j] += clamped(-c.inv_mass[i, j] * lam * nk, lim)


@ti.func
def sweep(c: ti.template(), d: ti.template(), p, parts, rev, alpha_hat, direct):
    """Direction d of one Gauss-Seidel iteration, part p of `parts`."""
    if ti.static(d < 2):
        if direct == 1:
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
def relax_gauss_seidel(c: ti.template(), ndir: ti.template(), alpha_hat: ti.f32, direct: ti.i32, rev: ti.i32):
    """One relaxation iteration over all links (tests / World.relax); collisions follow in collide_only."""
    for d in ti.static(order(ndir)):
        for p in range(2):
            sweep(c, d, p, 2, rev, alpha_hat, direct)
