"""How much machine-code generation a process pays for (start-up).

Taichi's offline cache keeps each kernel as optimized LLVM IR, not machine code, so every process turns every
kernel it launches into machine code again at its first launch. That code generation is most of a warm
start: most of a warm one-frame render, several times the whole minimal Taichi program (docs/performance.md). Three
of its passes cost much and, on the kernels of this project, buy nothing measurable (docs/performance.md):

  - loop strength reduction (about a fifth of a warm start: its formula search grows with the number of
    addresses a loop touches, and the vectorized step and shading loops touch many);
  - the two instruction schedulers, before and after register allocation (an out-of-order core reorders
    the instructions again anyway).

LEVELS:
  - "lean" (the default): those three off. Images and simulated positions stay bit for bit (tests), the sim
    step and the full redraw cost the same (clothlab bench).
  - "quick": also LLVM's fast instruction selection and register allocation, and no machine-code clean-up
    passes (what `clang -O0` does to its machine code). Kernels run about 1.2x slower, which is time well
    spent in a command that launches each kernel a few times (`render` of a few frames, `fit`, a short
    `simulate`); the window and the benchmarks stay "lean". The IR stays O3: the same cached kernels.
  - "taichi": Taichi's own settings, untouched.
CLOTHLAB_CODEGEN overrides what a command asks for; CLOTHLAB_LLVM_OPTIONS adds options of your own (space
separated, from the list ALLOWED below, e.g. `-debug-pass=Structure` lists the passes each kernel's code
generation runs; any other option is refused).

Taichi does not expose LLVM's options, but its core library links LLVM statically and keeps LLVM's C entry
point `LLVMParseCommandLineOptions` in its symbol table. `apply()` finds it there (ELF symbol table of the
loaded library, offset checked against a symbol that is exported) and passes the options, before the first
kernel is compiled. Where anything of that is missing (another platform or Taichi build) it does nothing,
and Taichi works as it always does: a slower start, nothing else.
"""
import ctypes
import mmap
import os
import struct
import sys

import numpy as np

LEVELS = ("lean", "quick", "taichi")
LEAN = ("-disable-lsr", "-disable-post-ra", "-enable-misched=false")
QUICK = LEAN + ("-fast-isel", "-regalloc=fast", "-disable-machine-licm", "-disable-machine-cse",
                "-disable-machine-sink", "-disable-block-placement", "-disable-early-taildup",
                "-disable-tail-duplicate", "-disable-copyprop", "-disable-ssc", "-disable-early-ifcvt")
OPTIONS = {"lean": LEAN, "quick": QUICK, "taichi": ()}
# A run this short takes "quick": its kernels' slower machine code (sim step ~1.2x) costs it less than the
# ~0.3 s of code generation it saves (docs/performance.md).
QUICK_MAX_FRAMES = 30
QUICK_MAX_STEPS = 1000
ENTRY = b"LLVMParseCommandLineOptions"       # void (int argc, const char *const *argv, const char *overview)
ANCHOR = b"PyInit_taichi_python"              # exported: where the library was loaded
_state = {"level": None}


def for_run(frames: int = 0, steps: int = 0) -> str:
    """The level for a command that simulates `steps` steps and renders `frames` frames, then exits."""
    return "quick" if frames <= QUICK_MAX_FRAMES and steps <= QUICK_MAX_STEPS else "lean"


def level_for(requested: str) -> str:
    """The level a process runs at: CLOTHLAB_CODEGEN if set (it must name a level), else `requested`."""
    from clothlab.app.errors import UserError

    env = os.environ.get("CLOTHLAB_CODEGEN", "").strip().lower()
    if env and env not in LEVELS:
        raise UserError(f"environment CLOTHLAB_CODEGEN must be one of {', '.join(LEVELS)}, got {env!r}")
    level = env or requested
    if level not in LEVELS:
        raise ValueError(f"codegen level must be one of {', '.join(LEVELS)}, got {requested!r}")
    return level


# The options CLOTHLAB_LLVM_OPTIONS may give, and the values each takes ("bool": none, or =true/false/1/0).
# Only these: LLVM ends the process on an option it cannot honour (a pass name -stop-after does not know is a
# fatal error), prints its help and exits on -help-*, and its other options reach into every pass it runs.
BOOL = ("true", "false", "1", "0")
ALLOWED = {o: BOOL for o in QUICK if "=" not in o}
ALLOWED.update({"-enable-misched": BOOL, "-regalloc": ("fast", "greedy", "basic"), "-time-passes": BOOL,
                "-debug-pass": ("Structure", "Arguments", "Executions", "Details")})


