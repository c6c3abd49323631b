"""A lighter Taichi front end: the source position of each traced node without its rendered excerpt.

Every process pays for turning a kernel's Python into Taichi IR on its first call, even when the
compiled kernel is in the offline cache (the IR is the cache key). For each of the tens of thousands
of nodes of the unrolled ensemble kernel, Taichi 1.7 renders a source excerpt with a caret line
(``ASTTransformerContext.get_pos_info``, text wrapping included) that it shows only if tracing fails;
that rendering was more than half of the trace (4.1 of 7 s here). The file, line and function it
starts with are kept, so a tracing error still names where it happened; the IR, the cache key and
the compiled code do not change (docs/performance.md, "The first kernel call of a process").
"""

from __future__ import annotations

_DONE = False


def shorten_source_info() -> None:
    """Replace Taichi's per-node source excerpt by its first line (file, line, function); idempotent."""
    global _DONE
    if _DONE:
        return
    from taichi.lang.ast import ast_transformer_utils as utils

    ctx = getattr(utils, "ASTTransformerContext", None)
    if ctx is None or not hasattr(ctx, "get_pos_info"):     # another Taichi: leave it as it is
        return

    def get_pos_info(self, node) -> str:
        return f'File "{self.file}", line {node.lineno + self.lineno_offset}, in {self.func.func.__name__}:\n'

    ctx.get_pos_info = get_pos_info
    _DONE = True
