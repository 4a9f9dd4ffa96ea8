"""The one place that calls ti.init (library modules never do it at import).

With the command line's tuning applied (`clothlab.app.taichi_tuning.apply()`), it also sets the CPU's
code-generation level before `ti.init` and leaves Taichi's CFG optimization off; without it, `ti.init` gets
Taichi's own settings.
"""
import os

_state = {"arch": None, "asked": None, "backend": None}

# --arch choices: "gpu" is Taichi's pick (CUDA, Vulkan, Metal, OpenGL, in Taichi's order, else the CPU); the
# others ask for that backend and nothing else
ARCHES = ("cpu", "gpu", "cuda", "vulkan", "metal", "opengl")
CPU_BACKENDS = ("x64", "arm64")


def init_taichi(arch: str = "cpu", debug: bool = False, codegen: str = "lean", **kwargs) -> str:
    """Initialise Taichi once per process. arch is one of ARCHES (TI_ARCH, if set, overrides it); a named backend
    that this machine lacks is a UserError (Taichi would fall back to the CPU). Says on stdout which backend it got.

    codegen: how much machine-code generation the CPU kernels get, "lean" (the default), "quick" for a command
    that launches each kernel a few times, or "taichi" (app/taichi_tuning/codegen.py; CLOTHLAB_CODEGEN overrides it).
    Calling it again with the same arch is a no-op, so the CLI, tests and library entry points can all call it
    safely. Returns the kind of backend in use, "cpu" or "gpu" (what the libraries' `arch` arguments take);
    backend_name() is the backend itself.
    """
    import taichi as ti

    from clothlab.app.errors import UserError

    arch = arch_for(arch)
    if _state["arch"] is not None and arch in (_state["asked"], _state["arch"], _state["backend"]):
        return _state["arch"]
    asked, arch = arch, backend_available(arch)     # before ti.init: a missing or broken driver is one line
    # ti.init starts a daemon thread that checks online for a newer Taichi once a day. Without a network it
    # is still parsing TLS certificates when a short command exits, and OpenSSL's exit clean-up then races
    # it: about 1 process in 20 died with SIGSEGV/SIGBUS after all its work was done. Off unless the user
    # set TI_SKIP_VERSION_CHECK themselves.
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    kwargs.setdefault("default_fp", ti.f32)
    kwargs.setdefault("random_seed", 0)
    kwargs.setdefault("log_level", ti.WARN)
    # Float arithmetic in the order the kernel writes it, on every backend. With Taichi's default fast math, LLVM
    # (the CPU) may reassociate a sum of three products (a norm, a dot product) and trade a reciprocal and a
    # product for a division, where the SPIR-V backends keep the written order; the windblown cloth amplifies
    # such a last-bit difference about tenfold a step, so the CPU and Vulkan runs of one scene part ways within a
    # few tenths of a second. Without it both give the same bits (docs/performance.md, "GPU backends").
    kwargs.setdefault("fast_math", False)
    # Taichi's own control-flow-graph optimization (store forwarding, dead-store elimination on its IR) grows
    # faster than linearly with a kernel's size: on the staged shading kernel it was most of a cold compile, and
    # the images are identical without it. LLVM does the same work on the generated code, so warm kernels run
    # as fast (docs/performance.md has the figures).
    from clothlab.app import taichi_tuning

    tuned = taichi_tuning.applied()
    if tuned:
        kwargs.setdefault("cfg_optimization", False)
    # Offline cache is left on deliberately: it turns the cold JIT of the
    # large kernels into a disk load on every later run. CLOTHLAB_TI_CACHE moves it.
    # A place that cannot be written (under a file, read-only) made Taichi die by a signal: a temporary one instead.
    kwargs.setdefault("offline_cache_file_path", str(kernel_cache()))
    profile = os.environ.get("CLOTHLAB_STARTUP_PROFILE")
    if profile:
        from clothlab.app.taichi_tuning import startup_profile

        startup_profile.install(profile)      # where start-up time goes (clothlab bench startup)
    import time

    t0 = time.perf_counter()
    from clothlab.app.taichi_tuning import codegen as cg

    if arch == "cpu" and tuned:   # (the options are the process's: a GPU backend's code generation is left alone)
        cg.apply(codegen)         # before ti.init, which generates the runtime's machine code
    else:
        cg.level_for(codegen), cg.extra_options()      # (checked all the same)
    with _without(TAICHI_READS):     # Taichi reads them itself: TI_ARCH=cpu was an assertion failure (SIGABRT)
        ti.init(arch=getattr(ti, arch), debug=debug, **kwargs)
    backend = ti.lang.impl.current_cfg().arch.name
    if arch not in ("cpu", "gpu") and backend != arch:
        ti.reset()
        raise UserError(f"--arch {arch}: this machine has no {arch} backend (Taichi offered {backend}); "
                        "try --arch gpu or --arch cpu")
    note = ""
    if backend not in CPU_BACKENDS:
        from clothlab.render.shading import ShadeConfig

        ShadeConfig.block = 1             # one pixel a GPU thread (render/shading.py)
    if backend not in CPU_BACKENDS + ("cuda", "amdgpu"):
        from clothlab.app.taichi_tuning.backend_probe import PROBE_BLOCK, atomics_in_loops_ok, loop_cap

        if not atomics_in_loops_ok():     # (lavapipe: backend_probe.py)
            if not atomics_in_loops_ok(PROBE_BLOCK):
                ti.reset()
                raise UserError(f"--arch {arch}: the {backend} driver drops atomic operations inside loops, which "
                                "the renderer needs; try --arch cpu")
            from clothlab.render.raster import RasterConfig

            RasterConfig.block_dim = PROBE_BLOCK
            note = f" (rasterizer in work groups of {PROBE_BLOCK}: its driver drops atomics in loops of wider ones)"
        cap = loop_cap()
        if cap is not None:
            from clothlab.fit.specular import SweepConfig
            from clothlab.render.raster import RasterConfig

            SweepConfig.loop_budget = cap // 2          # the specular sweep's launches end well before it
            RasterConfig.loop_budget = cap // 2         # and a triangle's pixels are shared out in bands of columns
            note += f" (its driver ends a thread's loops after {cap} iterations: the long loops are cut in pieces)"
    print(f"clothlab: backend {backend}{note}", flush=True)     # (stdout, beside Taichi's own start line)
    if profile:
        startup_profile.note("init_s", time.perf_counter() - t0)
    _state["arch"] = "cpu" if backend in CPU_BACKENDS else "gpu"
    _state["asked"], _state["backend"] = asked, backend
    return _state["arch"]


