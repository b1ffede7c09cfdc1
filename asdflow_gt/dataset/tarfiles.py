"""Tar files of samples (WebDataset convention), read and written here only.

A member is named ``{key}.{extension}`` (:func:`split_member`): the key ``{sequence}/{camera}/{frame}``
and an extension of :data:`asdflow_gt.sample.EXTENSIONS`; the members of one key are adjacent.
The data-set layout (:mod:`.layout`), the readers, ``verify`` and the shard writer
(:mod:`.shards`) all go through this module.

Written tars are deterministic (:class:`TarWriter`): POSIX (pax) format, every header with mtime
0, uid/gid 0, empty user/group names, mode 0444; no timestamps or host names anywhere. They are
written under a temporary name and renamed when complete (:class:`asdflow_gt.io.files.AtomicFile`).
"""
from __future__ import annotations

import hashlib
import io
import os
import re
import tarfile
from pathlib import Path
from typing import Iterator

from ..errors import InputError
from ..io.files import AtomicFile
from ..sample import member_limit

_MEMBER_RE = re.compile(r"^((?:.*/|)[^./]+)\.([^/]+)$")   # webdataset's key / extension split
#: a pax extended header (name longer than ustar's 99 characters) costs three more 512-byte blocks
_PAX_HEADER_BYTES = 3 * tarfile.BLOCKSIZE


def check_key(key: str) -> str:
    """A key ``{sequence}/{camera}/{frame}``: three non-empty parts, no '.' in the frame, no '..'."""
    parts = key.split("/")
    if len(parts) != 3 or any(p in ("", ".", "..") for p in parts) or "." in parts[2]:
        raise ValueError(f"key must be {{sequence}}/{{camera}}/{{frame}} without '.' in the frame, got {key!r}")
    return key


def split_member(name: str) -> tuple[str, str]:
    """``'seq/cam/000001.backward.flow.exr'`` -> ``('seq/cam/000001', 'backward.flow.exr')``."""
    m = _MEMBER_RE.match(name)
    if not m:
        raise ValueError(f"tar member {name!r} is not {{key}}.{{extension}}")
    return m.group(1), m.group(2)


_KINDS = {tarfile.SYMTYPE: "a symbolic link", tarfile.LNKTYPE: "a hard link", tarfile.CHRTYPE: "a device",
          tarfile.BLKTYPE: "a device", tarfile.FIFOTYPE: "a fifo", tarfile.DIRTYPE: "a folder",
          tarfile.GNUTYPE_SPARSE: "a sparse file", tarfile.CONTTYPE: "a contiguous file"}
def check_member(info: tarfile.TarInfo, path: Path, file_size: int | None) -> tuple[str, str]:
    """``(key, extension)`` of a member that may be read: a plain relative name ``{key}.{ext}``
    (no absolute path, no '..'), a regular file, a size within :func:`member_limit` and within
    the tar file (``file_size``, when known). Otherwise an :class:`InputError` naming the tar,
    raised from the member's header alone, before any of its bytes is read."""
    name = info.name
    parts = name.split("/")
    if name.startswith("/") or "\\" in name or any(p in ("", ".", "..") for p in parts):
        raise InputError(f"tar member {name!r} is not a plain relative name", path)
    if info.type not in (tarfile.REGTYPE, tarfile.AREGTYPE):
        raise InputError(f"tar member {name!r} is {_KINDS.get(info.type, f'of type {info.type!r}')}, "
                         f"not a regular file", path)
    try:
        key, ext = split_member(name)
    except ValueError as exc:
        raise InputError(str(exc), path) from None
    if info.size > member_limit(ext):
        raise InputError(f"tar member {name!r} declares {info.size} bytes, more than a {ext} member may "
                         f"hold ({member_limit(ext)})", path)
    if file_size is not None and info.offset_data + info.size > file_size:
        raise InputError(f"tar member {name!r} declares {info.size} bytes, past the end of the file "
                         f"(truncated?)", path)
    return key, ext


def _file_size(path: Path, fileobj) -> int | None:
    try:
        return os.fstat(fileobj.fileno()).st_size if fileobj is not None else path.stat().st_size
    except (AttributeError, OSError, ValueError):
        return None


def _unreadable(path: Path, exc: BaseException) -> InputError:
    return InputError(f"cannot read tar ({exc.__class__.__name__}: {exc})", path)


