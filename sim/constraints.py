"""Distance constraints after Jakobsen (eq. 3.3-3.4) and the collision projection pass, as parallel kernels.

One projection of link (i, j):   d = (|x_j - x_i| - l_ij) (x_j - x_i)/|x_j - x_i|          (eq. 3.3)
                                 x_i += d r_i' ;  x_j -= d r_j'                            (eq. 3.4)
with r' = r / (r_i + r_j + alpha~): for equal masses r' = 0.5, exactly the thesis; next to a pinned or
grabbed particle (r = 0) the free end takes the whole correction, as in Jakobsen's inverse-mass form.
alpha~ = compliance * m / (2 dt^2) is XPBD's compliance term (0 = rigid rods).

Gauss-Seidel in parallel: the links of one direction form disjoint chains (rows for (1,0), columns for
(0,1), diagonals for the shear links, every k-th particle of a row/column for the bend links). The chains
of one direction are the independent sets ("colours"): they share no particle, so they run in parallel
with plain stores, while each chain is walked sequentially — a correction travels a whole row in one
pass, which is what makes one pass per direction converge far faster than red/black parity colouring.
One iteration = one parallel loop per direction + the collider pass, all in a single kernel launch.
Jacobi: each particle gathers the corrections of all its links from the old positions (no atomics),
averages them and over-relaxes by omega; a second loop writes them back.
"""
import taichi as ti

from sim.cloth import NDIR


@ti.func
def _weights(ri, rj, alpha_hat):
    den = ri + rj + alpha_hat
    wi, wj = 0.0, 0.0
    if den > 0.0:
        wi, wj = ri / den, rj / den
    return wi, wj


@ti.func
def _link_correction(pi, pj, l0):
    """d of eq. 3.3 (zero for coincident particles: no direction to push along)."""
    delta = pj - pi
    l = delta.norm()
    out = ti.Vector([0.0, 0.0, 0.0])
    if l > 1e-9:
        out = (l - l0) / l * delta
    return out


@ti.func
def collide_particle(c: ti.template(), cs: ti.template(), i, j, tol, fric):
    """Collision constraint of one particle; on contact `fric` of the tangential motion since the last
    step is removed (moving x_prev), so cloth rests on obstacles instead of sliding off forever."""
    if c.active[i, j] == 1 and c.inv_mass[i, j] > 0.0:
        p, n = cs.project(c.x[i, j], tol)
        if n.norm_sqr() > 0.0:
            c.x[i, j] = p
            if fric > 0.0:
                disp = p - c.x_prev[i, j]
                tang = disp - disp.dot(n) * n
                c.x_prev[i, j] += fric * tang


@ti.func
def _project_chain(c: ti.template(), d: ti.template(), ch, alpha_hat, rev):
    """Jakobsen projections (eq. 3.3-3.4) of one chain's links, one after the other."""
    s = c.chain_start[d, ch]
    n = c.chain_len[d, ch]
    o = c.dirs[d]
    for t in range(n):                   # sequential: a correction travels the chain's length
        m = t if rev == 0 else n - 1 - t
        i, j = s[0] + m * o[0], s[1] + m * o[1]
        if c.link_on[d, i, j] == 1:
            ii, jj = i + o[0], j + o[1]
            wi, wj = _weights(c.inv_mass[i, j], c.inv_mass[ii, jj], alpha_hat)
            if wi + wj > 0.0:
                pi, pj = c.x[i, j], c.x[ii, jj]
                corr = _link_correction(pi, pj, c.rest[d, i, j])
                c.x[i, j] = pi + wi * corr
                c.x[ii, jj] = pj - wj * corr


