"""YAML reading that keeps line numbers, so errors can point at the offending line."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from herringbone.errors import InputError


class Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e7`` and ``1.3e7`` as floats (YAML 1.2 style), as users write them."""


# The same rules on libyaml's parser where PyYAML was built with it (several times faster on files).
FastLoader = type("FastLoader", (yaml.CSafeLoader,), {}) if getattr(yaml, "__with_libyaml__", False) else Loader

_FLOAT = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X)
for _cls in {Loader, FastLoader}:
    _cls.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def parse_scalar(text: str):
    """A YAML scalar or flow value from a command line (numbers, lists, strings)."""
    return yaml.load(text, Loader=Loader)


def _walk(node, prefix: str, lines: dict) -> None:
    if isinstance(node, yaml.MappingNode):
        for knode, vnode in node.value:
            key = str(knode.value)
            path = f"{prefix}.{key}" if prefix else key
            if path in lines:           # YAML would keep the last one without a word
                raise InputError(f"duplicate key (first on line {lines[path]})", key=path,
                                 line=knode.start_mark.line + 1)
            lines[path] = knode.start_mark.line + 1
            _walk(vnode, path, lines)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            path = f"{prefix}[{i}]"
            lines[path] = item.start_mark.line + 1
            _walk(item, path, lines)


def load_yaml_text(text: str, source: str) -> tuple[object, dict]:
    """Parse YAML text; return (data, {dotted key path: line number})."""
    try:
        loader = FastLoader(text)
        try:
            node = loader.get_single_node()         # one parse: the data and the line marks from one tree
            data = loader.construct_document(node) if node is not None else None
        finally:
            loader.dispose()
        lines: dict = {}
        if node is not None:
            _walk(node, "", lines)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError(f"invalid YAML: {problem}", source=source,
                         line=(mark.line + 1) if mark else None) from None
    except RecursionError:
        raise InputError("invalid YAML: nested too deeply", source=source) from None
    except InputError as exc:
        raise exc.located(source=source) from None
    return data, lines


def load_yaml_file(path: str | Path) -> tuple[object, dict]:
    """Read a YAML file; a missing or unreadable file is an InputError naming it."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file not found", source=str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file ({exc.__class__.__name__})", source=str(path)) from None
    return load_yaml_text(text, str(path))
