"""Frames out: the cloth as a mesh file per frame (OBJ, PLY or NPZ), the colliders once, for Blender / MeshLab.

The cloth mesh of a frame: one vertex per particle (flat id i*ny + j, so vertex k of every frame is the
same particle) with its position, normal and uv = (i/(nx-1), j/(ny-1)) in [0, 1], and one quad face per
quad that is still alive (`Cloth.quad_alive`: quads in holes or across a tear are left out). Quads are
wound (i, j) -> (i+1, j) -> (i+1, j+1) -> (i, j+1), counter-clockwise seen from the particle normals.

- OBJ: text, `v`, `vt`, `vn`, `f a/a/a ...` (1-based), one object.
- PLY: binary little endian, vertex properties x y z nx ny nz s t (float32), faces as uchar-counted int32 lists.
- NPZ: numpy arrays positions (N, 3), normals (N, 3), uv (N, 2), faces (F, 4) int32 (0-based), grid (nx, ny),
  time_s; the colliders file holds positions, normals, uv, faces (M, 3) triangles and mesh_start (first
  vertex of each collider mesh).
The colliders (sphere, terrain, boxes, cylinders, ground) are written once, as triangles, in the same format.
Every file is written atomically (a finished file or none).
"""
from pathlib import Path

import numpy as np

FORMATS = ("obj", "ply", "npz")


def cloth_mesh(cloth) -> dict:
    """positions, normals, uv (per particle) and the live quads of a sim.cloth.Cloth, as numpy arrays."""
    nx, ny = cloth.nx, cloth.ny
    cloth.update_normals()
    pos = cloth.x.to_numpy().reshape(-1, 3).astype(np.float32)
    nrm = cloth.normal.to_numpy().reshape(-1, 3).astype(np.float32)
    u, v = np.meshgrid(np.arange(nx) / max(nx - 1, 1), np.arange(ny) / max(ny - 1, 1), indexing="ij")
    uv = np.stack([u.ravel(), v.ravel()], 1).astype(np.float32)
    alive = cloth.quad_alive.to_numpy()[: max(nx - 1, 0), : max(ny - 1, 0)]
    qi, qj = np.nonzero(alive == 1)
    a = (qi * ny + qj).astype(np.int32)
    faces = np.stack([a, a + ny, a + ny + 1, a + 1], 1).astype(np.int32)
    return {"positions": pos, "normals": nrm, "uv": uv, "faces": faces, "grid": np.array([nx, ny], np.int32)}


def collider_mesh(colliders) -> dict:
    """The colliders' meshes (app/scene/world_view.py) merged into one triangle mesh."""
    from clothlab.app.scene.world_view import collider_meshes

    meshes = collider_meshes(colliders)
    pos, nrm, uv, tris, start = [], [], [], [], []
    n = 0
    for m in meshes:
        start.append(n)
        pos.append(np.asarray(m.pos, np.float32))
        nrm.append(np.asarray(m.nrm, np.float32))
        uv.append(np.asarray(m.uv, np.float32))
        tris.append(np.asarray(m.tris, np.int64) + n)
        n += len(m.pos)
    if not meshes:
        z = np.zeros((0, 3), np.float32)
        return {"positions": z, "normals": z, "uv": np.zeros((0, 2), np.float32),
                "faces": np.zeros((0, 3), np.int32), "mesh_start": np.zeros(0, np.int32)}
    return {"positions": np.concatenate(pos), "normals": np.concatenate(nrm), "uv": np.concatenate(uv),
            "faces": np.concatenate(tris).astype(np.int32), "mesh_start": np.array(start, np.int32)}


# ---------------------------------------------------------------------------------------------- writers

def _rows(prefix, a, fmt):
    """One text line per row of a, formatted in one C-level operation (no Python loop over rows)."""
    if len(a) == 0:
        return ""
    line = prefix + " " + " ".join([fmt] * a.shape[1]) + "\n"
    return (line * len(a)) % tuple(a.ravel().tolist())


