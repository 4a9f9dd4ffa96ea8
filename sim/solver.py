"""The fused step kernels of the Verlet/constraint solvers (algorithm 3.1, rotated: integrate, relax, collide).

A kernel launch has a fixed CPU cost (docs/performance.md), so the work of a step is fused:
- `serial_step_kernel`: the whole fixed step — every substep's Verlet predict (eq. 3.14), every iteration's link
  sweeps (eq. 3.3-3.4, sim/gauss_seidel.py) and collider pass, the normals (eq. 3.5) — is ONE launch
  running on the calling thread. Grids up to `serial_max_particles` use it: on 2 shared cores a parallel
  loop's thread-pool hand-off costs more than it saves on a small grid.
- `iteration_kernel`: one relaxation iteration (or XPBD substep) per launch, each phase a parallel top-level loop
  (link directions split into `parts` disjoint ranges of chains); larger grids, the GPU, Jacobi and
  self-collision (whose spatial hash runs between iterations) use it.
Scalars come from c.step_args (slots A_* of sim/constraints.py) so a launch passes only a few flags.
"""
import taichi as ti

from .colliders import ColliderSet
from .constraints import (A_ALPHA, A_DAMP, A_DT, A_MU, A_OMEGA, A_TEAR, A_TOL, A_VMAX, A_WIND,
                             jacobi_gather, collide_particle, collide_particle_flat)
from .gauss_seidel import column_link_data, order, sweep, sweep_all
from .integrators import verlet_particle
from .tearing import serial_check
from .tethers import gather_anchors, tether_particle, tether_particle_flat


@ti.func
def _predict(c: ti.template(), i, j):
    verlet_particle(c, i, j, c.step_args[A_DT], c.step_args[A_DAMP], c.step_args[A_WIND], c.step_args[A_VMAX])


def serial_step_kernel(c, cs, ndir, tethers=0, torn=None, kinds=None, direct=True):
    """Kernel(nsub, iters, normals, nsteps): `nsteps` fixed steps of gauss-seidel (nsub = 1, `iters` iterations)
    or xpbd (`nsub` substeps x 1 iteration) on one thread, in one launch (World.advance runs a frame's steps
    so when nothing acts between them). It closes over the fields of cloth c and colliders cs (a template
    argument would cost Python time at every launch). tethers: the tether slots in use (sim/tethers.py; 0
    compiles no tether code). torn: a 0-d i32 field, or None: with it, each step ends with the tearing check
    (sim/tearing.serial_check, threshold step_args[A_TEAR]) and adds the links it broke to torn[None].
    kinds: the colliders' kinds (ColliderSet.kinds; default: those cs holds now); the kernel is built for them.
    direct: the stretch chains solved directly (SimParams.direct_chains): the kernel holds one of the two sweeps."""
    tear = torn is not None
    kinds = tuple(cs.kinds if kinds is None else kinds)

    @ti.kernel
    def step_serial(nsub: ti.i32, iters: ti.i32, normals: ti.i32, nsteps: ti.i32):
        _step_body(c, cs, ndir, tethers, tear, torn, kinds, bool(direct), nsub, iters, normals, nsteps)
    return step_serial


def iteration_kernel(c, cs, ndir, jacobi, serial, parts, tethers=0, direct=True):
    """Kernel(predict, rev, normals): one iteration (see _iteration_body), closing over c and cs; direct as in
    serial_step_kernel."""
    @ti.kernel
    def iteration(predict: ti.i32, rev: ti.i32, normals: ti.i32):
        _iteration_body(c, cs, ndir, jacobi, serial, parts, tethers, bool(direct), predict, rev, normals)
    return iteration


