"""The shape of Taichi's front end that the tuning was written for.

The front-end tuning (frontend.py) replaces a few of Taichi's own functions with cheaper ones that do the
same. A replacement is only right for the code it replaces, so before anything is patched each of those
functions' source text is hashed and the set compared with the one the tuning was checked on: any other
Taichi release (or a patched Taichi) gets one warning line and stays as it is.
"""
import hashlib
import inspect
import linecache

VECTOR_OPS = ("_reduce", "sum", "norm_sqr", "norm", "norm_inv", "normalized", "dot")

# sha256 (first 16 hex digits) over "name:hash-of-source" of every replaced function, for the Taichi
# releases the tuning was checked on (tests/test_taichi_tuning.py recomputes it).
CHECKED = {
    "1.7.4": "61e6de2a531ab21a",
}


def source_hash(fn) -> str:
    """Hash of a function's own source lines (read through linecache: no tokenizing, no sys.modules scan)."""
    fn = inspect.unwrap(fn)
    code = fn.__code__
    lines = linecache.getlines(code.co_filename)
    last = max(line for _, _, line in code.co_lines() if line is not None)
    return hashlib.sha256("".join(lines[code.co_firstlineno - 1:last]).encode()).hexdigest()[:16]


def replaced_functions() -> dict:
    """name -> Taichi's own function, for every function the front-end tuning replaces (KeyError/ImportError
    or AttributeError when Taichi has a different shape)."""
    import sys

    import taichi.math as tm
    from taichi.lang import kernel_impl as K
    from taichi.lang import matrix_ops as M
    from taichi.lang import util
    from taichi.lang.ast import ast_transformer_utils as U

    out = {"Builder.__call__": U.Builder.__call__, "get_pos_info": U.ASTTransformerContext.get_pos_info,
           "_get_tree_and_ctx": K._get_tree_and_ctx, "_inside_class": K._inside_class,
           "get_traceback": util.get_traceback, "matmul": M.matmul, "cross": M.cross, "clamp": tm.clamp,
           "mathimpl.clamp": sys.modules["taichi.math.mathimpl"].clamp}
    out.update({n: getattr(M, n) for n in VECTOR_OPS})
    return out


def fingerprint() -> str:
    """One hash over every replaced function's source (the shape of this Taichi's front end)."""
    items = sorted(f"{name}:{source_hash(fn)}" for name, fn in replaced_functions().items())
    return hashlib.sha256("\n".join(items).encode()).hexdigest()[:16]


def matches() -> tuple:
    """(True, "") if this Taichi's front end is the one the tuning was checked on, else (False, why)."""
    import taichi as ti

    version = ".".join(str(v) for v in ti.__version__[:3])
    want = CHECKED.get(version)
    if want is None:
        return False, f"Taichi {version} is not a release the front-end tuning was checked on ({', '.join(CHECKED)})"
    try:
        got = fingerprint()
    except (AttributeError, ImportError, KeyError, OSError, TypeError, ValueError) as e:
        return False, f"Taichi {version}'s front end has another shape ({type(e).__name__}: {e})"
    if got != want:
        return False, f"Taichi {version}'s front end differs from the one the tuning was checked on"
    return True, ""
