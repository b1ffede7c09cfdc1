"""Tar shards (WebDataset convention) with a manifest: format ``asdflow-shards/1``.

A data set directory ``DATA/`` holds::

    manifest.json        format version, shards (name, sha256, bytes, keys, counts), config, seed
    shard-000000.tar     POSIX (pax) tar; members {key}.{ext}, all members of one key adjacent
    shard-000001.tar     ...

The key is ``{sequence}/{camera}/{frame}`` and the member extensions are those of a sample
directory (``EXTENSIONS``, in that order within a key)::

    {key}.flow.exr  {key}.meta.json  {key}.rgb.png  {key}.rgb1.png
    {key}.backward.flow.exr  {key}.backward.meta.json

so ``webdataset.WebDataset(urls)`` yields one dict per key with those extensions as fields (the
backward sample of frame t+1 -> t shares the key of frame t+1, as in a sample directory).

Tar bytes are deterministic: keys in sorted order, members in ``EXTENSIONS`` order, every header
with mtime 0, uid/gid 0, empty user/group names, mode 0444; no timestamps or host names anywhere
(:class:`~asdflow_gt.dataset.tarfiles.TarWriter`). A shard is written under a temporary name and
renamed when complete; ``manifest.json`` is written last (also atomically), so a data set with a
manifest is always complete.
"""
from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from ..errors import InputError
from ..io import check_replaceable, make_folder, remove_leftovers, staged_replacement
from ..io.jsonio import write_json
from ..sample import DEFAULT_COMPRESSION, DEFAULT_LAYOUT, EXTENSIONS, Sample, encode_sample
from .layout import layout_of
from .manifest import MANIFEST, SHARD_NAME, SHARD_RE, Generators, build_manifest
from .tarfiles import TarWriter, check_key, member_bytes, tar_size

log = logging.getLogger(__name__)

DEFAULT_SHARD_SIZE = 10 ** 9
_UNITS = {"": 1, "b": 1, "kb": 10 ** 3, "mb": 10 ** 6, "gb": 10 ** 9, "tb": 10 ** 12,
          "kib": 2 ** 10, "mib": 2 ** 20, "gib": 2 ** 30, "tib": 2 ** 40}


def parse_size(text) -> int:
    """Bytes of ``'1GB'`` (10^9), ``'500MB'``, ``'64KiB'`` (2^16), ``'1.5GB'`` or a plain integer."""
    if isinstance(text, int):
        size = text
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([a-zA-Z]*)\s*", str(text))
        if not m or m.group(2).lower() not in _UNITS:
            raise InputError(f"shard size must look like 1GB, 500MB, 64KiB or a number of bytes, got {text!r}")
        size = int(float(m.group(1)) * _UNITS[m.group(2).lower()])
    if size < 1:
        raise InputError(f"shard size must be positive, got {text!r}")
    return size


# ----------------------------------------------------------------------------- writing
#: the kind of output a data set is (its ``.asdflow-output`` marker, :func:`asdflow_gt.io.check_replaceable`)
DATASET_KIND = "data set"


def _dataset_layout(out: Path) -> list[str]:
    """What a data set written before the marker existed does not account for: anything but its
    manifest and shard files."""
    return sorted(p.name for p in out.iterdir() if p.name != MANIFEST and not SHARD_RE.match(p.name))


def check_dataset_out(out) -> Path:
    """``out`` as a Path, if it may receive a data set: new, empty, or a data set (replaced)."""
    return check_replaceable(out, DATASET_KIND, _dataset_layout, "output directory", "a data set")


@dataclass(frozen=True)
class ShardInfo:
    """One shard of a manifest: file name, sha256 (hex), size in bytes, keys in order, sample counts."""
    name: str
    sha256: str
    bytes: int
    keys: tuple
    forward: int
    backward: int

    def to_dict(self) -> dict:
        return {"name": self.name, "sha256": self.sha256, "bytes": self.bytes, "keys": list(self.keys),
                "count": len(self.keys), "forward": self.forward, "backward": self.backward}