def obj_text(mesh) -> str:
    f = mesh["faces"] + 1
    head = f"# clothlab mesh: {len(mesh['positions'])} vertices, {len(f)} faces\n"
    return (head + _rows("v", mesh["positions"], "%.6f") + _rows("vt", mesh["uv"], "%.6f")
            + _rows("vn", mesh["normals"], "%.6f") + _face_rows(f))


def _face_rows(f):
    """f a/a/a b/b/b ...: position, uv and normal share the (1-based) index."""
    if len(f) == 0:
        return ""
    line = "f " + " ".join(["%d/%d/%d"] * f.shape[1]) + "\n"
    return (line * len(f)) % tuple(np.repeat(f, 3, axis=1).ravel().tolist())


def ply_bytes(mesh) -> bytes:
    pos, nrm, uv, f = mesh["positions"], mesh["normals"], mesh["uv"], mesh["faces"]
    k = f.shape[1] if f.ndim == 2 else 3
    head = ("ply\nformat binary_little_endian 1.0\ncomment clothlab mesh\n"
            f"element vertex {len(pos)}\n"
            "property float x\nproperty float y\nproperty float z\n"
            "property float nx\nproperty float ny\nproperty float nz\n"
            "property float s\nproperty float t\n"
            f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n").encode("ascii")
    vert = np.concatenate([pos, nrm, uv], 1).astype("<f4")
    face = np.zeros(len(f), dtype=[("n", "u1"), ("v", "<i4", (k,))])
    face["n"] = k
    face["v"] = f
    return head + vert.tobytes() + face.tobytes()


def write_mesh(path, mesh, fmt: str):
    """Write one mesh dict in fmt ('obj', 'ply', 'npz') to path, atomically."""
    from clothlab.app.offscreen.atomic import atomic_file

    if fmt not in FORMATS:
        raise ValueError(f"export format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    with atomic_file(path) as tmp:
        if fmt == "obj":
            Path(tmp).write_text(obj_text(mesh))
        elif fmt == "ply":
            Path(tmp).write_bytes(ply_bytes(mesh))
        else:
            with open(tmp, "wb") as fh:          # a file object: np.savez must not append ".npz"
                np.savez(fh, **mesh)
    return Path(path)


def export_cloth(world, path, fmt=None):
    """Write the cloth of a `clothlab.sim.world.World` as it is now to `path`, atomically: OBJ, PLY or NPZ
    (fmt, else the path's suffix), one vertex per particle with its normal and uv, one quad per live quad
    (module docstring). Refuses (ValueError) another format. Returns the path."""
    fmt = (fmt or Path(path).suffix.lstrip(".")).lower()
    return write_mesh(path, cloth_mesh(world.cloth), fmt)


class Exporter:
    """Writes `cloth_NNNNN.FMT` per exported frame and `colliders.FMT` once into a folder."""

    def __init__(self, folder, fmt: str, every: int = 1):
        if fmt not in FORMATS:
            raise ValueError(f"export format must be one of {', '.join(FORMATS)}, got {fmt!r}")
        self.folder, self.fmt, self.every = Path(folder), fmt, max(1, int(every))
        self.count = 0
        self._colliders_done = False

    def colliders(self, world, path=None):
        if not self._colliders_done:
            write_mesh(path or self.folder / f"colliders.{self.fmt}", collider_mesh(world.colliders), self.fmt)
            self._colliders_done = True

    def frame(self, world, index=None, path=None):
        """Write the cloth now (as frame `index`, default the running count); colliders with the first."""
        self.colliders(world)
        k = self.count if index is None else int(index)
        mesh = cloth_mesh(world.cloth)
        mesh["time_s"] = np.array(world.time, np.float64)
        if self.fmt != "npz":
            mesh.pop("time_s")
        out = write_mesh(path or self.folder / f"cloth_{k:05d}.{self.fmt}", mesh, self.fmt)
        self.count += 1
        return out
