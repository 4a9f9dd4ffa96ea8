"""Simulator benchmark 1: the peer comparison (Warp's benchmark_cloth set-up), clothlab / numpy / Warp."""
import time

import numpy as np

from clothlab.app.bench import common as B
from clothlab.app.bench.peers import warp_cloth_setup as peer_cloth


def _time_interleaved(cloths, frames):
    """ms per frame of each peer, frames interleaved round-robin (clothlab, numpy, warp, clothlab, ...) so a
    load spike from other processes on the shared machine hits every peer alike; median over frames."""
    for c in cloths.values():
        c.frame()                     # warm-up: JIT / module build, caches
        c.reset()
    ts = {k: [] for k in cloths}
    last = {}
    for _ in range(frames):
        for k, c in cloths.items():
            t0 = time.perf_counter()
            last[k] = c.frame()       # every peer ends a frame with host numpy positions
            ts[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) * 1e3 for k, v in ts.items()}, last


def bench_peer(mode):
    dims = mode.pick([32, 64, 128], [32, 64], [8, 16])      # quick (CI): 128² is ~1 min of cold-cache compiles
    frames = mode.pick(peer_cloth.FRAMES, 30, 6)
    # our kernel as a user gets it (it plans its mode at the first frame: serial or parallel, whichever is faster
    # here and now), and in both fixed modes for the chart
    peers = {"clothlab": peer_cloth.TaichiCloth,
             "clothlab_serial": lambda d: peer_cloth.TaichiCloth(d, serial=True),
             "clothlab_parallel": lambda d: peer_cloth.TaichiCloth(d, serial=False),
             "numpy": peer_cloth.NumpyCloth}
    warp_note = None
    try:
        from clothlab.app.bench.peers.warp_cpu import WarpCloth
        peers["warp_cpu"] = WarpCloth
    except ImportError as e:
        warp_note = f"warp-lang not importable ({e}); install with pip install -e .[peers]"
    ms = {k: [] for k in peers}
    diff, picked = [], []
    for dim in dims:
        cloths = {name: make(dim) for name, make in peers.items()}
        m, finals = _time_interleaved(cloths, frames)
        c = cloths["clothlab"]
        picked.append({"mode": "serial" if c.serial else "parallel", "plan_ms_per_frame": c.plan_ms})
        for name in ms:
            ms[name].append(m[name])
        B.log(f"peer {dim}^2: " + ", ".join(f"{k} {m[k]:.2f} ms/frame" for k in ms))
        ref = finals["clothlab"]
        diff.append({k: float(np.abs(v - ref).max()) for k, v in finals.items() if k != "clothlab"})
    out = {"dims": dims, "ms_per_frame": ms, "frames": frames, "substeps": peer_cloth.SUBSTEPS,
           "springs": [peer_cloth.spring_count(d) for d in dims],
           "setup": "Warp benchmark_cloth: spacing 0.1, mass 0.1, 2 corners pinned, 12-link stencil, k=1000, kd=10, "
                    "semi-implicit Euler, 16 substeps per 1/60 s frame; time per frame incl. positions to host; "
                    "peers interleaved frame by frame, median over frames",
           "implementation": "clothlab = app/bench/peers/warp_cloth_setup.py TaichiCloth: gather of 12 springs per particle, "
                             "8 particles per thread in AVX lanes nb columns apart, no atomics; it times its two "
                             "modes at the first frame (serial: one thread, one launch per frame; parallel: all "
                             "cores, one launch per substep) and keeps the faster; both modes are also timed alone",
           "clothlab_mode": picked,
           "max_abs_diff_vs_clothlab_m": diff}
    if "warp_cpu" in ms:
        out["ratio_clothlab_over_warp_cpu"] = [a / b for a, b in zip(ms["clothlab"], ms["warp_cpu"])]
    else:
        out["warp_note"] = warp_note
    out["ratio_numpy_over_clothlab"] = [a / b for a, b in zip(ms["numpy"], ms["clothlab"])]
    return out


def chart_peer(peer, path):
    fig, ax = B.new_figure()
    a = ax[0, 0]
    for name, vals in peer["ms_per_frame"].items():
        mode = name.startswith("clothlab_")           # the two modes behind "clothlab": thin, dashed
        a.plot(peer["dims"], vals, "--" if mode else "o-", lw=0.8 if mode else 1.5, label=name)
    a.set_xscale("log", base=2)
    a.set_yscale("log")
    a.set_xticks(peer["dims"], [f"{d}²" for d in peer["dims"]])
    a.set_xlabel("cloth grid")
    a.set_ylabel("ms per frame (16 substeps)")
    a.set_title("Warp benchmark_cloth set-up, CPU")
    a.grid(True, which="both", alpha=0.3)
    a.legend()
    B.save_chart(fig, path)

