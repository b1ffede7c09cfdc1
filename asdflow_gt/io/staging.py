"""Staged output: a command writes everything into a private folder beside its target and the
files are moved into place only when the whole run succeeded.

The rule for every command that writes (sample-format docs, README "Errors"): bad input gives one
clear error and leaves nothing behind, and nothing that was written before is lost. A run writes
into ``.{name}.staging-{pid}`` next to the target; on success each staged file is renamed onto
its place in the target (created if needed; files of the same name are replaced, other files the
target already held are kept); on any exception, Ctrl-C included, the staging folder and any
parent folders it had to create are removed, and the target is as it was.

:func:`staged_replacement` is the same for outputs that are replaced whole (a data set, whose
manifest must list every shard): on success the staging folder takes the target's place. Such a
command never deletes what it did not write: it leaves :data:`MARKER` (``.asdflow-output``) in the
folder, naming the kind of output and the entries it wrote, and an existing non-empty target is
replaced only when its marker names the same kind and it holds nothing else, or, for a folder
written before the marker existed, when the writer recognises the folder's layout as its own
(:func:`check_replaceable`); anything else is bad input naming what is in the way.

A run killed with ``kill -9`` cannot clean up: its staging folder (and an aside folder
``.{name}.old{pid}`` of a replacement, or a temporary file ``.{stem}.tmp{pid}{suffix}``) stays.
The next run into the same output removes those of its target whose process no longer runs, and
nothing else (:func:`remove_leftovers`); ``verify`` reports them (:func:`find_leftovers`).
"""
from __future__ import annotations

import json
import os
import re
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from ..errors import InputError
from .files import NOT_WRITABLE, TEMPORARY_RE, pid_alive, swap_folder, write_file

#: the file a command leaves in an output folder it replaces as a whole (see the module doc)
MARKER = ".asdflow-output"

#: names of what a run leaves beside its target ``{name}`` while it runs
STAGING_RE = re.compile(r"\.(?P<name>.+)\.staging-(?P<pid>\d+)")
OLD_RE = re.compile(r"\.(?P<name>.+)\.old(?P<pid>\d+)")


