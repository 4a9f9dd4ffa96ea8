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
from sim.integrators import verlet_particle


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
def collide_particle(c: ti.template(), cs: ti.template(), i, j, tol, mu):
    """Collision constraint of one particle, with Coulomb friction in position form: the tangential motion
    since the last step is cancelled up to mu x the penetration depth (all of it when it is smaller: the
    particle sticks), so cloth rests on a sphere instead of sliding off. A second projection pass keeps
    the friction move from ending inside a curved or sloped collider."""
    if c.active[i, j] == 1 and c.inv_mass[i, j] > 0.0:
        p = c.x[i, j]
        hit = 0
        for rep in range(2):
            q, n = cs.project(p, tol)
            if n.norm_sqr() == 0.0:
                break                            # no contact (the common case): one pass only
            hit = 1
            if rep == 0 and mu > 0.0:
                depth = (q - p).norm()
                disp = q - c.x_prev[i, j]
                tang = disp - disp.dot(n) * n
                tl = tang.norm()
                if tl > 1e-12:
                    q -= tang * ti.min(1.0, mu * depth / tl)
            p = q
        if hit == 1:
            c.x[i, j] = p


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
    # link k joins particles k and k+1; carry particle k+1's data to the next link instead of reloading it
    i, j = s[0], s[1]
    xa = c.x[i, j]
    wa = c.inv_mass[i, j]
    for k in range(n):                   # forward sweep: build row k, eliminate the sub-diagonal
        ii, jj = i + o[0], j + o[1]
        xb = c.x[ii, jj]
        wb = c.inv_mass[ii, jj]
        on = c.link_on[d, i, j]
        q = xb - xa
        l = q.norm()
        if l < 1e-9 or wa + wb <= 0.0:
            on = 0
        nk = ti.Vector([0.0, 0.0, 0.0])
        a, b, cc, rhs = 0.0, 1.0, 0.0, 0.0
        if on == 1:
            nk = q / l
            b = wa + wb + alpha_hat
            rhs = -(l - c.rest[d, i, j])
            if prev_on == 1:
                a = -wa * prev_n.dot(nk)
            if k + 1 < n:
                i2, j2 = ii + o[0], jj + o[1]
                q2 = c.x[i2, j2] - xb
                l2 = q2.norm()
                if c.link_on[d, ii, jj] == 1 and l2 >= 1e-9 and wb + c.inv_mass[i2, j2] > 0.0:
                    cc = -wb * nk.dot(q2 / l2)
        mden = b - a * cp_prev
        if ti.abs(mden) < 1e-6:
            mden, cc, rhs, on = 1.0, 0.0, 0.0, 0
        cp_prev = cc / mden
        dp_prev = (rhs - a * dp_prev) / mden
        c.ch_cp[i, j] = cp_prev
        c.ch_dp[i, j] = dp_prev
        c.ch_n[i, j] = nk
        prev_n, prev_on = nk, on
        i, j, xa, wa = ii, jj, xb, wb
    # back substitution lambda_k = d'_k - c'_k lambda_{k+1}, applying dp_{k+1} = w_{k+1} (lambda_k n_k -
    # lambda_{k+1} n_{k+1}) on the way (dp = W J^T lambda), and dp_0 = -w_0 lambda_0 n_0 at the end
    lim = c.rest_spacing_f[None]          # guard for wild linearisations (folded chains)
    lam_next = 0.0
    n_next = ti.Vector([0.0, 0.0, 0.0])
    for t in range(n):
        k = n - 1 - t
        i, j = s[0] + k * o[0], s[1] + k * o[1]
        lam = c.ch_dp[i, j] - c.ch_cp[i, j] * lam_next
        nk = c.ch_n[i, j]
        ii, jj = i + o[0], j + o[1]
        c.x[ii, jj] += _clamped(c.inv_mass[ii, jj] * (lam * nk - lam_next * n_next), lim)
        lam_next, n_next = lam, nk
    c.x[s[0], s[1]] += _clamped(-c.inv_mass[s[0], s[1]] * lam_next * n_next, lim)


@ti.func
def _clamped(dx, lim):
    dn = dx.norm()
    out = dx
    if dn > lim:
        out = dx * (lim / dn)
    return out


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


@ti.func
def _jacobi_gather(c: ti.template(), i, j, ndir, omega):
    nx, ny = c.x.shape[0], c.x.shape[1]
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
    return omega * acc / ti.max(cnt, 1)


@ti.kernel
def relax_jacobi(c: ti.template(), ndir: ti.i32, omega: ti.f32):
    """One Jacobi iteration: gather per particle from the old positions, then apply (collisions: collide_only)."""
    for i, j in c.x:
        c.delta[i, j] = _jacobi_gather(c, i, j, ndir, omega)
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


# slots of Cloth.step_args (set once per step by World.step: fewer kernel arguments = cheaper launches)
A_DT, A_DAMP, A_WIND, A_VMAX, A_ALPHA, A_DIRECT, A_OMEGA, A_TOL, A_MU = range(9)


@ti.kernel
def pbd_iteration(c: ti.template(), cs: ti.template(), ndir: ti.template(), jacobi: ti.template(),
                  serial: ti.template(), predict: ti.i32, rev: ti.i32, normals: ti.i32):
    """One launch = [Verlet predict] + one relaxation iteration + the collision pass [+ normals]:
    the whole fixed step is `iterations` (or `substeps`) launches. The flags act inside the loop bodies so
    every loop stays top-level (parallel); a loop whose flag is off costs one empty task.
    serial = True runs every loop on the calling thread: on small grids the thread-pool dispatch of a
    parallel loop (~15-25 us CPU) costs more than the loop itself. Scalars come from c.step_args."""
    ti.loop_config(serialize=serial)
    for i, j in ti.ndrange(c.nx, c.ny):
        if predict == 1:
            verlet_particle(c, i, j, c.step_args[A_DT], c.step_args[A_DAMP], c.step_args[A_WIND], c.step_args[A_VMAX])
    if ti.static(jacobi):
        ti.loop_config(serialize=serial)
        for i, j in ti.ndrange(c.nx, c.ny):
            c.delta[i, j] = _jacobi_gather(c, i, j, ndir, c.step_args[A_OMEGA])
        ti.loop_config(serialize=serial)
        for i, j in ti.ndrange(c.nx, c.ny):
            c.x[i, j] += c.delta[i, j]
    else:
        for d in ti.static(range(ndir)):
            ti.loop_config(serialize=serial)
            for ch in range(c.n_chains[d]):
                alpha_hat = c.step_args[A_ALPHA]
                if ti.static(d < 2):
                    if c.step_args[A_DIRECT] > 0.5:
                        _solve_chain(c, d, ch, alpha_hat)
                    else:
                        _project_chain(c, d, ch, alpha_hat, rev)
                else:
                    _project_chain(c, d, ch, alpha_hat, rev)
    ti.loop_config(serialize=serial)
    for i, j in ti.ndrange(c.nx, c.ny):
        collide_particle(c, cs, i, j, c.step_args[A_TOL], c.step_args[A_MU])
    ti.loop_config(serialize=serial)
    for i, j in ti.ndrange(c.nx, c.ny):
        if normals == 1:
            c.normal[i, j] = c.normal_at(i, j)
