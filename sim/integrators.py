"""Time integration (docs/theory.md, eq. 3.9-3.14): Verlet (eq. 3.14) for the constraint solvers and, as the foil,
explicit Euler with springs (eq. 3.1, 3.9-3.10).

Accelerations (algorithm 3.1): a = gravity + wind, wind per particle w_i = s (n_i . r) n_i (eq. 3.5).
Pinned / grabbed particles (r = 0) bypass gravity and wind; grabbed ones are placed at their target.
"""
import taichi as ti


@ti.func
def wind_accel(n, ws, wr):
    """eq. 3.5: w_i = s (n_i . r) n_i — zero where the normal is perpendicular to the wind."""
    return ws * n.dot(wr) * n


@ti.func
def verlet_particle(c: ti.template(), i, j, dt, damp, ws, vmax):
    """x^{n+1} = x^n + (x^n - x^{n-1}) damping + a dt^2  (eq. 3.14), a = gravity + wind (eq. 3.5).
    Pinned particles stay exactly put, grabbed ones go to their target, particles in holes are left as they are.
    Written without branches (every particle computes the free step, selects pick what it keeps): a load or
    store under an `if` keeps LLVM from vectorizing the loop, and selects give the same values (~4x faster)."""
    p = c.x[i, j]
    pp = c.x_prev[i, j]
    v = (p - pp) * damp
    lim = vmax * dt
    sp2 = v.norm_sqr()
    v *= ti.select(sp2 > lim * lim, lim / ti.sqrt(sp2), 1.0)   # robustness: no step moves faster than vmax
    a = c.accel[0] + wind_accel(c.normal[i, j], ws, c.accel[1])
    x_new = ti.select(c.inv_mass[i, j] != 0.0, p + v + a * dt * dt, p)
    x_new = ti.select(c.grabbed[i, j] == 1, c.grab_target[i, j], x_new)
    active = c.active[i, j] == 1
    c.x_prev[i, j] = ti.select(active, p, pp)
    c.x[i, j] = ti.select(active, x_new, p)


@ti.kernel
def verlet_predict(c: ti.template(), dt: ti.f32, damp: ti.f32, ws: ti.f32, vmax: ti.f32):
    """The Verlet step of every particle (eq. 3.14, verlet_particle): damping damp, wind strength ws, speed
    capped at vmax m/s, step dt seconds."""
    for i, j in c.x:
        verlet_particle(c, i, j, dt, damp, ws, vmax)


@ti.kernel
def explicit_euler_step(c: ti.template(), cs: ti.template(), ndir: ti.i32, dt: ti.f32, damp: ti.f32,
                        k: ti.f32, m: ti.f32, ws: ti.f32, tol: ti.f32, fric: ti.f32):
    """Springs f_ij = k (|x_j - x_i| - l_ij)(x_j - x_i)/|x_j - x_i| (eq. 3.1) on every link, then
    v^{n+1} = v^n + a dt (eq. 3.9), x^{n+1} = x^n + v^{n+1} dt (eq. 3.10). Stable only for
    dt < 2 / omega_max (omega_max^2 >= k/m): larger steps explode, which is the point."""
    nx, ny = c.x.shape[0], c.x.shape[1]
    for i, j in c.x:
        if c.active[i, j] == 1 and c.inv_mass[i, j] > 0.0:
            pi = c.x[i, j]
            f = ti.Vector([0.0, 0.0, 0.0])
            for d in range(ndir):
                o = c.dirs[d]
                if c.link_on[d, i, j] == 1:
                    q = c.x[i + o[0], j + o[1]] - pi
                    l = q.norm()
                    if l > 1e-12:
                        f += k * (l - c.rest[d, i, j]) / l * q
                a, b = i - o[0], j - o[1]
                if 0 <= a < nx and 0 <= b < ny:
                    if c.link_on[d, a, b] == 1:
                        q = c.x[a, b] - pi
                        l = q.norm()
                        if l > 1e-12:
                            f += k * (l - c.rest[d, a, b]) / l * q
            acc = f / m + c.accel[0] + wind_accel(c.normal[i, j], ws, c.accel[1])
            c.v[i, j] = c.v[i, j] * damp + acc * dt
        else:
            c.v[i, j] = ti.Vector([0.0, 0.0, 0.0])
    for i, j in c.x:
        if c.active[i, j] == 1:
            c.x_prev[i, j] = c.x[i, j]
            if c.grabbed[i, j] == 1:
                c.x[i, j] = c.grab_target[i, j]
            elif c.inv_mass[i, j] > 0.0:
                c.x[i, j] += c.v[i, j] * dt
    for i, j in c.x:
        if c.active[i, j] == 1 and c.inv_mass[i, j] > 0.0:
            p, n = cs.project(c.x[i, j], tol)
            if n.norm_sqr() > 0.0:
                c.x[i, j] = p
                v = c.v[i, j]
                vn = v.dot(n)
                if vn < 0.0:
                    v -= vn * n
                c.v[i, j] = v - fric * (v - v.dot(n) * n)
