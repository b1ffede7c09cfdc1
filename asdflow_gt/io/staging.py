"""Staged output: a command writes everything into a private folder beside its target and the
files are moved into place only when the whole run succeeded.

The rule for every command that writes (sample-format docs, README "Errors"): bad input gives one
clear error and leaves nothing behind, and nothing that was written before is lost. A run writes
into ``.{name}.staging-{pid}`` next to the target; on success each staged file is renamed onto
its place in the target (created if needed; files of the same name are replaced, other files the
target already held are kept); on any exception, Ctrl-C included, the staging folder and any
parent folders it had to create are removed, and the target is as it was.

:func:`staged_replacement` is the same for outputs that are replaced whole (a data set, whose
manifest must list every shard): on success the staging folder takes the target's place.
"""
from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from ..errors import InputError
from .files import swap_folder


def check_output_dir(out, what: str = "output folder") -> Path:
    """``out`` as a Path; an existing non-directory (a file, /dev/null) is bad input."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{what} exists and is not a folder", out)
    blocker = next((p for p in out.parents if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        raise InputError(f"cannot create the {what} ({blocker} is a file, not a folder)", out)
    return out


def first_missing(path: Path) -> Path | None:
    """The outermost ancestor of ``path`` (or ``path`` itself) that does not exist yet."""
    missing = None
    for p in (path, *path.parents):
        if p.exists():
            break
        missing = p
    return missing


def _merge(stage: Path, out: Path) -> None:
    """Rename every file under ``stage`` to the same place under ``out``; ``.meta.json`` files
    last, so a sample becomes visible only once its other files are in place. Every destination
    is checked first: a file that would replace a folder (or sit below a file) stops the run
    before anything is moved."""
    files = sorted((p for p in stage.rglob("*") if p.is_file() or p.is_symlink()),
                   key=lambda p: (p.name.endswith(".meta.json"), p.as_posix()))
    moves = [(src, out / src.relative_to(stage)) for src in files]
    for _, dst in moves:
        if dst.is_dir() and not dst.is_symlink():
            raise InputError("a file of this run would replace a folder", dst)
        blocker = next((p for p in dst.parents if p != out and out in p.parents and p.is_file()), None)
        if blocker is not None:
            raise InputError("a folder of this run would replace a file", blocker)
    out.mkdir(parents=True, exist_ok=True)
    for src, dst in moves:
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)


@contextmanager
def _staged(out, what: str, finish) -> Iterator[Path]:
    out = check_output_dir(out, what).absolute()
    created = first_missing(out.parent)
    stage = out.parent / f".{out.name}.staging-{os.getpid()}"
    shutil.rmtree(stage, ignore_errors=True)
    try:
        stage.mkdir(parents=True)
    except OSError as exc:            # a file where a folder must be, no permission, a read-only place
        blocker = next((p for p in out.parents if p.exists() and not p.is_dir()), None)
        if created is not None:
            shutil.rmtree(created, ignore_errors=True)
        why = f"{blocker} is a file, not a folder" if blocker is not None else (exc.strerror or str(exc))
        raise InputError(f"cannot create the {what} ({why})", out) from None
    try:
        yield stage
        finish(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if created is not None:
            shutil.rmtree(created, ignore_errors=True)
        raise
    shutil.rmtree(stage, ignore_errors=True)


def staged_output(out, what: str = "output folder"):
    """A context manager yielding a fresh staging folder for a run whose results belong under
    ``out``; merged into ``out`` on success (see module doc)."""
    return _staged(out, what, _merge)


def staged_replacement(out, what: str = "output folder"):
    """Like :func:`staged_output`, but on success the staged folder replaces ``out`` as a whole."""
    return _staged(out, what, swap_folder)


__all__ = ["check_output_dir", "first_missing", "staged_output", "staged_replacement"]
