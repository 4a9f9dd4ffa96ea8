"""GGUI's own `scene.mesh` frame (Lambert only) on the benchmark's meshes, in its own process.

    python -m app.bench.peers.ggui_frame MESHES.npz RUNS  ->  one JSON line {"ms_per_frame": ..., "runs_ms": [...]}
    python -m app.bench.peers.ggui_frame MESHES.npz serve ->  "ready", then per line N read: N frames' JSON line
                                                        (an empty line ends it; app/bench/peers/ggui_compare.py
                                                        interleaves these blocks with its own frames)

Run as a subprocess so the Vulkan window (offscreen, lavapipe) cannot disturb the Taichi runtime of the
benchmark. The npz holds `cloth_frames` (F, Nc, 3) (the cloth moves every frame, as in the app),
`cloth_tris`, `static_pos`, `static_tris`, the camera (eye, target, up, fov) and width/height.
One frame = upload the cloth vertices, scene.mesh for cloth and static geometry, canvas.scene, and the
read-back of the finished image (what forces lavapipe to finish the frame offscreen).
"""
import json
import statistics
import sys
import time

import numpy as np


def main(argv):
    path, serve = argv[0], argv[1] == "serve"
    runs = 0 if serve else max(int(argv[1]), 5)
    d = np.load(path)
    from clothlab.app import taichi_tuning
    from clothlab.app.taichi_tuning.tiinit import init_taichi

    taichi_tuning.apply()             # tuned as the clothlab command is
    init_taichi("cpu")
    import taichi as ti

    W, H = int(d["width"]), int(d["height"])
    window = ti.ui.Window("bench", (W, H), show_window=False, vsync=False)
    canvas = window.get_canvas()
    scene = window.get_scene() if hasattr(window, "get_scene") else ti.ui.Scene()
    cam = ti.ui.Camera()
    cam.position(*d["eye"])
    cam.lookat(*d["target"])
    cam.up(*d["up"])
    cam.fov(float(d["fov"]))

    frames = d["cloth_frames"].astype(np.float32)
    cv = ti.Vector.field(3, ti.f32, shape=frames.shape[1])
    ci = ti.field(ti.i32, shape=d["cloth_tris"].size)
    ci.from_numpy(d["cloth_tris"].astype(np.int32).ravel())
    sv = ti.Vector.field(3, ti.f32, shape=len(d["static_pos"]))
    sv.from_numpy(d["static_pos"].astype(np.float32))
    si = ti.field(ti.i32, shape=d["static_tris"].size)
    si.from_numpy(d["static_tris"].astype(np.int32).ravel())

    def frame(k):
        cv.from_numpy(frames[k % len(frames)])
        scene.set_camera(cam)
        scene.ambient_light((0.3, 0.3, 0.3))
        scene.point_light(pos=tuple(d["light_pos"]), color=(0.9, 0.9, 0.9))
        scene.mesh(cv, indices=ci, color=(0.8, 0.8, 0.8), two_sided=True)
        scene.mesh(sv, indices=si, color=(0.6, 0.6, 0.6))
        canvas.scene(scene)
        return window.get_image_buffer_as_numpy()

    def block(n):
        ts = []
        for k in range(n):
            t0 = time.perf_counter()
            img = frame(k)
            ts.append(time.perf_counter() - t0)
        print(json.dumps({"ms_per_frame": 1e3 * statistics.median(ts), "runs_ms": [1e3 * t for t in ts],
                          "image_mean": float(np.asarray(img)[..., :3].mean())}), flush=True)

    for k in range(3):
        frame(k)                       # warm-up: pipelines, shaders, buffers
    if not serve:
        block(runs)
        return
    print("ready", flush=True)
    for line in sys.stdin:
        if not line.strip():
            break
        block(max(int(line), 1))


if __name__ == "__main__":
    main(sys.argv[1:])