def extra_options() -> tuple:
    """CLOTHLAB_LLVM_OPTIONS, split at spaces: each must be one of ALLOWED (written -name or --name) with a value
    it takes; anything else is refused (one line, exit 2) before LLVM sees it."""
    from clothlab.app.errors import UserError

    opts = tuple(os.environ.get("CLOTHLAB_LLVM_OPTIONS", "").split())
    for o in opts:
        name, eq, value = o.partition("=")
        name = "-" + name[2:] if name.startswith("--") else name
        values = ALLOWED.get(name)
        if values is None or (eq and value not in values) or (not eq and values is not BOOL):
            shown = " ".join(sorted(n + ("" if v is BOOL else "=" + "|".join(v)) for n, v in ALLOWED.items()))
            raise UserError(f"environment CLOTHLAB_LLVM_OPTIONS: {o!r} is not one of the options clothlab passes to "
                            f"LLVM ({shown})")
    return opts


def applied():
    """The level in force in this process ("taichi" if none could be applied), None before apply()."""
    return _state["level"]


def apply(requested: str = "lean") -> str:
    """Pass the level's LLVM options once per process, before Taichi generates any machine code.
    Returns the level in force; a second call keeps the first level (LLVM takes each option once)."""
    if _state["level"] is not None:
        return _state["level"]
    level = level_for(requested)
    extra = extra_options()
    _state["level"] = "taichi"
    if not OPTIONS[level] and not extra:
        return "taichi"
    entry = _entry_point()
    if entry is None:
        return "taichi"
    argv = [b"clothlab"] + [o.encode() for o in OPTIONS[level] + extra]
    entry(len(argv), (ctypes.c_char_p * len(argv))(*argv), b"")      # (LLVM reports a bad option to nobody)
    _state["level"] = level
    return level


def core_library():
    import taichi._lib.core as core

    folder = os.path.dirname(core.__file__)
    names = [n for n in os.listdir(folder) if n.startswith("taichi_python") and n.endswith(".so")]
    return os.path.join(folder, names[0]) if len(names) == 1 else None


def _entry_point():
    """LLVMParseCommandLineOptions of the loaded Taichi core library, or None."""
    if not sys.platform.startswith("linux") or struct.calcsize("P") != 8:
        return None
    try:
        path = core_library()
        if path is None or not _is_loaded(os.path.realpath(path)):
            return None
        found = elf_symbols(path, (ENTRY, ANCHOR))
        if set(found) != {ENTRY, ANCHOR}:
            return None
        lib = ctypes.CDLL(path)                  # the library already loaded: the same handle
        bias = ctypes.cast(lib[ANCHOR.decode()], ctypes.c_void_p).value - found[ANCHOR]
        proto = ctypes.CFUNCTYPE(None, ctypes.c_int, ctypes.POINTER(ctypes.c_char_p), ctypes.c_char_p)
        return proto(bias + found[ENTRY])
    except (OSError, ValueError, AttributeError, struct.error):
        return None


def _is_loaded(real_path):
    """Is the library mapped into this process (the one whose symbols are then called)?"""
    with open("/proc/self/maps") as f:
        return any(ln.rstrip("\n").endswith(" " + real_path) for ln in f)


def elf_symbols(path, names):
    """{name: st_value} of the function symbols `names` (bytes) in the ELF64 little-endian file's .symtab."""
    out = {}
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
        if m[:4] != b"\x7fELF" or m[4] != 2 or m[5] != 1:        # ELF, 64-bit, little-endian
            return out
        shoff, = struct.unpack_from("<Q", m, 0x28)
        shentsize, shnum = struct.unpack_from("<HH", m, 0x3A)
        sections = [struct.unpack_from("<IIQQQQIIQQ", m, shoff + k * shentsize) for k in range(shnum)]
        for sh in sections:
            if sh[1] != 2:                                       # SHT_SYMTAB
                continue
            strtab = sections[sh[6]]
            s0, s1 = strtab[4], strtab[4] + strtab[5]
            offsets = {}
            for name in names:                                   # the name's offset in the string table
                at = m.find(b"\0" + name + b"\0", s0, s1)
                if at >= 0:
                    offsets[at + 1 - s0] = name
            if not offsets:
                continue
            sym0, nsym, entsize = sh[4], sh[5] // sh[9], sh[9]
            if entsize != 24:
                continue
            table = np.frombuffer(m[sym0:sym0 + nsym * 24], dtype=np.dtype([        # (a copy: m stays closable)
                ("name", "<u4"), ("info", "u1"), ("other", "u1"), ("shndx", "<u2"), ("value", "<u8"),
                ("size", "<u8")]))
            for k in np.flatnonzero(np.isin(table["name"], list(offsets))):
                name, info, shndx, value = (int(table[f][k]) for f in ("name", "info", "shndx", "value"))
                if info & 0xF == 2 and shndx != 0 and value:              # STT_FUNC, defined here
                    out[offsets[name]] = value
    return out