def check_output_dir(out, what: str = "output folder") -> Path:
    """``out`` as a Path; an existing non-directory (a file, /dev/null) is bad input."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{what} exists and is not a folder", out)
    blocker = next((p for p in out.parents if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        raise InputError(f"cannot create the {what} ({blocker} is a file, not a folder)", out)
    return out


def read_marker(folder) -> dict | None:
    """The :data:`MARKER` of ``folder`` as a dict; None when it has none (or not one of ours)."""
    try:
        marker = json.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return marker if isinstance(marker, dict) and isinstance(marker.get("kind"), str) else None


def marker_bytes(kind: str, entries) -> bytes:
    """The content of :data:`MARKER` for an output of ``kind`` holding the top-level ``entries``."""
    doc = {"written_by": "asdflow-gt", "kind": kind, "entries": sorted(set(entries) - {MARKER})}
    return (json.dumps(doc, indent=1) + "\n").encode("utf-8")


def write_marker(folder, kind: str, entries=None) -> Path:
    """Write :data:`MARKER` into ``folder``, naming ``kind`` and ``entries`` (default: every entry
    the folder holds; a folder that grows over several runs names what it will hold)."""
    folder = Path(folder)
    if entries is None:
        entries = [p.name for p in folder.iterdir()]
    try:
        return write_file(folder / MARKER, marker_bytes(kind, entries))
    except InputError as exc:                 # "cannot write here": the folder is the caller's choice
        raise InputError(exc.message, folder) from None


def foreign_entries(out, kind: str, layout: Callable[[Path], list] | None = None) -> list[str]:
    """The top-level entries of the folder ``out`` that an output of ``kind`` did not write.

    ``layout(out)`` is the writer's own layout: the relative names in ``out`` it does not account
    for (for folders written before the marker existed); without it, nothing is recognised by
    layout. With a :data:`MARKER` of ``kind``: the entries the marker does not list and the layout
    does not recognise; with a marker of another kind (or an unreadable one): every entry; without
    a marker: what the layout does not recognise. A temporary file of this process or of a killed
    one (our own name pattern, removed by the next write) is never foreign."""
    out = Path(out)
    names = sorted(p.name for p in out.iterdir() if p.name != MARKER and not _temporary_of_ours(p.name))
    marker = read_marker(out)
    if marker is None and (out / MARKER).exists():
        return [MARKER, *names]
    if marker is not None and marker["kind"] != kind:
        return names
    unknown = set(names) if layout is None else {str(n).split("/")[0] for n in layout(out)} & set(names)
    listed = set(marker.get("entries") or ()) if marker is not None else set()
    return sorted(unknown - listed)


def _temporary_of_ours(name: str) -> bool:
    """A temporary file of this process (an open shard) or of one that no longer runs."""
    m = TEMPORARY_RE.fullmatch(name)
    return m is not None and (int(m["pid"]) == os.getpid() or not pid_alive(int(m["pid"])))


def check_replaceable(out, kind: str, layout=None, what: str = "output folder", whose: str | None = None) -> Path:
    """``out`` as a Path, when a command writing an output of ``kind`` may replace it: absent,
    empty, or its own output (:func:`foreign_entries`); else :class:`InputError` naming what it
    holds and how to proceed. ``whose`` words the kind in the message ("a data set")."""
    out = check_output_dir(out, what)
    if not out.is_dir():
        return out
    foreign = foreign_entries(out, kind, layout)
    if foreign:
        marker = read_marker(out)
        if marker is not None and marker["kind"] != kind:
            why = f"it is the output of another command ({marker['kind']}, says its {MARKER})"
            how = "choose an empty or new folder, or remove it"
        else:
            shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            why = f"it holds files this command did not write ({shown})"
            how = "choose an empty or new folder, or remove them"
        raise InputError(f"{what} is not empty and not {whose or 'an earlier ' + kind + ' output'}: {why}; {how}",
                         out)
    return out


def remove_leftovers(out, inside: bool = True) -> list[Path]:
    """Remove what killed runs into ``out`` left (:func:`find_leftovers`): only our own names, only
    of processes that no longer run. ``inside=False``: only what lies beside ``out`` (a staged
    run, whose temporary files lie in its staging folder, never looks into a folder it merges
    into). Returns what was removed."""
    removed = []
    for p, _ in find_leftovers(out, inside):
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def _leftovers_beside(out: Path) -> list[tuple[Path, str]]:
    """``(path, what)``: ``.{name}.staging-{pid}`` beside ``out`` and, while ``out`` exists,
    ``.{name}.old{pid}`` (the earlier folder of a replacement), of processes that no longer run."""
    try:
        entries = sorted(out.parent.iterdir())
    except OSError:
        return []
    found = []
    for p in entries:
        for pattern, what in ((STAGING_RE, "staging folder"), (OLD_RE, "replaced folder")):
            m = pattern.fullmatch(p.name)
            if (m and m["name"] == out.name and p.is_dir() and not p.is_symlink()
                    and not pid_alive(int(m["pid"])) and (pattern is STAGING_RE or out.is_dir())):
                found.append((p, f"left-over {what} of a killed run (pid {m['pid']})"))
    return found


#: a split's partial sequence folder (:func:`asdflow_gt.splits.tasks.build_sequence`)
_PARTIAL_RE = re.compile(r"\.(?P<name>.+)\.partial(?P<pid>\d+)")


def find_leftovers(data, inside: bool = True) -> list[tuple[Path, str]]:
    """``(path, description)`` of what killed runs (``kill -9``) left in or beside the folder
    ``data``, each of a process that no longer runs: staging folders and replaced folders beside
    it (:data:`STAGING_RE`, :data:`OLD_RE`), temporary files (``.{stem}.tmp{pid}{suffix}``),
    staging folders and a split's partial sequence folders in it."""
    data = Path(data).absolute()
    found = _leftovers_beside(data)
    if inside and data.is_dir():
        for p in sorted(data.rglob(".*")):
            if any(q in p.parents for q, _ in found):
                continue
            if p.is_file() and not p.is_symlink():
                m = TEMPORARY_RE.fullmatch(p.name)
                if m and not pid_alive(int(m["pid"])):
                    found.append((p, f"left-over temporary file of a killed run (pid {m['pid']})"))
            elif p.is_dir() and not p.is_symlink():
                m = STAGING_RE.fullmatch(p.name) or _PARTIAL_RE.fullmatch(p.name)
                if m and not pid_alive(int(m["pid"])):
                    found.append((p, f"left-over staging folder of a killed run (pid {m['pid']})"))
    return found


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
    remove_leftovers(out, inside=False)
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
        try:
            finish(stage, out)
        except OSError as exc:                      # the target itself may not be written
            if exc.errno in NOT_WRITABLE:
                raise InputError(f"cannot write here ({exc.strerror})", out) from None
            raise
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


def check_writable(out, what: str = "output folder") -> Path:
    """``out`` as a Path, once its place has been found writable: a probe folder is made beside
    it and removed at once (with any parent folders it needed). For a command to refuse an output
    it could not write before its expensive work, not after (:class:`InputError`, one line)."""
    with _staged(out, what, lambda stage, final: None):
        pass
    return Path(out)


def staged_replacement(out, what: str = "output folder", *, kind: str, layout=None, whose: str | None = None):
    """Like :func:`staged_output`, but on success the staged folder replaces ``out`` as a whole.

    ``kind`` names the output (``'data set'``, ``'export kitti'``): the staged folder gets a
    :data:`MARKER` of it, and an existing ``out`` is replaced only when it is empty or an output of
    that kind holding nothing else (``layout``: the writer's own layout, for outputs written before
    the marker existed; :func:`check_replaceable`). That is checked before the block runs, so
    before any expensive work, and again before the swap."""
    check_replaceable(out, kind, layout, what, whose)

    def finish(stage: Path, final: Path) -> None:
        write_marker(stage, kind)
        check_replaceable(final, kind, layout, what, whose)     # a file put there during the run
        swap_folder(stage, final)
    return _staged(out, what, finish)


__all__ = ["MARKER", "OLD_RE", "STAGING_RE", "check_output_dir", "check_replaceable", "check_writable", "find_leftovers",
           "first_missing", "foreign_entries", "marker_bytes", "read_marker", "remove_leftovers", "staged_output",
           "staged_replacement", "write_marker"]
