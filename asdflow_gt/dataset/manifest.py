"""The manifest of a shard data set (``asdflow-shards/1``): assembled, read and checked here only.

``manifest.json`` lists every shard (``name`` relative to the data set, ``sha256``, ``bytes``,
``keys`` in order, ``count``, ``forward``, ``backward``) with the totals in ``counts``, the
options that made the data set (``config``, ``seed``, ``shard_size``) and every distinct
``meta.json`` generator. A split data set also lists its ``sequences`` (and counts them).
"""
from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Iterable

from ..errors import VERIFY, InputError
from ..io.jsonio import read_json
from ..io.schemas import NAME, Any, Field, Fields, Int, List, Str, validate
from ..schema import SAMPLE_FORMAT

FORMAT = "asdflow-shards/1"
MANIFEST = "manifest.json"
SHARD_NAME = "shard-{:06d}.tar"
SHARD_RE = re.compile(r"^shard-\d{6}\.tar$")
#: a shard's name in a manifest: ``shard-NNNNNN.tar``, optionally in sub-folders of the data set
#: (split data sets keep each sequence's shards in ``sequences/{name}/``)
SHARD_PATH_RE = re.compile(r"^(?:[A-Za-z0-9_][A-Za-z0-9_.-]*/)*shard-\d{6}\.tar$")

_COUNT = Int(0)
#: ``manifest.json`` of a data set (see docs/data-sets.md); other keys are allowed
MANIFEST_JSON = Fields({
    "format": Field(Str(choices=(FORMAT,)), doc="the format"),
    "sample_format": Field(Str(choices=(SAMPLE_FORMAT,)), SAMPLE_FORMAT, doc="the samples' format"),
    "shard_size": Field(Int(1), None, doc="the shard size limit in bytes"),
    "config": Field(Any(), None, doc="what made the data"),
    "seed": Field(Any(), None, doc="the samples' common generator seed"),
    "generators": Field(List(Fields({})), [], doc="every distinct `meta.json` generator block"),
    "counts": Field(Fields({**{k: Field(_COUNT, doc=f"number of {k}") for k in
                               ("shards", "keys", "forward", "backward", "bytes")},
                            "sequences": Field(_COUNT, None, doc="number of sequences (a split)")}),
                    doc="the totals (`verify` checks them against the shards)"),
    "shards": Field(List(Fields({
        "name": Field(Str(pattern=SHARD_PATH_RE.pattern[1:-1], meaning="a shard path `[folder/]shard-NNNNNN.tar`"),
                      doc="the shard's path in the data set"),
        "sha256": Field(Str(pattern="[0-9a-f]{64}", meaning="64 lower-case hex digits"), None,
                        doc="its sha256 (verify hashes the shard)"),
        "bytes": Field(_COUNT, None, doc="its size (every reader compares it)"),
        "keys": Field(List(Str(nonempty=True)), doc="the keys it holds, in order"),
        "count": Field(_COUNT, None, doc="number of keys"),
        "forward": Field(_COUNT, None, doc="keys with a forward sample"),
        "backward": Field(_COUNT, None, doc="keys with a backward sample"),
    })), doc="every shard, in order"),
    "sequences": Field(List(Fields({"name": Field(NAME, doc="the sequence's folder"),
                                    "index": Field(Int(0), None, doc="its index in the split"),
                                    "seed": Field(Any(), None, doc="its seed")})), None,
                       doc="a split's sequences"),
    "tracks": Field(List(Fields({
        "camera": Field(Str(nonempty=True), doc="the camera"),
        "name": Field(Str(pattern=r"(?:sequences/(?!\.\.?/)[^/\\\x00-\x1f]+/)?(?:tracks/)?(?!\.\.?$)[^/\\\x00-\x1f]+",
                          meaning="a path in the sequence folder (`tracks/{camera}.npz`; in DATA's manifest "
                                  "`sequences/{name}/tracks/{camera}.npz`)"),
                      doc="the file's path in the sequence folder (in DATA's manifest: in DATA)"),
        "sha256": Field(Str(pattern="[0-9a-f]{64}", meaning="64 lower-case hex digits"), doc="its sha256"),
        "bytes": Field(_COUNT, doc="its size"),
    })), None, doc="a split's point tracks files (`tracks:` of the split file): a sequence's in its manifest, "
                    "all of them in DATA's"),
})


class Generators:
    """The distinct ``generator`` records of ``meta.json`` files, in a canonical order."""

    def __init__(self):
        self._by_json: dict[str, dict] = {}

    def add(self, generator) -> None:
        if isinstance(generator, dict):
            self._by_json.setdefault(json.dumps(generator, sort_keys=True), generator)

    def add_meta(self, meta_bytes: bytes) -> None:
        """Add the generator of one raw meta.json (ignored when it does not parse)."""
        try:
            self.add(json.loads(meta_bytes).get("generator"))
        except (ValueError, AttributeError):      # not JSON (decode errors are ValueErrors)
            pass

    def sorted(self) -> list[dict]:
        return [self._by_json[k] for k in sorted(self._by_json)]


