"""The lighter Taichi front end (herringbone.integrate.taichi_trace) keeps what a tracing error needs: the
file, line and function of the statement that failed."""

from __future__ import annotations

import inspect

import pytest

from herringbone.integrate.ensemble import ensure_taichi
from herringbone.integrate.taichi_thread import on_taichi_thread


def _trace_a_kernel_with_an_undefined_name():
    import taichi as ti

    ensure_taichi()

    @ti.kernel
    def broken():
        x = undefined_name_in_this_kernel * 2.0  # noqa: F821, F841 - the error this test provokes

    try:
        broken()
    except Exception as exc:  # noqa: BLE001 - the message is what the test reads
        return str(exc)
    return None


def test_a_tracing_error_still_names_the_file_line_and_function():
    msg = on_taichi_thread(_trace_a_kernel_with_an_undefined_name)
    assert msg is not None, "the kernel with an undefined name was traced without an error"
    src, first = inspect.getsourcelines(_trace_a_kernel_with_an_undefined_name)
    line = first + next(k for k, s in enumerate(src) if "undefined_name_in_this_kernel *" in s)
    assert f'File "{__file__}", line {line}, in broken' in msg, msg
    assert "undefined_name_in_this_kernel" in msg


def test_the_source_excerpt_is_no_longer_rendered_per_node():
    pytest.importorskip("taichi")
    from taichi.lang.ast import ast_transformer_utils as utils

    on_taichi_thread(ensure_taichi)
    assert utils.ASTTransformerContext.get_pos_info.__module__ == "herringbone.integrate.taichi_trace"