@ti.func
def _step_body(c: ti.template(), cs: ti.template(), ndir: ti.template(), tethers: ti.template(),
               tear: ti.template(), torn: ti.template(), kinds: ti.template(), direct: ti.template(), nsub, iters,
               normals, nsteps):
    ti.loop_config(serialize=True)
    for _ in range(nsteps):
        alpha_hat = c.step_args[A_ALPHA]
        tol, mu = c.step_args[A_TOL], c.step_args[A_MU]
        column_link_data(c, 0, c.nx, ndir)
        for s in range(nsub):
            for i in range(c.nx):                       # a := gravity + wind (eq. 3.5); Verlet (eq. 3.14)
                for j in range(c.ny):
                    _predict(c, i, j)
            if ti.static(tethers > 0 and ColliderSet.flat(kinds)):
                if s == 0:                              # the anchors' positions, for the step's tether passes
                    for i in range(c.nx):
                        gather_anchors(c, i, tethers)
            for it in range(iters):
                sweep_all(c, ndir, it % 2, alpha_hat, direct)   # distance constraints (eq. 3.3-3.4)
                _contact_pass(c, cs, tethers, kinds, tol, mu)   # tethers (eq. T.1), collisions (eq. 3.7 ...)
        if normals == 1:                                # for the next step's wind and for lighting
            for i in range(c.nx):
                for j in range(c.ny):
                    c.normal[i, j] = c.normal_at(i, j)
        if ti.static(tear):                             # tearing (moves no particle: the normals hold)
            torn[None] += serial_check(c, ndir, c.step_args[A_TEAR])


@ti.func
def _contact_pass(c: ti.template(), cs: ti.template(), tethers: ti.template(), kinds: ti.template(), tol, mu):
    """The tether and collision constraints of every particle, row by row. With only a ground and spheres
    (ColliderSet.flat) the tethers and then the collisions of a row are each a loop without branches, 8
    particles at a time, the tethers reading their anchors from the step's copy (sim/tethers.gather_anchors).
    Splitting the two changes nothing: a tether moves only its own free particle and reads only anchors,
    which no collision moves."""
    for i in range(c.nx):
        if ti.static(ColliderSet.flat(kinds)):
            if ti.static(tethers > 0):
                for j in range(c.ny):
                    tether_particle_flat(c, i, j, tethers)
            if ti.static(kinds[0] > 0 or kinds[3] > 0):          # (no collider: nothing to do)
                for j in range(c.ny):
                    collide_particle_flat(c, cs, i, j, tol, mu, kinds[3] > 0, kinds[0])
        else:
            for j in range(c.ny):
                tether_particle(c, i, j, tethers)
                collide_particle(c, cs, i, j, tol, mu)


@ti.func
def _iteration_body(c: ti.template(), cs: ti.template(), ndir: ti.template(), jacobi: ti.template(),
                    serial: ti.template(), parts: ti.template(), tethers: ti.template(), direct: ti.template(), predict,
                    rev, normals):
    """One launch = [Verlet predict] + one relaxation iteration + the tether and collision pass [+ normals].
    The flags act inside the loop bodies so every loop stays top-level (parallel); a loop whose flag is off
    costs one empty task. serial = True runs every loop on the calling thread."""
    ti.loop_config(serialize=serial)
    for i, j in ti.ndrange(c.nx, c.ny):
        if predict == 1:
            _predict(c, i, j)
    if ti.static(not jacobi):
        ti.loop_config(serialize=serial, block_dim=1)
        for p in range(parts):
            column_link_data(c, p * c.nx // parts, (p + 1) * c.nx // parts, ndir)
    if ti.static(jacobi):
        ti.loop_config(serialize=serial)
        for i, j in ti.ndrange(c.nx, c.ny):
            c.delta[i, j] = jacobi_gather(c, i, j, ndir, c.step_args[A_OMEGA])
        ti.loop_config(serialize=serial)
        for i, j in ti.ndrange(c.nx, c.ny):
            c.x[i, j] += c.delta[i, j]
    else:
        for d in ti.static(order(ndir)):
            ti.loop_config(serialize=serial, block_dim=1)   # one task per part (the default groups 32)
            for p in range(parts):
                sweep(c, d, p, parts, rev, c.step_args[A_ALPHA], direct)
    ti.loop_config(serialize=serial)
    for i, j in ti.ndrange(c.nx, c.ny):
        tether_particle(c, i, j, tethers)
        collide_particle(c, cs, i, j, c.step_args[A_TOL], c.step_args[A_MU])
    ti.loop_config(serialize=serial)
    for i, j in ti.ndrange(c.nx, c.ny):
        if normals == 1:
            c.normal[i, j] = c.normal_at(i, j)
