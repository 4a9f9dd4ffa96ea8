"""A cheaper source-position note for Taichi's Python front end (start-up: issue 14).

Taichi's front end turns every kernel's Python AST into its IR once per process (the offline cache keeps
only the compiled code). For every AST node it formats a source-position note (file, line, the source line
wrapped at 80 columns with a caret line under it) that ends up in error messages; formatting those notes
with `textwrap` costs about as much as building the IR itself (about 40 000 notes for one rendered frame).

`install()` replaces the note with one per *statement*: file, line, function and the source line. An error
inside an expression is then reported at its statement's line (and Python-side errors, which Taichi
re-formats on the way out, keep the exact node's note). Installed only for the Taichi versions whose
front end has this shape (1.6–1.7); elsewhere it does nothing.
"""
import ast

_done = {"installed": False}


def install() -> bool:
    """Patch taichi.lang.ast's Builder once per process; True if the cheaper notes are in place."""
    if _done["installed"]:
        return True
    import taichi as ti

    if tuple(ti.__version__[:2]) not in ((1, 6), (1, 7)):
        return False
    try:
        from taichi.lang import impl
        from taichi.lang.ast import ast_transformer_utils as U
        from taichi.lang.exception import TaichiCompilationError, TaichiSyntaxError, handle_exception_from_cpp
    except ImportError:
        return False
    if not hasattr(U, "Builder") or not hasattr(U.ASTTransformerContext, "get_pos_info"):
        return False

    import traceback

    def statement_note(ctx, node):
        line = ctx.src[node.lineno - 1] if 0 < node.lineno <= len(ctx.src) else ""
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
                raise TaichiCompilationError(ctx.get_pos_info(node) + traceback.format_exc()) from None
            raise type(e)(ctx.get_pos_info(node) + str(e)) from None

    U.Builder.__call__ = call
    _done["installed"] = True
    return True
