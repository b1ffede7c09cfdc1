"""Atomic file writes and folder swaps: a reader never sees a half-written file.

Every writer of the project goes through these: :func:`atomic_path` for writers that need a
path (OpenEXR), :func:`write_file` for bytes or text, :func:`write_files` for several files
that appear together, :class:`AtomicFile` for a file written in pieces (a tar shard),
:func:`write_image` / :func:`write_png` for images, :func:`swap_folder` to replace a folder as a
whole. Temporary names sit beside the target (same file system, so the final rename is atomic)
and keep its extension (OpenCV picks the format by it); they are removed when the write fails.
"""
from __future__ import annotations

import errno
import os
import re
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import InputError, require_file
from .headers import check_png_header, read_png_header
from .native import native_output_captured


def make_folder(folder: Path, named=None) -> None:
    """``folder`` and its parents, created; :class:`InputError` naming ``named`` (default: the
    folder) where a file stands in the way or the place cannot be written (no permission, a
    read-only file system), which are the caller's choice of path, not a bug."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        blocker = next((p for p in (folder, *folder.parents) if p.exists() and not p.is_dir()), None)
        if blocker is not None:
            raise InputError(f"cannot write here ({blocker} is a file, not a folder)", named or folder) from None
        if exc.errno in (*NOT_WRITABLE, errno.ENOENT):
            raise InputError(f"cannot write here ({exc.strerror})", named or folder) from None
        raise


#: errors of a place the caller may not write (no permission, a read-only file system): bad input
NOT_WRITABLE = (errno.EACCES, errno.EPERM, errno.EROFS)

#: the name of a temporary file (:func:`_temporary`): ``.{stem}.tmp{pid}{suffix}``
TEMPORARY_RE = re.compile(r"\.(?P<stem>.+)\.tmp(?P<pid>\d+)(?P<suffix>\.[^.]*)?")


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` still runs (a process of another user counts as running)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OverflowError, ValueError):      # no such pid can exist
        return False
    return True


def _temporary(path: Path) -> Path:
    """The temporary name of ``path`` while it is written: hidden, beside it, same extension.
    A temporary file of ``path`` that a killed process left (its pid no longer runs) is removed."""
    _remove_dead_temporaries(path)
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


#: folder -> {(stem, suffix): [names]}: the temporary files found there, listed once per process
_FOUND_TEMPORARIES: dict[str, dict] = {}


def _remove_dead_temporaries(path: Path) -> None:
    """Remove the temporary files of ``path`` (exactly its stem and suffix) whose process is gone;
    the folder is listed once per process (a new folder costs nothing after that)."""
    folder = str(path.parent)
    found = _FOUND_TEMPORARIES.get(folder)
    if found is None:
        found = {}
        try:
            with os.scandir(folder) as entries:
                for e in entries:
                    m = TEMPORARY_RE.fullmatch(e.name)
                    if m and int(m["pid"]) != os.getpid():
                        found.setdefault((m["stem"], m["suffix"] or ""), []).append(e.name)
        except OSError:
            pass
        if len(_FOUND_TEMPORARIES) > 10000:
            _FOUND_TEMPORARIES.clear()
        _FOUND_TEMPORARIES[folder] = found
    for name in found.pop((path.stem, path.suffix), ()):
        m = TEMPORARY_RE.fullmatch(name)
        if not pid_alive(int(m["pid"])):
            (path.parent / name).unlink(missing_ok=True)


def _open_temporary(tmp: Path, target: Path):
    """Open ``tmp`` for writing; a place that may not be written is bad input naming ``target``."""
    try:
        return open(tmp, "wb")
    except OSError as exc:
        if exc.errno in NOT_WRITABLE:
            raise InputError(f"cannot write here ({exc.strerror})", target) from None
        raise


@contextmanager
def atomic_path(path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; renamed onto ``path`` when the block succeeds,
    removed when it raises. Parent folders are created."""
    path = Path(path)
    make_folder(path.parent, path)
    tmp = _temporary(path)
    _open_temporary(tmp, path).close()      # a place that may not be written: one line, before any work
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_file(path, data: bytes | str) -> Path:
    """Write ``data`` (bytes, or text as UTF-8) to ``path`` atomically; returns the path."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_files(files) -> list[Path]:
    """Write several files, ``(path, bytes)`` pairs, each atomically: all of them are written to
    temporary names first, and only when every one is complete are they renamed into place, one
    by one in the order given. A failed write renames nothing; a failure between two renames
    (a full disk cannot cause one) leaves the files renamed so far. Temporary files are removed
    either way. Put last the file whose presence makes the group visible (a sample's meta.json).
    Returns the paths."""
    files = [(Path(p), data) for p, data in files]
    for p, _ in files:
        make_folder(p.parent, p)
    tmps = [_temporary(p) for p, _ in files]
    try:
        for tmp, (p, data) in zip(tmps, files):
            with _open_temporary(tmp, p) as f:
                f.write(data)
        for tmp, (p, _) in zip(tmps, files):
            os.replace(tmp, p)
    finally:
        for tmp in tmps:
            tmp.unlink(missing_ok=True)
    return [p for p, _ in files]


class AtomicFile:
    """A binary file written in pieces (``write``) under a temporary name beside ``path``:
    :meth:`commit` closes it and renames it onto ``path``, :meth:`discard` closes and removes it.
    As a context manager it commits when the block succeeds and discards when it raises.
    Parent folders are created."""

    def __init__(self, path):
        self.path = Path(path)
        make_folder(self.path.parent, self.path)
        self._tmp = _temporary(self.path)
        self._file = _open_temporary(self._tmp, self.path)

    def write(self, data) -> int:
        return self._file.write(data)

    def commit(self) -> Path:
        """Close the file and rename it onto :attr:`path`; returns the path."""
        try:
            self._file.close()
            os.replace(self._tmp, self.path)
        finally:
            self._tmp.unlink(missing_ok=True)
        return self.path

    def discard(self) -> None:
        """Close the file and remove it; :attr:`path` is left as it was."""
        try:
            self._file.close()
        finally:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "AtomicFile":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False


def write_image(path, image: np.ndarray, params=()) -> Path:
    """Write ``image`` as OpenCV stores it (channels in OpenCV's BGR order; the format from the
    extension of ``path``, ``params`` OpenCV's write flags such as ``(cv2.IMWRITE_JPEG_QUALITY,
    95)``), atomically; returns the path."""
    import cv2        # here, not at import: a process that forks workers must not start OpenCV's threads
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image, list(params)):
            raise OSError(f"cannot write {path}")
    return Path(path)


def write_png(path, image: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 RGB image, or an (H, W) uint8/uint16 one, as PNG, atomically."""
    return write_image(path, np.ascontiguousarray(image[..., ::-1] if image.ndim == 3 else image))


