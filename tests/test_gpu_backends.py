"""The same commands on Taichi's Vulkan backend (a GPU's SPIR-V code path; lavapipe, Mesa's CPU driver, where
there is no GPU) against the CPU: each backend in its own `clothlab` process, compared on what it wrote.
Skipped with a reason where no Vulkan device is present. Every scene runs by default: cold, a Vulkan process's
compile of what a frame needs takes seconds on lavapipe (docs/performance.md, "GPU backends")."""
import functools
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import clothlab

pytestmark = pytest.mark.gpu

VK = {"VK_ICD_FILENAMES": os.environ.get("VK_ICD_FILENAMES", "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")}
SCENES = ["drape", "hang", "tear", "terrain", "wind", "box", "cylinder"]


@functools.lru_cache(maxsize=1)
def vulkan_backend():
    """The backend a `ti.init(arch=ti.vulkan)` process gets ("vulkan", or what Taichi fell back to)."""
    code = "import taichi as ti; ti.init(arch=ti.vulkan, log_level=ti.ERROR); print(ti.lang.impl.current_cfg().arch.name)"
    env = dict(os.environ, **VK, TI_SKIP_VERSION_CHECK="ON", ENABLE_TAICHI_HEADER_PRINT="0")
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    except subprocess.TimeoutExpired:
        return "none (ti.init timed out)"
    return (r.stdout.strip().splitlines() or ["none"])[-1]


@pytest.fixture(scope="module")
def vulkan():
    b = vulkan_backend()
    if b != "vulkan":
        pytest.skip(f"no Vulkan device (ti.init(arch=vulkan) gave {b})")


def run_both(args, tmp_path, name, suffix=""):
    """`clothlab *args --out OUT --arch A` for A = cpu, vulkan -> (cpu OUT, vulkan OUT); each must succeed and
    say which backend it got."""
    outs = []
    for arch, backend in (("cpu", "x64"), ("vulkan", "vulkan")):
        out = tmp_path / f"{name}-{arch}{suffix}"
        r = clothlab(*args, "--out", out, "--arch", arch, env=VK, timeout=1500)
        assert r.returncode == 0, (arch, r.stderr[-2000:])
        assert f"clothlab: backend {backend}" in r.stdout, r.stdout[-500:]
        outs.append(out)
    return outs


def off_fraction(a, b, tol=16):
    """Fraction of pixels whose largest channel difference exceeds tol (8-bit)."""
    return float((np.abs(a.astype(np.int32) - b.astype(np.int32)).max(axis=2) > tol).mean())


def test_off_fraction_counts_pixels():
    a = np.zeros((4, 5, 3), np.uint8)
    b = a.copy()
    b[0, 0, 1], b[1, 1, 2], b[2, 2, 0] = 17, 16, 200
    assert off_fraction(a, b) == 2 / 20


@pytest.mark.parametrize("scene", SCENES)
def test_render_frame_matches_cpu(vulkan, tmp_path, scene):
    """One frame (the scene's lights and shadows, plain cloth): at most 1 % of the pixels off by more than 16/255."""
    from PIL import Image

    c, g = run_both(("render", "--scene", scene, "--frames", "1", "--width", "160", "--height", "90", "--material",
                     "plain"), tmp_path, scene, ".png")
    a, b = np.asarray(Image.open(c)), np.asarray(Image.open(g))
    assert a.shape == b.shape == (90, 160, 3)
    assert a.std() > 5.0                       # a picture, not a blank
    assert off_fraction(a, b) <= 0.01


@pytest.mark.parametrize("scene", SCENES)
def test_simulate_matches_cpu(vulkan, tmp_path, scene):
    """0.5 s of the scene: mean |dx| <= 1e-3 m between the backends' final positions. (The windblown scenes amplify
    a last-bit difference about tenfold a step: they agree because both backends round alike, fast math off.)"""
    c, g = run_both(("simulate", "--scene", scene, "--seconds", "0.5"), tmp_path, scene)
    x, y = np.load(c / "positions.npy"), np.load(g / "positions.npy")
    assert x.shape == y.shape and np.isfinite(y).all()
    assert float(np.linalg.norm(x - y, axis=-1).mean()) <= 1e-3


@pytest.mark.parametrize("method", ["thesis", "robust"])
def test_fit_matches_cpu(vulkan, tmp_path, method):
    """A 32² synthetic wool stack: mean angle between the backends' normal maps <= 0.05 degrees, and the same
    specular exponents (the sweep's, both variants, and the robust fit's lobe exponent). Lavapipe ends a thread's
    loops after 65535 iterations in all; the sweep's launches stay within that (fit.specular.SweepConfig)."""
    from fit_data import bonn

    z, _, _ = bonn(tmp_path, N=32)
    c, g = run_both(("fit", z, "--method", method, "--no-figures"), tmp_path, method)
    nc, ng = np.load(c / "normal.npy"), np.load(g / "normal.npy")
    nc = nc / np.linalg.norm(nc, axis=-1, keepdims=True)
    ng = ng / np.linalg.norm(ng, axis=-1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip((nc * ng).sum(-1), -1.0, 1.0)))
    assert float(ang.mean()) <= 0.05
    rc, rg = (json.loads((d / "report.json").read_text()) for d in (c, g))
    assert rg["exponent"] == rc["exponent"]
    assert (rg["lobe_refit"] or {}).get("exponent") == (rc["lobe_refit"] or {}).get("exponent")