@ti.func
def _solve_chain(c: ti.template(), d: ti.template(), ch, alpha_hat):
    """All links of one chain at once: the linearised constraints C_k + grad C_k . dp = 0 with
    dp = W J^T lambda form a tridiagonal system in lambda (Thomas algorithm), so a whole row or
    column is satisfied in one pass instead of diffusing the correction link by link."""
    s = c.chain_start[d, ch]
    n = c.chain_len[d, ch]
    o = c.dirs[d]
    prev_n = ti.Vector([0.0, 0.0, 0.0])
    prev_on = 0
    cp_prev, dp_prev = 0.0, 0.0
    for k in range(n):                   # forward sweep: build row k, eliminate the sub-diagonal
        i, j = s[0] + k * o[0], s[1] + k * o[1]
        ii, jj = i + o[0], j + o[1]
        wk, wk1 = c.inv_mass[i, j], c.inv_mass[ii, jj]
        on = c.link_on[d, i, j]
        q = c.x[ii, jj] - c.x[i, j]
        l = q.norm()
        if l < 1e-9 or wk + wk1 <= 0.0:
            on = 0
        nk = ti.Vector([0.0, 0.0, 0.0])
        a, b, cc, rhs = 0.0, 1.0, 0.0, 0.0
        if on == 1:
            nk = q / l
            b = wk + wk1 + alpha_hat
            rhs = -(l - c.rest[d, i, j])
            if prev_on == 1:
                a = -wk * prev_n.dot(nk)
            if k + 1 < n:
                i2, j2 = ii + o[0], jj + o[1]
                q2 = c.x[i2, j2] - c.x[ii, jj]
                l2 = q2.norm()
                if c.link_on[d, ii, jj] == 1 and l2 >= 1e-9 and wk1 + c.inv_mass[i2, j2] > 0.0:
                    cc = -wk1 * nk.dot(q2 / l2)
        mden = b - a * cp_prev
        if ti.abs(mden) < 1e-6:
            mden, cc, rhs, on = 1.0, 0.0, 0.0, 0
        cp_prev = cc / mden
        dp_prev = (rhs - a * dp_prev) / mden
        c.ch_cp[i, j] = cp_prev
        c.ch_dp[i, j] = dp_prev
        c.ch_n[i, j] = nk
        prev_n, prev_on = nk, on
    lam_next = 0.0
    for t in range(n):                   # back substitution: lambda_k = d'_k - c'_k lambda_{k+1}
        k = n - 1 - t
        i, j = s[0] + k * o[0], s[1] + k * o[1]
        lam = c.ch_dp[i, j] - c.ch_cp[i, j] * lam_next
        c.ch_lam[i, j] = lam
        lam_next = lam
    lam_prev = 0.0
    n_prev = ti.Vector([0.0, 0.0, 0.0])
    for m in range(n + 1):               # dp_m = w_m (lambda_{m-1} n_{m-1} - lambda_m n_m)
        i, j = s[0] + m * o[0], s[1] + m * o[1]
        lam, nm = 0.0, ti.Vector([0.0, 0.0, 0.0])
        if m < n:
            lam, nm = c.ch_lam[i, j], c.ch_n[i, j]
        dx = c.inv_mass[i, j] * (lam_prev * n_prev - lam * nm)
        lim = c.rest_spacing_f[None]      # guard for wild linearisations (folded chains)
        dn = dx.norm()
        if dn > lim:
            dx *= lim / dn
        c.x[i, j] += dx
        lam_prev, n_prev = lam, nm


@ti.kernel
def relax_gauss_seidel(c: ti.template(), ndir: ti.template(), alpha_hat: ti.f32, direct: ti.i32, rev: ti.i32):
    """One relaxation iteration over all links (Gauss-Seidel along independent chains); the collision
    constraints follow in `collide_only` (a separate kernel so the collider code is compiled once).
    direct = 1 solves the stretch chains exactly (linearised) instead of projecting link by link;
    rev = 1 walks the projected chains backwards (alternated so no direction is favoured)."""
    for d in ti.static(range(ndir)):
        for ch in range(c.n_chains[d]):          # chains of one direction share no particle: parallel
            if ti.static(d < 2):
                if direct == 1:
                    _solve_chain(c, d, ch, alpha_hat)
                else:
                    _project_chain(c, d, ch, alpha_hat, rev)
            else:
                _project_chain(c, d, ch, alpha_hat, rev)


@ti.kernel
def relax_jacobi(c: ti.template(), ndir: ti.i32, omega: ti.f32):
    """One Jacobi iteration: gather per particle from the old positions, then apply (collisions: collide_only)."""
    nx, ny = c.x.shape[0], c.x.shape[1]
    for i, j in c.x:
        acc = ti.Vector([0.0, 0.0, 0.0])
        cnt = 0
        ri = c.inv_mass[i, j]
        if ri > 0.0:
            pi = c.x[i, j]
            for d in range(ndir):
                o = c.dirs[d]
                # the link this particle owns: (i, j) -> (i, j) + o
                if c.link_on[d, i, j] == 1:
                    rj = c.inv_mass[i + o[0], j + o[1]]
                    wi, wj = _weights(ri, rj, 0.0)
                    acc += wi * _link_correction(pi, c.x[i + o[0], j + o[1]], c.rest[d, i, j])
                    cnt += 1
                # the link owned by the neighbour: (i, j) - o -> (i, j)
                a, b = i - o[0], j - o[1]
                if 0 <= a < nx and 0 <= b < ny:
                    if c.link_on[d, a, b] == 1:
                        rj = c.inv_mass[a, b]
                        wj, wi = _weights(rj, ri, 0.0)
                        acc -= wi * _link_correction(c.x[a, b], pi, c.rest[d, a, b])
                        cnt += 1
        c.delta[i, j] = omega * acc / ti.max(cnt, 1)
    for i, j in c.x:
        c.x[i, j] += c.delta[i, j]


@ti.kernel
def collide_only(c: ti.template(), cs: ti.template(), tol: ti.f32, fric: ti.f32):
    for i, j in c.x:
        collide_particle(c, cs, i, j, tol, fric)


@ti.kernel
def constraint_error(c: ti.template(), ndir: ti.i32) -> ti.f32:
    """Sum over simulated links of (|x_j - x_i| - l_ij)^2 (tests and benchmarks)."""
    err = 0.0
    for i, j in c.x:
        for d in range(ndir):
            if c.link_on[d, i, j] == 1:
                o = c.dirs[d]
                l = (c.x[i + o[0], j + o[1]] - c.x[i, j]).norm()
                err += (l - c.rest[d, i, j]) ** 2
    return err
