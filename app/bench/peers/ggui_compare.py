"""Our moving-camera full redraw against GGUI's own `scene.mesh` frame (Lambert only) on the same meshes.

GGUI draws in its own process (app/bench/peers/ggui_frame.py: its Vulkan window cannot disturb our Taichi runtime).
`full_redraw_vs_ggui` keeps that process open and alternates blocks of frames: GGUI's, then ours, then GGUI's
again... Each round's ratio compares two medians measured seconds apart, so the machine's load, which drifts
over minutes on a shared host (the same full redraw measured 58–118 ms in runs minutes apart here), hits both
sides alike; the reported ratio is the median of the rounds' ratios. Only one side runs at a time (the other
waits on its pipe), so they do not compete for the cores.
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile

import numpy as np


def write_meshes(bench, path):
    """The npz ggui_frame reads: 8 frames of the moving cloth, the colliders' meshes, the camera, a light where
    the sun is. Returns the triangle count."""
    from clothlab.app.scene.world_view import collider_meshes
    from clothlab.render.mesh import grid_tris

    w = bench.world
    bench.restore()
    frames = []
    for _ in range(8):
        w.step()
        frames.append(w.cloth.x.to_numpy().reshape(-1, 3))
    bench.restore()
    stat = collider_meshes(w.colliders)
    offs = np.cumsum([0] + [len(m.pos) for m in stat])
    sun = next((lt for lt in bench.rig.lights if getattr(lt, "direction", None) is not None), None)
    light_pos = (np.asarray(bench.camera.target) - 20.0 * np.asarray(sun.direction)) if sun is not None \
        else np.array([3.0, 6.0, 3.0])
    c = bench.camera
    tris = grid_tris(w.cloth.nx, w.cloth.ny)
    np.savez(path, cloth_frames=np.stack(frames), cloth_tris=tris,
             static_pos=np.concatenate([m.pos for m in stat]),
             static_tris=np.concatenate([m.tris + o for m, o in zip(stat, offs)]),
             eye=np.asarray(c.eye, float), target=np.asarray(c.target, float), up=np.asarray(c.up, float),
             fov=float(c.fov_deg), width=bench.base.width, height=bench.base.height, light_pos=light_pos)
    return int(len(tris) + sum(len(m.tris) for m in stat))


def _env():
    env = dict(os.environ)
    env.setdefault("VK_ICD_FILENAMES", "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")
    return env


def _error(stderr):
    return (stderr.strip().splitlines() or ["no output"])[-1]


def full_redraw_vs_ggui(bench, rounds, per_round):
    """`rounds` rounds of [GGUI: `per_round` frames, ours: bench_render.full_redraw_ms(bench, per_round)].
    Returns full_redraw_ms and ggui.ms_per_frame (medians over the rounds), ratio_full_redraw_over_ggui (the
    median of the rounds' ratios) and every round; with GGUI unavailable, ggui.error and no ratio."""
    from clothlab.app.bench.render.part import full_redraw_ms

    ours, theirs = [], []
    with tempfile.TemporaryDirectory() as td:
        path = os.path.join(td, "meshes.npz")
        n_tris = write_meshes(bench, path)
        p = subprocess.Popen([sys.executable, "-m", "clothlab.app.bench.peers.ggui_frame", path, "serve"], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
        try:
            ok = _read_line(p) == "ready"
            for _ in range(rounds if ok else 0):
                p.stdin.write(f"{per_round}\n")
                p.stdin.flush()
                line = _read_line(p)
                if not line.startswith("{"):      # the server died (its stderr says why)
                    break
                theirs.append(json.loads(line)["ms_per_frame"])
                ours.append(full_redraw_ms(bench, per_round))
            err = None if theirs else _error(_finish(p))
        finally:
            if p.poll() is None:
                _finish(p)
    out = {"full_redraw_ms": statistics.median(ours) if ours else full_redraw_ms(bench, per_round),
           "rounds": [{"full_redraw_ms": a, "ggui_ms": b, "ratio": a / b} for a, b in zip(ours, theirs)]}
    if err is not None:
        out["ggui"] = {"ms_per_frame": None, "error": err}
        return out
    out["ggui"] = {"ms_per_frame": statistics.median(theirs), "runs_ms": theirs, "triangles": n_tris,
                   "interleaved_rounds": len(theirs)}
    out["ratio_full_redraw_over_ggui"] = statistics.median(r["ratio"] for r in out["rounds"])
    return out


def _read_line(p):
    """The server's next answer: "ready" or a JSON line (Taichi's banner and other chatter skipped); "" at EOF."""
    while True:
        line = p.stdout.readline()
        if not line:
            return ""
        line = line.strip()
        if line == "ready" or line.startswith("{"):
            return line


def _finish(p):
    """End the server (an empty line, then EOF) and return what it wrote to stderr."""
    try:
        _, err = p.communicate(input="\n", timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        _, err = p.communicate()
    return err or ""