def build_manifest(shards: list[dict], *, shard_size: int, config, seed, generators: Iterable[dict],
                   sequences: list[dict] | None = None, tracks: list[dict] | None = None) -> dict:
    """The manifest of a data set made of ``shards`` (shard entries, in order)."""
    gens = Generators()
    for g in generators:
        gens.add(g)
    counts = {"shards": len(shards), "keys": sum(s["count"] for s in shards),
              "forward": sum(s["forward"] for s in shards), "backward": sum(s["backward"] for s in shards),
              "bytes": sum(s["bytes"] for s in shards)}
    manifest = {"format": FORMAT, "sample_format": SAMPLE_FORMAT, "shard_size": shard_size,
                "config": config, "seed": seed, "generators": gens.sorted(), "counts": counts,
                "shards": shards}
    if sequences is not None:
        manifest["sequences"] = sequences
        counts["sequences"] = len(sequences)
    if tracks:
        manifest["tracks"] = tracks
    return manifest


def is_dataset(path) -> bool:
    """Whether ``path`` is a shard data set (a directory with ``manifest.json``)."""
    return (Path(path) / MANIFEST).is_file()


def read_manifest(data) -> dict:
    """The manifest of the data set ``data``; :class:`InputError` naming it when it is not one."""
    path = Path(data) / MANIFEST
    m = read_json(path)
    if not isinstance(m, dict) or m.get("format") != FORMAT:
        raise InputError(f"not an {FORMAT} manifest (key 'format': {m.get('format') if isinstance(m, dict) else None!r})",
                         path)
    validate(m, MANIFEST_JSON, path)
    for s in m["shards"]:
        if not isinstance(s, dict) or not SHARD_PATH_RE.match(str(s.get("name", ""))):
            raise InputError(f"bad shard entry {s!r}", path)
    return m


def file_sha256(path) -> tuple[str, int]:
    """(sha256 hex, size in bytes) of a file, read in 1 MiB blocks."""
    h, n = hashlib.sha256(), 0
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
            n += len(block)
    return h.hexdigest(), n


def shard_matches(path: Path, entry: dict) -> bool:
    """Whether the shard file ``path`` has the size and sha256 its manifest ``entry`` records."""
    if not path.is_file() or path.stat().st_size != entry.get("bytes"):
        return False
    return file_sha256(path)[0] == entry.get("sha256")


def enclosing_entry(shard: Path) -> dict | None:
    """The entry of the nearest ``manifest.json`` in ``shard``'s folder or above that lists it (so
    a lone shard is checked against its manifest too); None when no manifest lists it."""
    shard = Path(shard).resolve()
    for folder in shard.parents:
        if not (folder / MANIFEST).is_file():
            continue
        rel = shard.relative_to(folder).as_posix()
        try:
            entries = read_manifest(folder)["shards"]
        except InputError:
            continue
        for e in entries:
            if e.get("name") == rel:
                return dict(e)
    return None


def check_shard_size(path: Path, entry: dict | None) -> None:
    """The readers' cheap guard (a stat, no hashing): a shard whose size is not its manifest
    entry's ``bytes`` is an :class:`InputError` (a copy cut short, even at a member boundary, would
    otherwise read as a shard with fewer samples)."""
    if entry is None or not isinstance(entry.get("bytes"), int):
        return
    size = path.stat().st_size
    if size != entry["bytes"]:
        raise InputError(f"{size} bytes, the manifest says {entry['bytes']} (truncated or replaced?)", path,
                         step=VERIFY)


def check_shard_keys(path: Path, entry: dict | None, keys: list) -> None:
    """After reading a shard: the keys it held are those its manifest entry lists."""
    if entry is None or not isinstance(entry.get("keys"), list) or keys == entry["keys"]:
        return
    missing = [k for k in entry["keys"] if k not in set(keys)]
    raise InputError(f"holds {len(keys)} key(s), the manifest lists {len(entry['keys'])}"
                     f"{f' (missing {missing[0]!r} ...)' if missing else ''}", path, step=VERIFY)


__all__ = ["FORMAT", "MANIFEST", "MANIFEST_JSON", "SHARD_NAME", "SHARD_PATH_RE", "SHARD_RE", "Generators", "build_manifest",
           "check_shard_keys", "check_shard_size", "enclosing_entry", "file_sha256", "is_dataset", "read_manifest",
           "shard_matches"]
