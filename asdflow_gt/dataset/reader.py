"""Iterate samples of a data set, whatever its layout.

``iter_samples(DATA)`` accepts

* a sample directory (as ``from-capture`` / ``render-sequence`` write it),
* a shard data set (a directory with ``manifest.json``, see :mod:`asdflow_gt.dataset.shards`),
* a single shard ``.tar``,

and yields :class:`asdflow_gt.sample.Sample` records in key order. ``iter_records`` yields the
same as plain dicts of numpy arrays (layers by level, meta); ``decode_entry`` turns one
WebDataset-style dict ``{extension: bytes}`` into samples (for ``webdataset.WebDataset(...).map``).
"""
from __future__ import annotations

import io
import json
import tarfile
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from ..errors import InputError
from ..io.exr import read_channels
from ..sample import Sample, find_samples, read_sample
from ..schema import DIRECTIONS, SAMPLE_FORMAT, directions_of
from .shards import (EXTENSIONS, MANIFEST, directory_entry, directory_keys, is_dataset, iter_entries,
                     read_manifest, split_member)

def _png(raw: bytes, where: str) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError("cannot decode PNG", where)
    return img[..., ::-1].copy()


def decode_entry(key: str, members: dict, *, where: str = "", directions=DIRECTIONS) -> list[Sample]:
    """The samples (forward, then backward) held by one key's members ``{extension: bytes}``.

    ``where`` (a shard or directory) prefixes error messages, which also name the key and member.
    Raises :class:`InputError` for a missing, undecodable or inconsistent member."""
    out = []
    name = f"{where}:{key}" if where else key
    for direction in directions:
        pre = "backward." if direction == "backward" else ""
        if f"{pre}flow.exr" not in members and f"{pre}meta.json" not in members:
            continue
        for ext in (f"{pre}flow.exr", f"{pre}meta.json"):
            if ext not in members:
                raise InputError(f"member {key}.{ext} is missing", where or None)
        try:
            meta = json.loads(members[f"{pre}meta.json"])
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"{key}.{pre}meta.json is not valid JSON ({exc})", where or None) from None
        channels, _, _ = read_channels(f"{name}.{pre}flow.exr", full_frame=True,
                                       stream=io.BytesIO(members[f"{pre}flow.exr"]))
        rgb = rgb1 = None
        if direction == "forward":
            if "rgb.png" in members:
                rgb = _png(members["rgb.png"], f"{name}.rgb.png")
            if "rgb1.png" in members:
                rgb1 = _png(members["rgb1.png"], f"{name}.rgb1.png")
        try:
            s = Sample(sequence=meta["sequence"], camera=meta["camera"], frame=meta["frame"],
                       channels=channels, meta=meta, direction=direction, rgb=rgb, rgb1=rgb1)
        except (KeyError, ValueError, TypeError) as exc:
            raise InputError(f"{key}: not a valid {SAMPLE_FORMAT} {direction} sample ({exc})", where or None) from None
        out.append(s)
    return out


def _directions(direction: str) -> tuple:
    return directions_of(direction)


def iter_samples(data, direction: str = "forward") -> Iterator[Sample]:
    """Samples of ``data`` (sample directory, shard data set or one ``.tar``) in key order.

    ``direction``: 'forward' (default), 'backward' or 'both' (forward then backward per key)."""
    data = Path(data)
    dirs = _directions(direction)
    if not data.exists():
        raise InputError("data set is missing", data)
    if data.is_dir() and not is_dataset(data):
        if dirs == ("forward",) or dirs == ("backward",):
            for p in find_samples(data, dirs[0]):
                yield read_sample(p, dirs[0])
            return
    for where, key, members in iter_entries(data):
        yield from decode_entry(key, members, where=where, directions=dirs)


def count_samples(data, direction: str = "forward") -> int:
    """Number of samples :func:`iter_samples` will yield (from the manifest or the file names)."""
    data = Path(data)
    dirs = _directions(direction)
    if data.is_dir() and is_dataset(data):
        c = read_manifest(data)["counts"]
        return sum(int(c.get(d, 0)) for d in dirs)
    if data.is_dir():
        return sum(len(find_samples(data, d)) for d in dirs)
    pre = {"forward": "", "backward": "backward."}
    return sum(sum(f"{pre[d]}flow.exr" in m or f"{pre[d]}meta.json" in m for d in dirs)
               for _, _, m in iter_entries(data))