class ShardWriter:
    """Write a data set: shards + manifest.json, from in-memory samples or raw members.

    Usage (this is what ``pack`` and split regeneration call)::

        with ShardWriter(out, shard_size="1GB", config=cfg, seed=seed) as w:
            for sample in samples:          # sorted by key; forward and backward of a key together
                w.add_sample(sample)
        w.manifest                          # the dict written to out/manifest.json

    Keys must come in increasing order (the same key may be added several times in a row, e.g.
    its forward and backward sample); that order and the fixed tar headers make the bytes a pure
    function of the samples, ``config`` and ``seed``. A new shard starts before a key whose
    members would take the current shard beyond ``shard_size`` bytes (a shard always holds at
    least one key). ``config`` (JSON-serialisable) and ``seed`` go into the manifest as given.
    If the block raises, temporary files are removed and no manifest is written.
    """

    def __init__(self, out, *, shard_size=DEFAULT_SHARD_SIZE, config: dict | None = None,
                 seed: int | None = None, compression: str = DEFAULT_COMPRESSION, layout: str = DEFAULT_LAYOUT):
        self.out = check_dataset_out(out)
        self.shard_size = parse_size(shard_size)
        self.config, self.seed, self.compression, self.layout = config, seed, compression, layout
        make_folder(self.out)
        remove_leftovers(self.out)                      # what a killed writer left (its temporary shard)
        (self.out / MANIFEST).unlink(missing_ok=True)   # the data set is incomplete until close()
        self.shards: list[ShardInfo] = []
        #: the distinct generators of the meta.json members added so far
        self.generators = Generators()
        self.manifest: dict | None = None
        self._key, self._members = None, {}
        self._tar: TarWriter | None = None
        self._keys: list = []
        self._forward = self._backward = 0

    # --- adding
    def add_sample(self, sample: Sample) -> None:
        """Add one in-memory sample (forward or backward)."""
        self.add(sample.key, encode_sample(sample, self.compression, self.layout))

    def add(self, key: str, members: dict[str, bytes]) -> None:
        """Add raw members ``{extension: bytes}`` (extensions of ``EXTENSIONS``) of ``key``."""
        check_key(key)
        bad = sorted(set(members) - set(EXTENSIONS))
        if bad:
            raise ValueError(f"{key}: unknown member extension(s) {bad}; expected some of {EXTENSIONS}")
        if key != self._key:
            if self._key is not None and key < self._key:
                raise ValueError(f"keys must be added in increasing order: {key!r} after {self._key!r}")
            self._write_key()
            self._key, self._members = key, {}
        dup = sorted(set(members) & set(self._members))
        if dup:
            raise ValueError(f"{key}: member(s) {dup} added twice")
        for ext in ("meta.json", "backward.meta.json"):
            if ext in members:
                self.generators.add_meta(members[ext])
        self._members.update(members)

    # --- shards
    def _write_key(self) -> None:
        """Write the members of the current key to the shard (a new shard first if they do not fit)."""
        if self._key is None or not self._members:
            return
        key, members = self._key, self._members
        need = member_bytes(key, members)
        if self._tar is not None and self._keys and tar_size(self._tar.offset + need) > self.shard_size:
            self._close_shard()
        if self._tar is None:
            self._open_shard()
        for ext in EXTENSIONS:
            if ext in members:
                self._tar.add(f"{key}.{ext}", members[ext])
        self._keys.append(key)
        self._forward += "flow.exr" in members or "meta.json" in members
        self._backward += "backward.flow.exr" in members or "backward.meta.json" in members
        self._key, self._members = key, {}

    def _open_shard(self) -> None:
        self._tar = TarWriter(self.out / SHARD_NAME.format(len(self.shards)))
        self._keys, self._forward, self._backward = [], 0, 0

    def _close_shard(self) -> None:
        name = self._tar.path.name
        sha, size = self._tar.commit()
        self.shards.append(ShardInfo(name, sha, size, tuple(self._keys), self._forward, self._backward))
        log.debug("wrote %s/%s: %d keys, %d bytes", self.out, name, len(self._keys), size)
        self._tar = None

    def close(self) -> dict:
        """Finish the last shard, write manifest.json, remove stale shards; returns the manifest."""
        if self.manifest is not None:
            return self.manifest
        self._write_key()
        if self._tar is not None:
            self._close_shard()
        shards = [s.to_dict() for s in self.shards]
        self.manifest = build_manifest(shards, shard_size=self.shard_size, config=self.config, seed=self.seed,
                                       generators=self.generators.sorted())
        write_json(self.out / MANIFEST, self.manifest)
        names = {s["name"] for s in shards}
        for p in self.out.iterdir():
            if SHARD_RE.match(p.name) and p.name not in names:
                p.unlink()
        return self.manifest

    def abort(self) -> None:
        """Drop the shard being written (temporary file) and write no manifest."""
        if self._tar is not None:
            self._tar.discard()
        self._tar = None
        self.manifest = {}

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


def write_shards(samples: Iterable[Sample], out, *, shard_size=DEFAULT_SHARD_SIZE, config: dict | None = None,
                 seed: int | None = None, compression: str = DEFAULT_COMPRESSION, layout: str = DEFAULT_LAYOUT) -> dict:
    """Write in-memory samples (sorted by key) as a data set; returns the manifest."""
    with ShardWriter(out, shard_size=shard_size, config=config, seed=seed, compression=compression,
                     layout=layout) as w:
        for s in samples:
            w.add_sample(s)
    return w.manifest


def pack(data, out, *, shard_size=DEFAULT_SHARD_SIZE, progress=None) -> dict:
    """Shards + manifest from a sample directory or another data set (raw bytes, re-sharded).

    Every sample is decoded as it is packed, so a broken one stops the run (nothing is written).
    The manifest's ``config`` records the pack options; ``seed`` is the generators' seed when all
    samples share one (else null); ``generators`` lists every distinct ``meta.json`` generator."""
    layout = layout_of(data)
    out = Path(out)
    if out.resolve() == layout.path.resolve():
        raise InputError("the output must differ from the input", out)
    keys = layout.keys() if layout.kind != "tar" else None       # a lone tar is not read twice
    if layout.kind == "samples" and not keys:
        raise InputError("no samples ({sequence}/{camera}/{frame}.flow.exr) to pack", layout.path)
    source = "sample directory" if layout.kind == "samples" else "shards"
    total = len(keys or ())
    with staged_replacement(out, "data set folder", kind=DATASET_KIND, layout=_dataset_layout,
                            whose="a data set") as stage:
        with ShardWriter(stage, shard_size=shard_size, config={"command": "pack", "source": source}) as w:
            for i, (where, key, members) in enumerate(layout.entries(keys=keys)):
                layout.decode(where, key, members)        # every sample is checked as packed
                w.add(key, members)
                if progress:
                    progress(i + 1, max(total, i + 1))
            seeds = {g.get("seed") for g in w.generators.sorted()}
            w.seed = seeds.pop() if len(seeds) == 1 else None
        return w.manifest


__all__ = ["DEFAULT_SHARD_SIZE", "ShardInfo", "ShardWriter", "pack", "parse_size", "write_shards"]