TAICHI_READS = ("TI_ARCH", "TI_OFFLINE_CACHE_FILE_PATH")      # checked here, then hidden from ti.init


def arch_for(arch: str) -> str:
    """The backend a process runs on: TI_ARCH if set (it overrides --arch, as in Taichi), else `arch`; each
    must be one of ARCHES (one line, exit 2 otherwise: Taichi aborts or crashes on a name it cannot use)."""
    from clothlab.app.errors import UserError

    env = os.environ.get("TI_ARCH")
    if env is not None:
        if env.strip().lower() not in ARCHES:
            raise UserError(f"environment TI_ARCH must be one of {', '.join(ARCHES)} (as --arch), got {env!r}; "
                            "unset it or give --arch")
        return env.strip().lower()
    if arch not in ARCHES:
        raise UserError(f"--arch must be one of {', '.join(ARCHES)}, got {arch!r}")
    return arch


SAFE_TO_ASK = ("cuda", "vulkan", "metal")      # Taichi answers is_arch_supported for these without crashing


def backend_available(arch: str) -> str:
    """The arch to pass to ti.init for `arch`, checked before: a named backend this machine lacks is a UserError
    (one line), never Taichi's fallback or a crash. Asking Taichi about OpenGL where its driver is broken kills
    the process by a signal, so that one is asked in a child process; "gpu" whose every candidate is missing or
    broken runs on the CPU, as Taichi's own pick would (the backend line says so)."""
    if arch == "cpu":
        return arch
    import taichi as ti
    from taichi.lang.misc import is_arch_supported

    from clothlab.app.errors import UserError

    where = f"environment TI_ARCH={arch!r}" if os.environ.get("TI_ARCH") else f"--arch {arch}"
    if arch == "gpu":
        if any(is_arch_supported(getattr(ti, a)) for a in SAFE_TO_ASK):
            return arch
        return arch if _works_in_child("opengl") else "cpu"
    ok = is_arch_supported(getattr(ti, arch)) if arch in SAFE_TO_ASK else _works_in_child(arch)
    if not ok:
        raise UserError(f"{where}: this machine has no working {arch} backend; try --arch gpu or --arch cpu")
    return arch


def _works_in_child(arch: str) -> bool:
    """Whether Taichi reports `arch` supported, asked in a child process (a broken driver may end it by a signal)."""
    import subprocess
    import sys

    code = ("import sys, taichi as ti; from taichi.lang.misc import is_arch_supported; "
            f"sys.exit(0 if is_arch_supported(ti.{arch}) else 3)")
    env = dict(os.environ, ENABLE_TAICHI_HEADER_PRINT="0", TI_SKIP_VERSION_CHECK="ON")
    env.pop("TI_ARCH", None)
    try:
        r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def kernel_cache():
    """Taichi's offline kernel cache: CLOTHLAB_TI_CACHE, else TI_OFFLINE_CACHE_FILE_PATH, else Taichi's default
    (~/.cache/taichi/ticache); a temporary folder for this run where that cannot be written (app/scene/cache_dirs.py)."""
    from clothlab.app.scene.cache_dirs import usable

    path = os.environ.get("CLOTHLAB_TI_CACHE") or os.environ.get("TI_OFFLINE_CACHE_FILE_PATH")
    if not path:
        from taichi.lang import impl

        path = impl.default_cfg().offline_cache_file_path
    return usable(path, "Taichi's kernel cache", "ticache")


class _without:
    """Environment variables removed for the duration of a `with` block, then restored."""

    def __init__(self, names):
        self.names, self.saved = names, {}

    def __enter__(self):
        self.saved = {n: os.environ.pop(n) for n in self.names if n in os.environ}

    def __exit__(self, *exc):
        os.environ.update(self.saved)


def current_arch():
    """"cpu" or "gpu": the kind of backend Taichi runs on (the libraries' `arch` arguments)."""
    return _state["arch"] or "cpu"


def backend_name():
    """The Taichi backend in use (x64, arm64, cuda, vulkan, metal, opengl), None before init_taichi."""
    return _state["backend"]


def is_initialised() -> bool:
    return _state["arch"] is not None
