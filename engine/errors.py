"""User-facing input errors.

Every problem with user input (a preset name, a YAML file, a ``--set`` override, a study) is raised as
:class:`InputError`, whose text is one line naming the source, the key path and what is wrong. The CLI
prints that line and exits with status 2; nothing else in the engine catches it.

A run that stops for a reason outside the input (a Dask worker lost, a chunk that raised on a worker)
raises :class:`RunFailure`: one line saying what failed and that the finished chunks are kept; the CLI
exits with status 1.
"""

from __future__ import annotations

import difflib


class RunFailure(RuntimeError):
    """A run stopped by a failure that is not the user's input; what was computed before it is kept."""


class InputError(ValueError):
    """Bad user input: one line naming the source (file[:line]), the key path and the problem."""

    def __init__(self, problem: str, *, source: str | None = None, key: str | None = None,
                 line: int | None = None):
        self.problem = problem
        self.source = source
        self.key = key
        self.line = line
        super().__init__(self.format())

    def format(self) -> str:
        where = ""
        if self.source:
            where = self.source + (f":{self.line}" if self.line else "")
        parts = [p for p in (where, self.key) if p]
        head = ": ".join(parts)
        return one_line(f"{head}: {self.problem}" if head else self.problem)

    def located(self, *, source: str | None = None, key_prefix: str | None = None,
                lines: dict | None = None) -> InputError:
        """The same error with a source file, an outer key path and a line number filled in."""
        key = self.key
        if key_prefix:
            key = f"{key_prefix}.{key}" if key else key_prefix
        line = self.line
        if lines is not None and key is not None and line is None:
            line = lookup_line(lines, key)
        return InputError(self.problem, source=source or self.source, key=key, line=line)


def lookup_line(lines: dict, key: str) -> int | None:
    """Line of the longest known prefix of a dotted key path."""
    parts = key.split(".")
    while parts:
        ln = lines.get(".".join(parts))
        if ln is not None:
            return ln
        parts.pop()
    return None


def one_line(text: str) -> str:
    """``text`` with every unprintable character (a newline or tab inside a key of the user's file)
    written as its escape, so that the message stays one line."""
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii") for ch in text)


def brief(value, limit: int = 60) -> str:
    """repr of a value for a one-line message, cut short (a 100 000-element list is not echoed back)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


def nearest(name: str, candidates) -> str | None:
    """The candidate closest to a misspelt name, if any is close."""
    got = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return got[0] if got else None
