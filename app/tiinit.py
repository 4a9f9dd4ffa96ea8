"""The one place that calls ti.init (library modules never do it at import)."""
import os

_state = {"arch": None, "asked": None, "backend": None}

# --arch choices: "gpu" is Taichi's pick (CUDA, Vulkan, Metal, OpenGL, in Taichi's order, else the CPU); the
# others ask for that backend and nothing else
ARCHES = ("cpu", "gpu", "cuda", "vulkan", "metal", "opengl")
CPU_BACKENDS = ("x64", "arm64")


def init_taichi(arch: str = "cpu", debug: bool = False, codegen: str = "lean", **kwargs) -> str:
    """Initialise Taichi once per process. arch is one of ARCHES; a named backend that this machine lacks is a
    UserError (Taichi would fall back to the CPU). Says on stdout which backend it got.

    codegen: how much machine-code generation the CPU kernels get, "lean" (the default), "quick" for a command
    that launches each kernel a few times, or "taichi" (app/codegen.py; CLOTHLAB_CODEGEN overrides it).
    Calling it again with the same arch is a no-op, so the CLI, tests and
    library entry points can all call it safely. Returns the kind of backend in use, "cpu" or "gpu" (what
    the libraries' `arch` arguments take); backend_name() is the backend itself.
    """
    import taichi as ti

    from app.errors import UserError

    if arch not in ARCHES:
        raise UserError(f"--arch must be one of {', '.join(ARCHES)}, got {arch!r}")
    if _state["arch"] is not None and arch in (_state["asked"], _state["arch"], _state["backend"]):
        return _state["arch"]
    # ti.init starts a daemon thread that checks online for a newer Taichi once a day. Without a network it
    # is still parsing TLS certificates when a short command exits, and OpenSSL's exit clean-up then races
    # it: about 1 process in 20 died with SIGSEGV/SIGBUS after all its work was done. Off unless the user
    # set TI_SKIP_VERSION_CHECK themselves.
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    kwargs.setdefault("default_fp", ti.f32)
    kwargs.setdefault("random_seed", 0)
    kwargs.setdefault("log_level", ti.WARN)
    # Taichi's own control-flow-graph optimization (store forwarding, dead-store elimination on its IR) grows
    # faster than linearly with a kernel's size. On the staged shading kernel it was two thirds of a cold
    # compile: the first one-frame render took 69 s with it and 23 s without, and the images are identical.
    # LLVM does the same work on the generated code, so warm kernels run as fast (docs/performance.md).
    kwargs.setdefault("cfg_optimization", False)
    # Offline cache is left on deliberately: it turns the ~0.5 s cold JIT of the
    # large kernels into a disk load on every later run. CLOTHLAB_TI_CACHE moves it.
    cache = os.environ.get("CLOTHLAB_TI_CACHE")
    if cache:
        kwargs.setdefault("offline_cache_file_path", cache)
    profile = os.environ.get("CLOTHLAB_STARTUP_PROFILE")
    if profile:
        from app import startup_profile

        startup_profile.install(profile)      # where start-up time goes (clothlab bench startup)
    import time

    t0 = time.perf_counter()
    from app import codegen as cg

    if arch == "cpu":          # (the options are the process's: a GPU backend's code generation is left alone)
        cg.apply(codegen)      # before ti.init, which generates the runtime's machine code
    else:
        cg.level_for(codegen), cg.extra_options()      # (checked all the same)
    ti.init(arch=getattr(ti, arch), debug=debug, **kwargs)
    backend = ti.lang.impl.current_cfg().arch.name
    if arch not in ("cpu", "gpu") and backend != arch:
        ti.reset()
        raise UserError(f"--arch {arch}: this machine has no {arch} backend (Taichi offered {backend}); "
                        "try --arch gpu or --arch cpu")
    note = ""
    if backend not in CPU_BACKENDS + ("cuda", "amdgpu"):
        from app.backend_probe import PROBE_BLOCK, atomics_in_loops_ok, loop_cap

        if not atomics_in_loops_ok():     # (lavapipe: app/backend_probe.py)
            if not atomics_in_loops_ok(PROBE_BLOCK):
                ti.reset()
                raise UserError(f"--arch {arch}: the {backend} driver drops atomic operations inside loops, which "
                                "the renderer needs; try --arch cpu")
            from render.raster import RasterConfig

            RasterConfig.block_dim = PROBE_BLOCK
            note = f" (rasterizer in work groups of {PROBE_BLOCK}: its driver drops atomics in loops of wider ones)"
        cap = loop_cap()
        if cap is not None:
            note += f" (its driver ends a thread's loops after {cap} iterations: large frames and fits come out cut short)"
    print(f"clothlab: backend {backend}{note}", flush=True)     # (stdout, beside Taichi's own start line)
    if profile:
        startup_profile.note("init_s", time.perf_counter() - t0)
    if not os.environ.get("CLOTHLAB_TI_FULL_NOTES"):
        from app.ti_frontend import install

        install()      # one source note per statement: halves the front end's time (app/ti_frontend.py)
    _state["arch"] = "cpu" if backend in CPU_BACKENDS else "gpu"
    _state["asked"], _state["backend"] = arch, backend
    return _state["arch"]


def current_arch():
    """"cpu" or "gpu": the kind of backend Taichi runs on (the libraries' `arch` arguments)."""
    return _state["arch"] or "cpu"


def backend_name():
    """The Taichi backend in use (x64, arm64, cuda, vulkan, metal, opengl), None before init_taichi."""
    return _state["backend"]


def is_initialised() -> bool:
    return _state["arch"] is not None