def to_record(sample: Sample) -> dict:
    """A sample as plain numpy data::

        {"key", "sequence", "camera", "frame", "direction", "meta",
         "full":   {"flow" (H, W, 2) float32 px, "valid", "noc" (H, W) bool, "instance" (H, W) uint32},
         "layers": {0: {"flow", "mask", "valid"}, n: {"flow", "mask", "valid", "visible" bool,
                        "instance", "class" uint32}, ...},   # levels present, M0 first
         "rgb": (H, W, 3) uint8 or None, "rgb1": ... or None}

    Invalid flow is 0 (as stored)."""
    ch = sample.channels
    full = {"flow": sample.flow("full"), "valid": ch["full.valid"] > 0, "noc": ch["full.noc"] > 0,
            "instance": ch["full.instance"]}
    layers = {}
    for n in sample.levels:
        lay = sample.layer(f"M{n}")
        rec = {"flow": sample.flow(f"M{n}")}
        for f, a in lay.items():
            if f in ("mask", "valid", "visible"):
                rec[f] = a > 0
            elif f in ("instance", "class"):
                rec[f] = a
        layers[n] = rec
    return {"key": sample.key, "sequence": sample.sequence, "camera": sample.camera, "frame": sample.frame,
            "direction": sample.direction, "meta": sample.meta, "full": full, "layers": layers,
            "rgb": sample.rgb, "rgb1": sample.rgb1}


def iter_records(data, direction: str = "forward") -> Iterator[dict]:
    """:func:`to_record` of every sample of :func:`iter_samples`."""
    for s in iter_samples(data, direction):
        yield to_record(s)


class DataSet:
    """Random access to the keys of a shard data set, a single ``.tar`` or a sample directory.

    ``len(ds)``, ``ds.keys``, ``ds[i]`` / ``ds.get(key)`` -> list of samples of that key (forward,
    then backward), so it can back a map-style ``torch.utils.data.Dataset``. Shards are indexed
    once (member offsets) and read with ``seek``; no file stays open between calls."""

    def __init__(self, data):
        self.data = Path(data)
        if not self.data.exists():
            raise InputError("data set is missing", self.data)
        self._index: dict[str, tuple[Path, dict]] = {}
        if self.data.is_file() or is_dataset(self.data):
            shards = [self.data] if self.data.is_file() else \
                [self.data / s["name"] for s in read_manifest(self.data)["shards"]]
            for p in shards:
                if not p.is_file():
                    raise InputError("shard listed in manifest.json is missing", p)
                try:
                    with tarfile.open(p, "r:") as tf:
                        for info in tf:
                            key, ext = split_member(info.name)
                            where, offs = self._index.setdefault(key, (p, {}))
                            if where != p or ext in offs:
                                raise InputError(f"key {key!r} is stored twice ({where} and {p}); "
                                                 f"run asdflow-gt verify", self.data)
                            offs[ext] = (info.offset_data, info.size)
                except (tarfile.TarError, ValueError, OSError) as exc:
                    raise InputError(f"cannot index tar ({exc})", p) from None
            self.keys = sorted(self._index)
        else:
            self.keys = directory_keys(self.data)
        self._keyset = set(self.keys)

    def __len__(self) -> int:
        return len(self.keys)

    def members(self, key: str) -> tuple[str, dict]:
        """``(where, {extension: bytes})`` of one key."""
        if self._index:
            if key not in self._index:
                raise InputError(f"no key {key!r} in the data set", self.data)
            path, offs = self._index[key]
            out = {}
            with open(path, "rb") as f:
                for ext in EXTENSIONS:
                    if ext in offs:
                        f.seek(offs[ext][0])
                        out[ext] = f.read(offs[ext][1])
            return str(path), out
        if key not in self._keyset:
            raise InputError(f"no key {key!r} in the data set", self.data)
        return str(self.data), directory_entry(self.data, key)

    def get(self, key: str, direction: str = "both") -> list[Sample]:
        where, members = self.members(key)
        return decode_entry(key, members, where=where, directions=_directions(direction))

    def __getitem__(self, i: int) -> list[Sample]:
        return self.get(self.keys[i])


__all__ = ["iter_samples", "count_samples", "iter_records", "to_record", "decode_entry", "DataSet", "MANIFEST"]