def test_sweep_in_budgeted_launches_gives_the_same_bits(tmp_path):
    """The specular sweep cut into launches by a small loop budget (as on lavapipe) sums in the same order: the
    error curves are the same bits as in one launch per slice, and more than one launch ran."""
    from clothlab.fit import specular as SP
    from clothlab.fit.loader import load_stack
    from clothlab.fit.lstsq import BTFFit
    from fit_data import bonn

    z, _, _ = bonn(tmp_path, N=16)
    st = load_stack(z)[0]
    f = BTFFit(*st.size, st.samples)
    f.load(st)
    f.fit_thesis(st.frontal_index())
    f.specular_map()
    sw = SP.SpecularSweep(f)
    whole = sw.sweep()
    n_whole = sw.launches
    old = SP.SweepConfig.loop_budget
    SP.SweepConfig.loop_budget = 1                 # (raised to one texel's worst case)
    try:
        cut = sw.sweep()
    finally:
        SP.SweepConfig.loop_budget = old
    assert sw.launches > 4 * n_whole
    for a, b in zip(whole, cut):
        assert np.array_equal(a, b)


def test_unavailable_backend_is_one_line(tmp_path):
    """A backend this machine lacks (metal off macOS) is refused with one line and exit 2, nothing written."""
    if sys.platform == "darwin":
        pytest.skip("Metal exists here")
    out = tmp_path / "m"
    r = clothlab("simulate", "--scene", "drape", "--seconds", "0.1", "--out", out, "--arch", "metal", timeout=300)
    assert r.returncode == 2
    assert "no working metal backend" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_atomics_in_loops_probe_on_the_cpu():
    """The driver check tiinit runs on a GPU backend answers right on the CPU (LLVM), whatever the block size."""
    from clothlab.app.taichi_tuning.backend_probe import PROBE_BLOCK, atomics_in_loops_ok

    assert atomics_in_loops_ok() and atomics_in_loops_ok(PROBE_BLOCK)


def test_f64_probe_on_the_cpu():
    """The fit's float64 check passes on the CPU (a backend without float64 is refused by `clothlab fit`)."""
    from clothlab.app.taichi_tuning.backend_probe import has_f64

    assert has_f64()


def test_loop_cap_probe_on_the_cpu():
    """The CPU runs every iteration of a long loop (lavapipe stops near 65535: app/taichi_tuning/backend_probe.py)."""
    from clothlab.app.taichi_tuning.backend_probe import loop_cap

    assert loop_cap() is None


def test_float_sums_in_the_written_order():
    """The process's kernels add in the order written (fast math off, app/taichi_tuning/tiinit.py), as the SPIR-V
    backends do: the squared length of a cross product (a cloth normal's, sim/cloth.py) and a dot product give
    numpy's left-to-right float32 sums, bit for bit. (With fast math, LLVM regroups about a quarter of the former.)"""
    import taichi as ti

    rng = np.random.default_rng(3)
    a, b = (rng.uniform(-1.5, 1.5, (64, 64, 3)).astype(np.float32) for _ in range(2))
    fa, fb = (ti.Vector.field(3, ti.f32, shape=(64, 64)) for _ in range(2))
    out = ti.field(ti.f32, shape=(2, 64, 64))
    fa.from_numpy(a)
    fb.from_numpy(b)

    @ti.kernel
    def sums():
        for i, j in fa:
            out[0, i, j] = fa[i, j].cross(fb[i, j]).norm_sqr()
            out[1, i, j] = fa[i, j].dot(fb[i, j])

    sums()
    got = out.to_numpy()
    x, y = a.transpose(2, 0, 1), b.transpose(2, 0, 1)
    n = (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])
    assert np.array_equal(got[0], (n[0] * n[0] + n[1] * n[1]) + n[2] * n[2])
    assert np.array_equal(got[1], (x[0] * y[0] + x[1] * y[1]) + x[2] * y[2])


def test_windblown_cloth_same_bits_on_both_plans():
    """The wind scene on the one-thread step and on the GPU's plan (parallel loops, a chain per thread), both on the
    CPU: the same positions bit for bit after 0.3 s, past the cloth meeting the sphere (where a last-bit difference
    grows tenfold a step)."""
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.sim.world import World

    scene = load_scene("wind")
    serial, gpu_plan = World(scene, arch="cpu"), World(scene, arch="gpu")
    for w in (serial, gpu_plan):
        for _ in range(30):
            w.step()
    assert serial._plan.kind == "serial" and gpu_plan._plan.kind == "parallel"
    assert np.array_equal(serial.positions(), gpu_plan.positions())


def test_raster_in_column_bands_gives_the_same_image():
    """Under a loop budget (a driver's loop cap, render.raster.RasterConfig) every triangle is rasterized in bands
    of columns, a thread each, in the camera pass and the shadow pass: the drape's frame is the same bits as with
    one thread per triangle. (On the CPU, with renderers built apart so that each compiles its own kernels.)"""
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.app.scene.scene_render import camera_for, lights_for, settings_for_scene
    from clothlab.app.scene.world_view import bind_world
    from clothlab.render.raster import RasterConfig
    from clothlab.render.renderer import Renderer
    from clothlab.render.settings import RenderSettings
    from clothlab.sim.world import World

    scene = load_scene("drape", res=16)
    world = World(scene)
    world.advance(20)
    st = settings_for_scene(scene)
    rig, cam = lights_for(scene, st), camera_for(scene, st)
    images = []
    old = RasterConfig.loop_budget
    for budget in (0, 1500):         # 96 x 64 pixels in 5 bands of columns, the 256² shadow map in 52
        RasterConfig.loop_budget = budget
        try:
            r = Renderer(RenderSettings(width=96, height=64, shadow_size=256).validate())
            bind_world(r, world)
            r.render(cam, rig)
            images.append(r.image.to_numpy())
        finally:
            RasterConfig.loop_budget = old
    assert images[0].std() > 0.01
    assert np.array_equal(images[0], images[1])
