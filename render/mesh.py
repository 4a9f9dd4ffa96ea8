"""Meshes the renderer draws: the cloth grid (bound to the simulator's fields, refreshed by a kernel
every frame) and static meshes built once in numpy and uploaded once (UV sphere, terrain, ground
plane, boxes, cylinders, test quads).

Every vertex has position, normal, tangent t = ∂p/∂u (eq. 2.12; b = n × t is formed per pixel) and uv.
"""
from dataclasses import dataclass, field

import numpy as np
import taichi as ti


@dataclass
class Surface:
    """Per-object shading parameters (eq. 2.10 coefficients for objects without material maps): color T, ka
    K_A, kd K_D, ks K_S, exponent (Blinn-Phong); textured: the cloth material's maps instead; masked: alpha test
    against the hole mask; two_sided: the back shaded with the flipped normal; checker: checkerboard cell size in
    uv units (0 = none); reflect: Fresnel sky reflection strength."""
    color: tuple = (0.7, 0.7, 0.7)     # T (constant texture colour)
    ka: float = 1.0                    # K_A
    kd: float = 1.0                    # K_D
    ks: float = 0.0                    # K_S
    exponent: float = 32.0
    textured: bool = False             # use the cloth material's maps (albedo/ambient/specular/normal)
    masked: bool = False               # alpha test against the hole mask (and dead quads for the cloth)
    two_sided: bool = False            # shade the back side with the flipped normal (cloth)
    checker: float = 0.0               # >0: checkerboard with this cell size in uv units (ground)
    reflect: float = 0.0               # Fresnel sky reflection strength (the sphere, fig. 2.8)


@dataclass
class MeshData:
    """A static mesh: per vertex pos (N, 3), unit normal nrm, unit tangent tan (perpendicular to nrm,
    eq. 2.12) and uv (N, 2); tris (M, 3) vertex ids; surface (Surface) and name."""
    pos: np.ndarray            # (N, 3)
    nrm: np.ndarray            # (N, 3) unit
    tan: np.ndarray            # (N, 3) unit, ⟂ nrm
    uv: np.ndarray             # (N, 2)
    tris: np.ndarray           # (M, 3) int
    surface: Surface = field(default_factory=Surface)
    name: str = "mesh"


def _unit(v, fallback):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), fallback)


def _frame(du, dv):
    """Normal ∝ ∂p/∂u × ∂p/∂v and tangent = ∂p/∂u orthogonalised against it (eq. 2.12)."""
    n = _unit(np.cross(du, dv), np.array([0.0, 1.0, 0.0]))
    t = du - n * np.sum(du * n, axis=-1, keepdims=True)
    return n, _unit(t, np.array([1.0, 0.0, 0.0]))


def grid_tris(nx, ny):
    """Two triangles per grid quad (i, j): (a, b, c), (a, c, d), vertex id i*ny + j; winding gives ∂u × ∂v."""
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    a = (i * ny + j).ravel()
    b, c, d = a + ny, a + ny + 1, a + 1
    return np.stack([np.stack([a, b, c], 1), np.stack([a, c, d], 1)], 1).reshape(-1, 3).astype(np.int32)


def grid_mesh(p, uv, surface, name):
    """Mesh of an (nx, ny, 3) grid of points with (nx, ny, 2) uvs; frames from finite differences."""
    du = np.gradient(p, axis=0)
    dv = np.gradient(p, axis=1)
    n, t = _frame(du, dv)
    nx, ny = p.shape[:2]
    return MeshData(p.reshape(-1, 3), n.reshape(-1, 3), t.reshape(-1, 3), uv.reshape(-1, 2), grid_tris(nx, ny),
                    surface, name)


def quad_mesh(corner, edge_u, edge_v, n=1, surface=None, name="quad"):
    """Parallelogram corner + s·edge_u + t·edge_v, (s, t) = uv ∈ [0, 1]², n×n cells."""
    s, t = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    p = np.asarray(corner, float) + s[..., None] * np.asarray(edge_u, float) + t[..., None] * np.asarray(edge_v, float)
    return grid_mesh(p, np.stack([s, t], -1), surface or Surface(), name)


