"""A cheaper Python front end for Taichi (start-up).

Taichi's front end turns every kernel's Python AST into its IR once per process (the offline cache keeps
only the compiled code), and every `ti.func` is re-read and re-parsed at each call site it is inlined into.
Four pieces of that work buy nothing for a program that compiles, and `install()` makes them cheap:

  - source notes: for every AST node Taichi formats a source-position note (file, line, the source line
    wrapped at 80 columns with a caret line under it) for error messages; formatting those with `textwrap`
    costs about as much as building the IR. Here a note is file, line, function and the source line, set
    once per *statement*; an error inside an expression is reported at its statement's line, and
    Python-side errors, which Taichi re-formats on the way out, keep the exact node's full note;
  - source lookup: `inspect.getsourcelines` (which scans `sys.modules` and tokenizes the file) and the
    per-line `textwrap.fill` run once per function and process instead of once per inlining;
  - `_inside_class` (at every `@ti.kernel` / `@ti.func` decoration) reads the one source line it checks
    with `linecache` instead of `inspect.getframeinfo`;
  - a field's declaration traceback (kept for "field declared at" messages) names file, line and function
    of the innermost frames only, not the whole stack with every source line;
  - while Taichi's own modules are imported, `inspect.getframeinfo` (what `_inside_class` asks) reads one
    line through `linecache` as well.

`CLOTHLAB_TI_FULL_NOTES=1` (or `CLOTHLAB_TUNING=off`) leaves Taichi as it is. Installed only where every
function it replaces has the source it was written for (shape.py: a hash per function, checked before anything
is patched); elsewhere it prints one warning line and does nothing. `install()` runs from
`clothlab.app.taichi_tuning.apply()`, which the command line calls before the commands' modules are imported
(app/commands/cli.py), so that their decorations are cheap too.
"""
import ast
import os
import sys
import textwrap

from . import shape

_done = {"installed": False}
TRACEBACK_FRAMES = 4      # innermost frames kept in a field's declaration traceback


def install() -> bool:
    """Patch Taichi's front end once per process; True if the cheaper front end is in place."""
    if _done["installed"]:
        return True
    if os.environ.get("CLOTHLAB_TI_FULL_NOTES") or os.environ.get("CLOTHLAB_TUNING") == "off":
        return False
    with _quick_frame_info():
        import taichi  # noqa: F401  (Taichi's own import, under the cheaper frame-info lookup)

    ok, why = shape.matches()          # before anything is replaced: only the front end it was written for
    if not ok:
        if not _done.get("warned"):
            _done["warned"] = True
            print(f"clothlab: warning: {why}; running it without the front-end tuning", file=sys.stderr)
        return False
    from taichi.lang import impl
    from taichi.lang import kernel_impl as K
    from taichi.lang.ast import ast_transformer_utils as U
    from taichi.lang.exception import TaichiCompilationError, TaichiSyntaxError, handle_exception_from_cpp

    _patch_notes(impl, U, TaichiCompilationError, TaichiSyntaxError, handle_exception_from_cpp)
    _patch_source_lookup(K, U)
    _patch_inside_class(K)
    _patch_tracebacks()
    _patch_vector_ops()
    _done["installed"] = True
    return True


class _quick_frame_info:
    """While Taichi's own modules are imported (they decorate a few hundred functions, each asking
    `inspect.getframeinfo` for one source line, which scans `sys.modules` every time): the same line through
    `linecache`. Restored afterwards; a no-op if Taichi is already imported."""

    def __enter__(self):
        import inspect
        import linecache
        import sys
        import types

        self.inspect, self.orig = inspect, inspect.getframeinfo
        if "taichi" in sys.modules:
            return self
        orig = self.orig

        def getframeinfo(frame, context=1):
            if context != 1 or not isinstance(frame, types.FrameType) or frame.f_lineno is None:
                return orig(frame, context)
            ln, code = frame.f_lineno, frame.f_code
            line = linecache.getline(code.co_filename, ln)
            return inspect.Traceback(code.co_filename, ln, code.co_name, [line] if line else None, 0)

        inspect.getframeinfo = getframeinfo
        return self

    def __exit__(self, *exc):
        self.inspect.getframeinfo = self.orig


