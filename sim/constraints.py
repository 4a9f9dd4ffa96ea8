"""Distance constraints after Jakobsen (eq. 3.3-3.4) and the collision projection pass, as parallel kernels.

One projection of link (i, j):   d = (|x_j - x_i| - l_ij) (x_j - x_i)/|x_j - x_i|          (eq. 3.3)
                                 x_i += d r_i' ;  x_j -= d r_j'                            (eq. 3.4)
with r' = r / (r_i + r_j + alpha~): for equal masses r' = 0.5, exactly the thesis; next to a pinned or
grabbed particle (r = 0) the free end takes the whole correction, as in Jakobsen's inverse-mass form.
alpha~ = compliance * m / (2 dt^2) is XPBD's compliance term (0 = rigid rods).

Gauss-Seidel along independent chains: sim/gauss_seidel.py; the fused step kernels: sim/solver.py.
Jacobi: each particle gathers the corrections of all its links from the old positions (no atomics),
averages them and over-relaxes by omega; a second loop writes them back.
"""
import taichi as ti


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
def clamped(dx, lim):
    """dx shortened to length lim if longer (a select, not a branch: see sim/gauss_seidel.sweep_direct)."""
    d2 = dx.norm_sqr()
    return dx * ti.select(d2 > lim * lim, lim / ti.sqrt(d2), 1.0)


@ti.func
def collide_particle_flat(c: ti.template(), cs: ti.template(), i, j, tol, mu, ground: ti.template(),
                          n_sph: ti.template()):
    """collide_particle for a ground and n_sph spheres only (ColliderSet.project_flat), without branches:
    both projection passes and the friction are computed for every particle and kept by selects, so that a
    loop over a row of particles is vector code. The arithmetic of collide_particle: the same bits on the
    ground, the last bit of a sphere contact may differ (tests/test_sim_contract.py)."""
    p = c.x[i, j]
    q, n = cs.project_flat(p, tol, ground, n_sph)
    hit = n.norm_sqr() != 0.0
    depth = (q - p).norm()
    disp = q - c.x_prev[i, j]
    tang = disp - disp.dot(n) * n
    tl = tang.norm()
    slide = (mu > 0.0) & (tl > 1e-12)
    q = ti.select(slide, q - tang * ti.min(1.0, mu * depth / ti.max(tl, 1e-12)), q)
    q2, n2 = cs.project_flat(q, tol, ground, n_sph)
    q = ti.select(n2.norm_sqr() != 0.0, q2, q)
    move = (c.active[i, j] == 1) & (c.inv_mass[i, j] > 0.0) & hit
    c.x[i, j] = ti.select(move, q, p)


@ti.func
def jacobi_gather(c: ti.template(), i, j, ndir, omega):
    """The Jacobi correction of particle (i, j): the projections of all its simulated links (eq. 3.3-3.4) from
    the old positions, averaged and times omega (a ti.func; 0 for a pinned particle)."""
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
        c.delta[i, j] = jacobi_gather(c, i, j, ndir, omega)
    for i, j in c.x:
        c.x[i, j] += c.delta[i, j]


@ti.kernel
def collide_only(c: ti.template(), cs: ti.template(), tol: ti.f32, fric: ti.f32):
    """The collider pass alone (eq. 3.7): every particle projected out of the colliders cs, tol metres off
    their surfaces, with friction coefficient fric."""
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
A_DT, A_DAMP, A_WIND, A_VMAX, A_ALPHA, A_OMEGA, A_TOL, A_MU, A_TEAR = range(9)   # (direct chains: a kernel variant)
