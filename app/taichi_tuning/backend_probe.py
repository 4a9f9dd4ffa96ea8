"""Checks of a GPU backend's driver that its device capabilities do not tell, run once after ti.init.

Atomics inside a loop: every rasterizer (render/raster.py) does its per-pixel `atomic_min` inside loops over
the triangle's pixels. Mesa's lavapipe (the Vulkan driver on the CPU) runs such an atomic only for the first
iterations once a work group is wider than its SIMD width: a triangle then writes two or three pixels. With
work groups of 8 it is right. `atomics_in_loops_ok(block_dim)` runs the ten-line case and says whether the
answer is right; `app.taichi_tuning.tiinit` then has the rasterizer loops run in work groups of PROBE_BLOCK
(render.raster.RasterConfig), or refuses the backend.

A cap on loop iterations: lavapipe also ends every invocation's loops after about 65535 iterations in all
(a guard against endless shaders), silently: the iterations of every loop one thread runs in a launch count
together, and past the cap each loop stops. `loop_cap()` measures it; `app.taichi_tuning.tiinit` names it in
the backend line and gives the long loops a budget of half of it: the fit's specular sweep
(fit.specular.SweepConfig: more, shorter launches, the same sums) and the rasterizer (render.raster.RasterConfig:
a thread per triangle and band of columns, the same pixels).
"""
import numpy as np

PROBE_BLOCK = 8       # a work group no wider than lavapipe's SIMD width
_N = 64               # iterations per thread: more than a driver unrolls


def atomics_in_loops_ok(block_dim: int = 0) -> bool:
    """Whether atomic_min inside a runtime loop gives the right answer on the initialised backend, with work
    groups of block_dim threads (0: the backend's default)."""
    import taichi as ti

    f = ti.field(ti.i32, shape=4 * _N)

    @ti.kernel
    def probe(n: ti.i32, m: ti.i32):
        for t in range(n):
            for i in range(m):
                f[t * m + i] = 1 << 30
        if ti.static(block_dim):
            ti.loop_config(block_dim=block_dim)
            for t in range(n):
                for i in range(m):
                    ti.atomic_min(f[t * m + i], i)
        else:
            for t in range(n):
                for i in range(m):
                    ti.atomic_min(f[t * m + i], i)

    probe(4, _N)
    return bool(np.array_equal(f.to_numpy(), np.tile(np.arange(_N, dtype=np.int32), 4)))


def loop_cap(n: int = 1 << 18):
    """The number of iterations a loop of n runs on the initialised backend, None if all of them."""
    import taichi as ti

    c = ti.field(ti.i32, shape=())

    @ti.kernel
    def count(m: ti.i32):
        for _ in range(1):
            k = 0
            for i in range(m):
                k += 1
            c[None] = k

    count(n)
    got = int(c[None])
    return None if got == n else got


def has_f64() -> bool:
    """Whether the initialised backend compiles and runs float64 arithmetic (the fit's sums need it; f64 is
    optional on Vulkan and absent on Metal)."""
    import taichi as ti

    a = ti.ndarray(ti.f64, shape=2)

    @ti.kernel
    def add(x: ti.types.ndarray(dtype=ti.f64, ndim=1)):
        for i in range(1):
            x[1] = x[0] * 3.0 + 1.0

    try:
        a.from_numpy(np.array([2.0, 0.0]))
        add(a)
        return bool(a.to_numpy()[1] == 7.0)
    except RuntimeError:          # a code-generation error: no float64 on this device
        return False