def _patch_notes(impl, U, TaichiCompilationError, TaichiSyntaxError, handle_exception_from_cpp):
    import traceback

    full_note = U.ASTTransformerContext.get_pos_info

    def statement_note(ctx, node):
        src = ctx.src
        line = src[node.lineno - 1] if 0 < node.lineno <= len(src) else ""
        return f'File "{ctx.file}", line {node.lineno + ctx.lineno_offset}, in {ctx.func.func.__name__}:\n{line}\n'

    def call(self, ctx, node):
        method = getattr(self, "build_" + node.__class__.__name__, None)
        try:
            if method is None:
                raise TaichiSyntaxError(f'Unsupported node "{node.__class__.__name__}"')
            if isinstance(node, ast.stmt):
                with impl.get_runtime().src_info_guard(statement_note(ctx, node)):
                    return method(ctx, node)
            return method(ctx, node)
        except Exception as e:          # as taichi's own Builder.__call__: the exact node's full note
            if impl.get_runtime().print_full_traceback:
                raise e
            if ctx.raised or not isinstance(node, (ast.stmt, ast.expr)):
                raise e.with_traceback(None)
            ctx.raised = True
            e = handle_exception_from_cpp(e)
            if not isinstance(e, TaichiCompilationError):
                raise TaichiCompilationError(full_note(ctx, node) + traceback.format_exc()) from None
            raise type(e)(full_note(ctx, node) + str(e)) from None

    U.Builder.__call__ = call
    U.ASTTransformerContext.get_pos_info = statement_note     # the debug info of names, loops, branches


def _patch_source_lookup(K, U):
    import textwrap

    sources = {}      # function -> (file, source lines, first line, dedented text)
    ctx_type = U.ASTTransformerContext

    def source_of(fn):
        hit = sources.get(fn)
        if hit is None:
            file = K.getsourcefile(fn)
            src, start = source_lines(fn, K.getsourcelines)
            src = [textwrap.fill(line, tabsize=4, width=9999) for line in src]
            hit = sources[fn] = (file, src, start, textwrap.dedent("\n".join(src)))
        return hit

    def get_tree_and_ctx(self, excluded_parameters=(), is_kernel=True, arg_features=None, args=None,
                         ast_builder=None, is_real_function=False):
        file, src, start_lineno, text = source_of(self.func)     # as taichi's own, the lookup cached
        tree = ast.parse(text)
        tree.body[0].decorator_list = []
        global_vars = K._get_global_vars(self.func)
        if is_kernel or is_real_function:
            for i in self.template_slot_locations:               # template parameters into the globals
                global_vars[self.arguments[i].name] = args[i]
        return tree, ctx_type(excluded_parameters=excluded_parameters, is_kernel=is_kernel, func=self,
                              arg_features=arg_features, global_vars=global_vars, argument_data=args, src=src,
                              start_lineno=start_lineno, file=file, ast_builder=ast_builder,
                              is_real_function=is_real_function)

    K._get_tree_and_ctx = get_tree_and_ctx


def source_lines(fn, getsourcelines):
    """(lines, first line) of a function's source, as `inspect.getsourcelines`, which tokenizes the file from the
    function on to find where its block ends (costly for a few hundred functions). Here the block ends at the last line any of its
    instructions (or its nested functions' instructions) stem from; the slice must parse as a function
    definition, else `getsourcelines` (passed in) answers. Trailing comments are left out; nothing else differs."""
    import linecache

    code = getattr(fn, "__code__", None)
    if code is None:
        return getsourcelines(fn)
    first, last, todo = code.co_firstlineno, 0, [code]
    while todo:
        c = todo.pop()
        last = max([last] + [e for _, e, _, _ in c.co_positions() if e is not None])
        todo += [k for k in c.co_consts if hasattr(k, "co_positions")]
    lines = linecache.getlines(code.co_filename)
    block = lines[first - 1:last]
    if not block or last < first:
        return getsourcelines(fn)
    try:
        tree = ast.parse(textwrap.dedent("".join(block)))
    except SyntaxError:
        return getsourcelines(fn)
    if len(tree.body) != 1 or not isinstance(tree.body[0], (ast.FunctionDef, ast.AsyncFunctionDef)):
        return getsourcelines(fn)
    return block, first


def _patch_inside_class(K):
    import linecache
    import sys

    patterns = K._KERNEL_CLASS_STACKFRAME_STMT_RES

    def inside_class(level_of_class_stackframe):
        """As taichi's: does the frame that many levels up stand on a `class` or `@data_oriented` line?"""
        try:
            frame = sys._getframe(level_of_class_stackframe)     # 0: this function's own frame, as there
            first = linecache.getline(frame.f_code.co_filename, frame.f_lineno).strip()
        except (ValueError, AttributeError):
            return False
        return any(p.match(first) for p in patterns)

    K._inside_class = inside_class


