"""Progress bars of the commands: on stderr, drawn only when stderr is a terminal, so logs and
error output stay clean (one line per error, no stray labels)."""
from __future__ import annotations

import sys

import click


def progress_bar(label: str):
    """A bar driven by ``(done, total)`` callbacks; returns ``(callback, close)``."""
    state = {}

    def update(done, total):
        if not sys.stderr.isatty():
            return
        if "bar" not in state:
            state["bar"] = click.progressbar(length=total, label=label, file=sys.stderr)
            state["bar"].__enter__()
        state["bar"].update(done - state.get("done", 0))
        state["done"] = done

    def close():
        if "bar" in state:
            state["bar"].__exit__(None, None, None)
    return update, close


def progress_iter(iterable, label: str, length: int | None = None):
    """Yield from ``iterable`` behind a bar (``length`` shown when known)."""
    if not sys.stderr.isatty():
        yield from iterable
        return
    with click.progressbar(iterable, length=length, label=label, file=sys.stderr) as bar:
        yield from bar


__all__ = ["progress_bar", "progress_iter"]