# ----------------------------------------------------------------------------- reading
def iter_tar_entries(path, fileobj=None) -> Iterator[tuple[str, dict[str, bytes]]]:
    """``(key, {extension: bytes})`` of a tar in file order; members of a key must be adjacent."""
    path = Path(path)
    seen: set = set()
    key, members = None, {}
    size = _file_size(path, fileobj)
    try:
        with tarfile.open(path if fileobj is None else None, mode="r|", fileobj=fileobj) as tf:
            for info in tf:
                k, ext = check_member(info, path, size)
                if k != key:
                    if key is not None:
                        yield key, members
                    if k in seen:
                        raise InputError(f"members of key {k!r} are not adjacent", path)
                    seen.add(k)
                    key, members = k, {}
                if ext in members:
                    raise InputError(f"duplicate member {info.name!r}", path)
                members[ext] = tf.extractfile(info).read()
    except (tarfile.TarError, EOFError, OSError) as exc:
        raise _unreadable(path, exc) from None
    if key is not None:
        yield key, members


def iter_tar_names(path) -> Iterator[tuple[str, str]]:
    """``(key, extension)`` of every member of a tar, from the tar headers alone."""
    for key, ext, _, _ in iter_tar_members(path):
        yield key, ext


def iter_tar_members(path) -> Iterator[tuple[str, str, int, int]]:
    """``(key, extension, offset, size)`` of every member of a tar, from its headers alone: the
    member's bytes are ``size`` bytes at ``offset`` of the file (for reads with ``seek``)."""
    path = Path(path)
    size = _file_size(path, None)
    try:
        with tarfile.open(path, "r:") as tf:
            for info in tf:
                key, ext = check_member(info, path, size)
                yield key, ext, info.offset_data, info.size
    except (tarfile.TarError, EOFError, OSError) as exc:
        raise _unreadable(path, exc) from None


def is_tar(path) -> bool:
    """Whether the file ``path`` is a tar (by its name ``.tar`` or its content)."""
    path = Path(path)
    return path.suffix == ".tar" or tarfile.is_tarfile(path)


# ----------------------------------------------------------------------------- writing
def tar_size(offset: int) -> int:
    """Bytes of a tar whose members end at ``offset``: + 2 zero blocks, padded to 20 blocks."""
    return -(-(offset + 2 * tarfile.BLOCKSIZE) // tarfile.RECORDSIZE) * tarfile.RECORDSIZE


def member_bytes(key: str, members: dict[str, bytes]) -> int:
    """Bytes that the members ``{extension: bytes}`` of ``key`` take in a tar (headers included)."""
    return sum(tarfile.BLOCKSIZE + -(-len(b) // tarfile.BLOCKSIZE) * tarfile.BLOCKSIZE +
               (_PAX_HEADER_BYTES if len(key) + len(e) >= 99 else 0) for e, b in members.items())


def _tarinfo(name: str, size: int) -> tarfile.TarInfo:
    ti = tarfile.TarInfo(name)
    ti.size, ti.mtime, ti.mode, ti.type = size, 0, 0o444, tarfile.REGTYPE
    ti.uid = ti.gid = 0
    ti.uname = ti.gname = ""
    return ti


class _HashingFile:
    """A write-only file wrapper that hashes and counts what goes through it."""

    def __init__(self, f):
        self.f, self.sha, self.n = f, hashlib.sha256(), 0

    def write(self, b):
        self.sha.update(b)
        self.n += len(b)
        return self.f.write(b)

    def tell(self):
        return self.n


class TarWriter:
    """A deterministic tar (see the module doc) written atomically to ``path``, hashed as it is
    written: :meth:`add` members, then :meth:`commit` (the file appears, complete) or
    :meth:`discard` (nothing appears)."""

    def __init__(self, path):
        self.path = Path(path)
        self._file = AtomicFile(self.path)
        self._hash = _HashingFile(self._file)
        # a tar stream into the atomic file (no file of its own)
        self._tar = tarfile.TarFile(fileobj=self._hash, mode="w", format=tarfile.PAX_FORMAT)

    @property
    def offset(self) -> int:
        """Bytes written so far (the end of the last member)."""
        return self._tar.offset

    def add(self, name: str, data: bytes) -> None:
        """Add the member ``name`` holding ``data``."""
        self._tar.addfile(_tarinfo(name, len(data)), io.BytesIO(data))

    def commit(self) -> tuple[str, int]:
        """Finish the tar and rename it into place; returns its (sha256 hex, size in bytes)."""
        self._tar.close()
        self._file.commit()
        return self._hash.sha.hexdigest(), self._hash.n

    def discard(self) -> None:
        """Drop the tar being written (its temporary file)."""
        self._file.discard()


__all__ = ["TarWriter", "check_key", "check_member", "is_tar", "iter_tar_entries", "iter_tar_members", "iter_tar_names", "member_bytes",
           "split_member", "tar_size"]