def _patch_tracebacks():
    import sys

    def get_traceback(stacklevel=1):
        """File, line and function of the innermost TRACEBACK_FRAMES frames of the caller's stack, outermost
        first (taichi formats the whole stack with every source line)."""
        f, out = sys._getframe(1 + stacklevel), []
        while f is not None and len(out) < TRACEBACK_FRAMES:
            out.append(f'  File "{f.f_code.co_filename}", line {f.f_lineno}, in {f.f_code.co_name}\n')
            f = f.f_back
        return "".join(reversed(out))

    for name in ("taichi.lang.util", "taichi.lang.impl", "taichi.lang.matrix", "taichi.lang._ndarray"):
        mod = sys.modules.get(name)
        if mod is not None and hasattr(mod, "get_traceback"):
            mod.get_traceback = get_traceback


VECTOR_OPS = shape.VECTOR_OPS
ORIGINALS = {}            # name -> Taichi's own function that a direct one replaced (matrix_ops; "clamp": ti.math)


def _patch_vector_ops():
    """Taichi's vector reductions (`v.norm()`, `v.dot(w)`, `v.normalized()`, `v.sum()` ...) are `pyfunc`s
    (taichi/lang/matrix_ops.py): each call in a kernel re-reads, re-parses and re-transforms their source, and
    `v.norm()` is four such inlinings (norm -> norm_sqr -> sum -> _reduce); a step kernel makes over a hundred.
    Here they build the same expressions directly: the arguments copied into local variables, as an inlined
    function does, then the same operations in the same order (the generated code is the same). Outside a
    kernel, and for anything but a vector or matrix expression, Taichi's own function runs."""
    from taichi.lang import impl
    from taichi.lang import matrix_ops as M
    from taichi.lang import ops
    from taichi.lang.expr import Expr
    from taichi.lang.matrix_ops_utils import arg_at, assert_tensor, assert_vector, preconditions

    if not all(hasattr(M, n) for n in VECTOR_OPS):
        return
    orig = {n: getattr(M, n) for n in VECTOR_OPS}
    ORIGINALS.update(orig)

    def at(mat, *i):
        return impl.subscript(None, mat, *i)

    def reduce_(mat, fun):
        shape = mat.get_shape()
        if len(shape) == 1:
            r = at(mat, 0)
            for i in range(1, shape[0]):
                r = fun(r, at(mat, i))
            return r
        r = at(mat, 0, 0)
        for i in range(shape[0]):
            for j in range(shape[1]):
                if i != 0 or j != 0:
                    r = fun(r, at(mat, i, j))
        return r

    def sum_(mat):
        return reduce_(mat, ops.add)

    def norm_sqr(mat):
        return sum_(mat * mat)

    def norm(mat, eps):
        return ops.sqrt(norm_sqr(mat) + eps)

    bodies = {
        "_reduce": lambda mat, fun: reduce_(mat, fun),
        "sum": sum_,
        "norm_sqr": norm_sqr,
        "norm": norm,
        "norm_inv": lambda mat, eps: ops.rsqrt(norm_sqr(mat) + eps),
        "normalized": lambda vec, eps: (1 / (norm(vec, 0.0) + eps)) * vec,
        "dot": lambda x, y: sum_(x * y),
    }
    checks = {
        "_reduce": (arg_at(0, assert_tensor),), "sum": (assert_tensor,), "norm_sqr": (assert_tensor,),
        "norm": (arg_at(0, assert_tensor),), "norm_inv": (arg_at(0, assert_tensor),),
        "normalized": (arg_at(0, assert_vector()),),
        "dot": (arg_at(0, assert_vector("lhs for dot is not a vector")),
                arg_at(1, assert_vector("rhs for dot is not a vector"))),
    }
    defaults = {"norm": 0.0, "norm_inv": 0.0, "normalized": 0.0}

    def make(name):
        body, fallback, eps0 = bodies[name], orig[name], defaults.get(name)

        def direct(*args, **kw):
            tensors = args[:1] if name not in ("dot",) else args[:2]
            if (kw and set(kw) != {"eps"}) or not impl.inside_kernel() or \
                    not all(isinstance(a, Expr) and a.is_tensor() for a in tensors):
                return fallback(*args, **kw)
            if name == "_reduce":                        # (fun is a template argument: passed as it is)
                return body(impl.expr_init_func(args[0]), args[1])
            if eps0 is not None:
                eps = kw.get("eps", args[1] if len(args) > 1 else eps0)
                return body(impl.expr_init_func(args[0]), impl.expr_init_func(eps))
            return body(*(impl.expr_init_func(a) for a in args))

        direct.__name__ = direct.__qualname__ = name
        direct.__module__ = M.__name__        # a taichi function to the front end (no "non-taichi call" note)
        return preconditions(*checks[name])(direct)

    for n in VECTOR_OPS:
        setattr(M, n, make(n))
    _patch_products(impl, M, Expr, at)