def read_png(source, where=None, *, flags: str = "color", shape=None) -> np.ndarray:
    """Decode a PNG from a path or bytes: ``flags='color'`` gives (H, W, 3) uint8 RGB,
    ``'unchanged'`` the stored array. Its header is checked first: ``shape`` (height, width, ...)
    is the size the caller expects (None: the pixel ceiling of :mod:`.headers`), and a file much
    larger than its pixels is refused. :class:`InputError` naming ``where`` (or the path) when it
    is missing, is not what its header says or does not decode."""
    import cv2
    # the pixels as stored: an EXIF orientation chunk must not turn them after the header was checked
    mode = (cv2.IMREAD_COLOR if flags == "color" else cv2.IMREAD_UNCHANGED) | cv2.IMREAD_IGNORE_ORIENTATION
    if isinstance(source, (bytes, bytearray, memoryview)):
        data, name = bytes(source), where
        header = read_png_header(data[:33], name)
        check_png_header(header, name, shape=shape, file_bytes=len(data))
    else:
        name = where or source
        require_file(source, name)
        with open(source, "rb") as f:
            header = read_png_header(f.read(33), name)
            check_png_header(header, name, shape=shape, file_bytes=os.fstat(f.fileno()).st_size)
            f.seek(0)
            data = f.read()
    with native_output_captured():          # libpng's own complaint about a corrupt file
        img = cv2.imdecode(np.frombuffer(data, np.uint8), mode) if data else None
    if img is None:
        raise InputError("cannot decode PNG", name)
    if img.shape[:2] != (header.height, header.width):
        raise InputError(f"decodes to {img.shape[1]}x{img.shape[0]} pixels, its header says "
                         f"{header.width}x{header.height}", name)
    if flags == "color":
        return img[..., ::-1].copy()
    return img


def swap_folder(stage: Path, final: Path) -> None:
    """Put the complete folder ``stage`` in the place of ``final`` (replaced as a whole, if it
    exists): ``final`` is renamed aside, ``stage`` renamed into place, the old folder removed."""
    if final.exists():
        old = final.with_name(f".{final.name}.old{os.getpid()}")      # (see staging.OLD_RE)
        shutil.rmtree(old, ignore_errors=True)
        final.rename(old)
        stage.rename(final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        stage.rename(final)


__all__ = ["NOT_WRITABLE", "TEMPORARY_RE", "AtomicFile", "atomic_path", "make_folder", "pid_alive", "read_png",
           "swap_folder", "write_file", "write_files", "write_image", "write_png"]
