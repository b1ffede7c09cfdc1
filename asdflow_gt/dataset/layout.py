"""What a data path holds, decided in one place, and its entries in key order.

Three layouts hold samples, and every reader, writer and check of the project (``iter_samples``,
``DataSet``, ``pack``, ``verify``, exports, statistics, evaluation, tracking) takes any of them:

* ``samples``: a sample directory, each member a file ``{root}/{sequence}/{camera}/{frame}.{extension}``
  (as ``from-capture`` and ``render-sequence`` write it);
* ``shards``: a folder whose ``manifest.json`` lists tar shards (a split data set is one: its
  shards lie in ``sequences/{name}/``);
* ``tar``: a single shard file.

An *entry* is ``(where, key, {extension: bytes})``: the shard or sample directory it came from,
the key ``{sequence}/{camera}/{frame}`` and its members (:mod:`asdflow_gt.sample` decodes them).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from ..errors import VERIFY, InputError
from ..sample import EXTENSIONS, Sample, decode_entry, find_samples, member_extensions, member_path, read_member
from ..schema import DIRECTIONS
from .manifest import check_shard_keys, check_shard_size, enclosing_entry, is_dataset, read_manifest
from .tarfiles import is_tar, iter_tar_entries, iter_tar_names

KINDS = ("samples", "shards", "tar")


def directory_keys(root) -> list[str]:
    """Sorted keys of every sample (forward or backward) in a sample directory."""
    root = Path(root)
    keys = set()
    for pattern in ("*.flow.exr", "*.meta.json"):
        for p in root.rglob(pattern):
            rel = p.parent.relative_to(root).as_posix()
            keys.add(f"{rel}/{p.name.split('.', 1)[0]}")
    bad = [k for k in keys if len(k.split("/")) != 3]
    if bad:
        raise InputError(f"sample files must lie at {{sequence}}/{{camera}}/{{frame}}.*; found {sorted(bad)[:3]}", root)
    return sorted(keys)


def directory_entry(root, key: str, extensions=EXTENSIONS) -> dict[str, bytes]:
    """Raw file bytes ``{extension: bytes}`` of one key of a sample directory (the members
    among ``extensions`` that exist)."""
    out = {}
    for ext in extensions:
        p = member_path(root, key, ext)
        if p.is_file():
            out[ext] = read_member(p, ext)
    return out


def wanted_extensions(directions) -> tuple[str, ...]:
    """The members needed to decode the samples of ``directions`` (RGB goes with forward)."""
    want = set()
    for d in directions:
        want.update(member_extensions(d))
        if d == "forward":
            want.update(("rgb.png", "rgb1.png"))
    return tuple(e for e in EXTENSIONS if e in want)


@dataclass(frozen=True)
class Layout:
    """A data path and its kind (one of :data:`KINDS`); see the module doc."""
    path: Path
    kind: str

    # --- what is there
    def manifest(self) -> dict:
        """The manifest of a ``shards`` data set."""
        if self.kind != "shards":
            raise ValueError(f"a {self.kind} layout has no manifest")
        return read_manifest(self.path)

    def shard_entries(self) -> list[tuple[Path, dict | None]]:
        """``(shard file, its manifest entry)`` in manifest order; a lone ``tar`` gets the entry of
        the nearest manifest above it that lists it (None if none does)."""
        if self.kind == "tar":
            return [(self.path, enclosing_entry(self.path))]
        if self.kind == "samples":
            return []
        return [(self.path / s["name"], s) for s in self.manifest()["shards"]]

    def keys(self) -> list[str]:
        """Every key, sorted (``tar`` and ``shards`` read the manifest or the tar headers)."""
        if self.kind == "samples":
            return directory_keys(self.path)
        if self.kind == "shards":
            return sorted(k for s in self.manifest()["shards"] for k in s.get("keys", []))
        return sorted({key for key, _ in iter_tar_names(self.path)})

    def count(self, directions=DIRECTIONS) -> int:
        """Number of samples of ``directions`` (from the manifest or the file names where possible)."""
        if self.kind == "shards":
            c = self.manifest()["counts"]
            return sum(int(c.get(d, 0)) for d in directions)
        if self.kind == "samples":
            directory_keys(self.path)          # the folder's layout checked as the readers check it
            return sum(len(find_samples(self.path, d)) for d in directions)
        have: dict[str, set] = {}
        for key, ext in iter_tar_names(self.path):
            have.setdefault(key, set()).add(ext)
        return sum(any(e in exts for e in member_extensions(d)) for exts in have.values() for d in directions)

    # --- reading
    def entries(self, extensions=EXTENSIONS, keys=None) -> Iterator[tuple[str, str, dict[str, bytes]]]:
        """``(where, key, members)`` of every key in key order. A sample directory reads only the
        member files among ``extensions`` (of ``keys``, when the caller already listed them); a
        shard yields every member."""
        if self.kind == "samples":
            for key in directory_keys(self.path) if keys is None else keys:
                yield str(self.path), key, directory_entry(self.path, key, extensions)
            return
        seen: dict[str, Path] = {}
        for p, entry in self.shard_entries():
            if not p.is_file():
                raise InputError("shard listed in manifest.json is missing", p)
            check_shard_size(p, entry)
            read = []
            for key, members in iter_tar_entries(p):
                if key in seen:
                    raise InputError(f"key {key!r} is stored in {seen[key]} too", p, step=VERIFY)
                seen[key] = p
                read.append(key)
                yield str(p), key, members
            check_shard_keys(p, entry, read)

    def decode(self, where: str, key: str, members: dict, directions=DIRECTIONS) -> list[Sample]:
        """The samples of one entry; errors name the member's file (``samples``) or ``shard:key.ext``."""
        if self.kind == "samples":
            return decode_entry(key, members, directions=directions,
                                name_of=lambda ext: str(member_path(where, key, ext)))
        return decode_entry(key, members, directions=directions, where=where)

    def samples(self, directions=DIRECTIONS) -> Iterator[Sample]:
        """Every sample of ``directions``, in key order (per key in ``directions`` order)."""
        for where, key, members in self.entries(wanted_extensions(directions)):
            yield from self.decode(where, key, members, directions)


def layout_of(data) -> Layout:
    """The :class:`Layout` of ``data``; :class:`InputError` when it is missing."""
    data = Path(data)
    if not data.exists():
        raise InputError("data set is missing", data)
    if data.is_file():
        if not is_tar(data):
            raise InputError("not a shard (.tar), a data set or a sample directory", data)
        return Layout(data, "tar")
    return Layout(data, "shards" if is_dataset(data) else "samples")


__all__ = ["KINDS", "Layout", "directory_entry", "directory_keys", "layout_of", "wanted_extensions"]
