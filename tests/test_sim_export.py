"""Frames out (app/offscreen/export.py): `clothlab simulate/render --export obj|ply|npz` files read back — vertex and face
counts against the grid, uv in [0, 1], the live quads only, an untorn cloth one connected piece."""
import json
import struct

import numpy as np
import pytest

from clothlab.app.offscreen.export import Exporter, cloth_mesh
from clothlab.app.scene.scene_file import load_scene
from sim_helpers import world_for


def read_obj(path):
    v, vt, vn, f = [], [], [], []
    for line in path.read_text().splitlines():
        tag, *rest = line.split()
        if tag == "v":
            v.append([float(a) for a in rest])
        elif tag == "vt":
            vt.append([float(a) for a in rest])
        elif tag == "vn":
            vn.append([float(a) for a in rest])
        elif tag == "f":
            idx = [[int(b) for b in a.split("/")] for a in rest]
            assert all(len(set(i)) == 1 for i in idx)          # position, uv and normal share the index
            f.append([i[0] - 1 for i in idx])
    return {"positions": np.array(v), "uv": np.array(vt), "normals": np.array(vn), "faces": np.array(f, int)}


def read_ply(path):
    data = path.read_bytes()
    head, body = data.split(b"end_header\n", 1)
    lines = head.decode("ascii").splitlines()
    assert lines[:2] == ["ply", "format binary_little_endian 1.0"]
    nv = int(next(ln for ln in lines if ln.startswith("element vertex")).split()[-1])
    nf = int(next(ln for ln in lines if ln.startswith("element face")).split()[-1])
    vert = np.frombuffer(body[: nv * 32], "<f4").reshape(nv, 8)
    faces, off = [], nv * 32
    for _ in range(nf):
        k = body[off]
        faces.append(struct.unpack_from(f"<{k}i", body, off + 1))
        off += 1 + 4 * k
    assert off == len(body)
    return {"positions": vert[:, :3], "normals": vert[:, 3:6], "uv": vert[:, 6:8], "faces": np.array(faces, int)}


def read_npz(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


READ = {"obj": read_obj, "ply": read_ply, "npz": read_npz}


def pieces(faces, n):
    """Connected pieces of the quads (two quads touch when they share a vertex), by union-find."""
    parent = list(range(n))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for f in faces:
        for b in f[1:]:
            ra, rb = find(int(f[0])), find(int(b))
            if ra != rb:
                parent[ra] = rb
    return len({find(int(v)) for v in np.unique(faces)})


def check_cloth(mesh, nx, ny, quads=None):
    n = nx * ny
    assert mesh["positions"].shape == (n, 3) and mesh["normals"].shape == (n, 3) and mesh["uv"].shape == (n, 2)
    assert mesh["faces"].shape == ((nx - 1) * (ny - 1) if quads is None else quads, 4)
    assert mesh["uv"].min() >= 0.0 and mesh["uv"].max() <= 1.0
    np.testing.assert_allclose(np.linalg.norm(mesh["normals"], axis=1), 1.0, atol=1e-4)
    f = mesh["faces"]
    assert f.min() >= 0 and f.max() < n
    # the quads are the grid's: uv of their corners are neighbours one cell apart
    du = np.abs(np.diff(mesh["uv"][f], axis=1)).sum(-1)
    np.testing.assert_allclose(du, 1.0 / (nx - 1), rtol=1e-4)


def test_simulate_export_obj_every_k_steps(run_cli, tmp_path):
    out = tmp_path / "sim"
    r = run_cli("simulate", "--scene", "hang", "--seconds", "0.06", "--res", "12", "--export", "obj",
                "--every", "3", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    files = sorted(out.glob("cloth_*.obj"))
    assert [p.name for p in files] == ["cloth_00000.obj", "cloth_00001.obj"]    # 6 steps, every 3rd
    last = read_obj(files[-1])
    check_cloth(last, 12, 12)
    assert pieces(last["faces"], 144) == 1                   # untorn: one connected piece
    # the last export is the final state (6 decimals in the text)
    np.testing.assert_allclose(last["positions"], np.load(out / "positions.npy").reshape(-1, 3), atol=2e-6)
    col = read_obj(out / "colliders.obj")
    assert len(col["faces"]) > 0 and col["faces"].shape[1] == 3
    assert json.loads((out / "metrics.json").read_text())["steps"] == 6


@pytest.mark.parametrize("fmt", ["ply", "npz", "obj"])
def test_export_formats_read_back_with_holes_left_out(fmt, tmp_path):
    w = world_for(load_scene("tear", res=24))
    w.advance(3)
    alive = int(w.cloth.quad_alive.to_numpy().sum())
    assert 0 < alive < 23 * 23                               # the mask's holes remove quads
    ex = Exporter(tmp_path, fmt)
    path = ex.frame(w)
    mesh = READ[fmt](path)
    check_cloth(mesh, 24, 24, quads=alive)
    np.testing.assert_allclose(mesh["positions"], w.cloth.x.to_numpy().reshape(-1, 3), atol=1e-5)
    ref = cloth_mesh(w.cloth)
    np.testing.assert_array_equal(np.sort(mesh["faces"], 0), np.sort(ref["faces"], 0))
    act = w.cloth.active.to_numpy().ravel().astype(bool)
    assert act[np.unique(mesh["faces"])].all()                # no face touches a particle in a hole
    assert (tmp_path / f"colliders.{fmt}").is_file()


def test_render_export_writes_a_mesh_per_frame(run_cli, tmp_path):
    out = tmp_path / "frames"
    r = run_cli("render", "--scene", "hang", "--res", "10", "--frames", "2", "--width", "64", "--height", "36",
                "--no-shadows", "--export", "npz", "--out", f"{out}/")
    assert r.returncode == 0, r.stderr[-2000:]
    assert sorted(p.name for p in out.glob("cloth_*.npz")) == ["cloth_00000.npz", "cloth_00001.npz"]
    assert (out / "colliders.npz").is_file() and (out / "frame_00001.png").is_file()
    m = read_npz(out / "cloth_00001.npz")
    check_cloth(m, 10, 10)
    assert float(m["time_s"]) > 0.0