def _patch_products(impl, M, Expr, at):
    """`A @ v`, `v.cross(w)` and `ti.math.clamp` the same way (each call was three, one and one inlinings)."""
    import sys

    import taichi.math as tm
    from taichi.lang import ops
    from taichi.lang.matrix import Matrix, Vector
    from taichi.lang.matrix_ops_utils import check_matmul

    mi = sys.modules.get("taichi.math.mathimpl")
    if not all(hasattr(M, n) for n in ("matmul", "cross")) or not hasattr(tm, "clamp") or mi is None:
        return
    matmul0, cross0, clamp0 = M.matmul, M.cross, tm.clamp
    ORIGINALS.update(matmul=matmul0, cross=cross0, clamp=clamp0)

    def tensor(*xs):
        return impl.inside_kernel() and all(isinstance(x, Expr) and x.is_tensor() for x in xs)

    def product(x, y):                 # as _matmul_helper: each entry summed from a typed zero, in order
        sx, sy = x.get_shape(), y.get_shape()
        if len(sy) == 1:
            zero = impl.expr_init(at(x, 0, 0) * at(y, 0) * 0)
            rows = []
            for i in range(sx[0]):
                e = zero
                for j in range(sx[1]):
                    e = e + at(x, i, j) * at(y, j)
                rows.append(e)
            return impl.expr_init(Vector(rows))
        zero = impl.expr_init(at(x, 0, 0) * at(y, 0, 0) * 0)
        out = []
        for i in range(sx[0]):
            row = []
            for j in range(sy[1]):
                e = zero
                for k in range(sx[1]):
                    e = e + at(x, i, k) * at(y, k, j)
                row.append(e)
            out.append(row)
        return impl.expr_init(Matrix(out))

    def matmul(mat_x, mat_y):
        if not tensor(mat_x, mat_y):
            return matmul0(mat_x, mat_y)
        sx, sy = mat_x.get_shape(), mat_y.get_shape()
        if len(sx) == 1 and len(sy) == 1:
            return M.dot(mat_x, mat_y)
        if len(sx) == 1:               # v @ A = transpose(A) @ v
            t = sy
            mat_x, mat_y = impl.expr_init(Matrix([[at(mat_y, i, j) for i in range(t[0])] for j in range(t[1])])), \
                impl.expr_init_func(mat_x)
        else:
            mat_x, mat_y = impl.expr_init_func(mat_x), impl.expr_init_func(mat_y)
        ok, msg = check_matmul(mat_x, mat_y)
        if not ok:
            return matmul0(mat_x, mat_y)             # (taichi's own error message)
        return product(mat_x, mat_y)

    def cross(vec_x, vec_y):
        if not tensor(vec_x, vec_y) or vec_x.get_shape() != vec_y.get_shape() or vec_x.get_shape() not in ((2,), (3,)):
            return cross0(vec_x, vec_y)
        x, y = impl.expr_init_func(vec_x), impl.expr_init_func(vec_y)
        if x.get_shape()[0] == 2:
            return at(x, 0) * at(y, 1) - at(x, 1) * at(y, 0)
        return Vector([at(x, 1) * at(y, 2) - at(x, 2) * at(y, 1), at(x, 2) * at(y, 0) - at(x, 0) * at(y, 2),
                       at(x, 0) * at(y, 1) - at(x, 1) * at(y, 0)])

    def clamp(x, xmin, xmax):
        if not impl.inside_kernel():
            return clamp0(x, xmin, xmax)
        x, xmin, xmax = (impl.expr_init_func(a) for a in (x, xmin, xmax))
        return ops.min(xmax, ops.max(xmin, x))

    for f, mod in ((matmul, M), (cross, M), (clamp, mi)):
        f.__module__ = mod.__name__
    M.matmul, M.cross = matmul, cross
    tm.clamp = mi.clamp = clamp