def uv_sphere(center, radius, stacks=32, slices=64, surface=None):
    """UV sphere; u around the y axis, v from the south to the north pole (normals point outwards)."""
    u, v = np.meshgrid(np.linspace(0, 1, slices + 1), np.linspace(0, 1, stacks + 1), indexing="ij")
    phi, th = 2 * np.pi * u, np.pi * (v - 0.5)
    d = np.stack([np.cos(th) * np.cos(phi), np.sin(th), -np.cos(th) * np.sin(phi)], -1)
    p = np.asarray(center, float) + radius * d
    tan = np.stack([-np.sin(phi), 0 * phi, -np.cos(phi)], -1)     # ∂d/∂u direction, defined at the poles too
    m = MeshData(p.reshape(-1, 3), d.reshape(-1, 3), tan.reshape(-1, 3), np.stack([u, v], -1).reshape(-1, 2),
                 grid_tris(slices + 1, stacks + 1), surface or Surface((0.8, 0.8, 0.82), 1.0, 0.9, 0.5, 64.0,
                                                                        reflect=1.0), "sphere")
    return m


def ground_plane(y=0.0, half_size=25.0, center=(0.0, 0.0), cells=24, surface=None):
    """Finite, tessellated ground (tessellated so no triangle is huge: load balance and near clipping)."""
    cx, cz = center
    s = half_size
    # Grid over x (u) and −z (v) so that ∂u × ∂v = +y.
    m = quad_mesh((cx - s, y, cz + s), (2 * s, 0, 0), (0, 0, -2 * s), cells,
                  surface or Surface((0.55, 0.56, 0.52), 1.0, 0.9, 0.05, 16.0, checker=1.0), "ground")
    m.uv = m.uv * (2 * s)          # uv in metres: a 1 m checker
    return m


def terrain_mesh(heights, model, max_res=256, surface=None):
    """A height-field mesh: `heights` (rows, cols) in [0, 1], `model` 4x4 from terrain-local (x along columns,
    z along rows, y = height) to world; the same data a height-field collider collides with."""
    h = np.asarray(heights, np.float64)
    step = max(1, int(np.ceil(max(h.shape) / max_res)))
    hs = h[::step, ::step]
    rows, cols = hs.shape
    lx = np.linspace(0, 1, cols) if cols > 1 else np.zeros(1)
    lz = np.linspace(0, 1, rows) if rows > 1 else np.zeros(1)
    # Grid index i along columns (local x), j along rows reversed so ∂u × ∂v points to +y for a standard model.
    X, Z = np.meshgrid(lx, lz[::-1], indexing="ij")
    Y = hs[::-1].T
    loc = np.stack([X, Y, Z, np.ones_like(X)], -1)
    p = (loc @ np.asarray(model, float).T)[..., :3]
    uv = np.stack([X, 1 - Z], -1) * 8.0
    m = grid_mesh(p, uv, surface or Surface((0.42, 0.5, 0.32), 1.0, 0.9, 0.02, 8.0, checker=0.0), "terrain")
    if np.mean(m.nrm[:, 1]) < 0:   # a mirrored model flips the winding: keep normals pointing up
        m.nrm, m.tris = -m.nrm, m.tris[:, ::-1].copy()
    return m


def box_mesh(lo, hi, surface=None):
    """The axis-aligned box between corners lo and hi: six outward-facing quads (default surface: brown)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    e = hi - lo
    faces = [  # corner, edge_u, edge_v with edge_u × edge_v pointing outwards
        (lo, (0, 0, e[2]), (0, e[1], 0)), (lo + (e[0], 0, 0), (0, e[1], 0), (0, 0, e[2])),
        (lo, (e[0], 0, 0), (0, 0, e[2])), (lo + (0, e[1], 0), (0, 0, e[2]), (e[0], 0, 0)),
        (lo, (0, e[1], 0), (e[0], 0, 0)), (lo + (0, 0, e[2]), (e[0], 0, 0), (0, e[1], 0))]
    return merge([quad_mesh(c, u, v, 2) for c, u, v in faces], surface or Surface((0.6, 0.45, 0.3), 1.0, 0.9, 0.1),
                 "box")


def cylinder_mesh(center, radius, height, slices=48, surface=None):
    """A capped cylinder, axis y, base disc centred at center: side of `slices` segments and two caps."""
    c = np.asarray(center, float)
    u, v = np.meshgrid(np.linspace(0, 1, slices + 1), np.linspace(0, 1, 2), indexing="ij")
    phi = 2 * np.pi * u
    d = np.stack([np.cos(phi), 0 * phi, -np.sin(phi)], -1)
    side = grid_mesh(c + radius * d + np.stack([0 * v, v * height, 0 * v], -1), np.stack([u, v], -1), Surface(), "side")
    side.nrm = d.reshape(-1, 3)
    caps = []
    for y, sgn in ((height, 1.0), (0.0, -1.0)):
        r, a = np.meshgrid(np.linspace(0, 1, 2), np.linspace(0, 1, slices + 1), indexing="ij")
        ang = 2 * np.pi * a * sgn
        p = c + np.stack([radius * r * np.cos(ang), 0 * r + y, -radius * r * np.sin(ang)], -1)
        cap = grid_mesh(p, np.stack([r, a], -1), Surface(), "cap")
        cap.nrm[:] = (0, sgn, 0)
        cap.tan[:] = (1, 0, 0)
        caps.append(cap)
    return merge([side] + caps, surface or Surface((0.5, 0.5, 0.6), 1.0, 0.9, 0.2), "cylinder")


def merge(meshes, surface, name):
    """One MeshData of several (vertex ids renumbered), with this surface and name."""
    offs = np.cumsum([0] + [len(m.pos) for m in meshes])
    return MeshData(np.concatenate([m.pos for m in meshes]), np.concatenate([m.nrm for m in meshes]),
                    np.concatenate([m.tan for m in meshes]), np.concatenate([m.uv for m in meshes]),
                    np.concatenate([m.tris + o for m, o in zip(meshes, offs)]), surface, name)


# ---------------------------------------------------------------------------------------------
# cloth: refreshed from the simulator's fields every frame (one loop in the renderer's frame launch)

@ti.func
def cloth_frame(x: ti.template(), i, j, nx, ny):
    """Central-difference ∂p/∂u, ∂p/∂v (one-sided at the border): n = ∂u × ∂v normalised, t = ∂u ⟂ n (eq. 2.12)."""
    ip, im = ti.min(i + 1, nx - 1), ti.max(i - 1, 0)
    jp, jm = ti.min(j + 1, ny - 1), ti.max(j - 1, 0)
    du = x[ip, j] - x[im, j]
    dv = x[i, jp] - x[i, jm]
    n = du.cross(dv)
    ln = n.norm()
    if ln > 1e-12:
        n = n / ln
    else:
        n = ti.Vector([0.0, 1.0, 0.0])
    t = du - n * n.dot(du)
    lt = t.norm()
    if lt > 1e-12:
        t = t / lt
    else:  # degenerate: any unit vector ⟂ n
        t = ti.Vector([1.0, 0.0, 0.0]) if ti.abs(n[0]) < 0.9 else ti.Vector([0.0, 0.0, 1.0])
        t = (t - n * n.dot(t)).normalized()
    return n, t


@ti.func
def cloth_vertex(x: ti.template(), i, j, nx, ny, vpos: ti.template(), vnrm: ti.template(), vtan: ti.template()):
    """Vertex i·ny + j of the cloth's mesh (position, normal, tangent) from particle (i, j) of its field x. The
    renderer runs it over the grid in the launch that sets the frame's constants (Renderer._set_frame)."""
    n, t = cloth_frame(x, i, j, nx, ny)
    v = i * ny + j
    vpos[v] = x[i, j]
    vnrm[v] = n
    vtan[v] = t


def cloth_uv(nx, ny):
    """u = i/(nx−1), v = j/(ny−1) (docs/ARCHITECTURE.md)."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    return np.stack([i / max(nx - 1, 1), j / max(ny - 1, 1)], -1).reshape(-1, 2)
