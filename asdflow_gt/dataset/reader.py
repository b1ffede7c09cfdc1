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

import logging
from pathlib import Path
from typing import Iterator

from ..errors import VERIFY, InputError
from ..sample import EXTENSIONS, Sample, decode_entry, member_path, read_member
from ..schema import DEPTH_FIELDS, directions_of
from .layout import directory_entry, layout_of
from .manifest import check_shard_keys, check_shard_size
from .tarfiles import iter_tar_members

log = logging.getLogger(__name__)


def iter_samples(data, direction: str = "forward") -> Iterator[Sample]:
    """Samples of ``data`` in key order.

    Parameters
    ----------
    data : path
        A sample directory, a shard data set or split (a folder with ``manifest.json``) or one
        shard ``.tar`` (see :mod:`asdflow_gt.dataset.layout`).
    direction : str
        'forward' (default), 'backward' or 'both' (forward then backward per key).

    Yields
    ------
    Sample
        Channels (H, W): flow float32 pixels, masks and ids uint32; ``rgb`` (H, W, 3) uint8 or None.
    """
    dirs = directions_of(direction)
    layout = layout_of(data)
    n = 0
    for s in layout.samples(dirs):
        n += 1
        yield s
    if n == 0 and len(dirs) == 1:
        other = "backward" if dirs[0] == "forward" else "forward"
        have = layout.count((other,))
        if have:      # a command that stops on "no samples" says this itself (no_samples_error)
            log.warning("%s: no %s samples; it holds %d %s sample(s) (direction=%r reads them)",
                        layout.path, dirs[0], have, other, other, extra={NO_SAMPLES_HINT: True})


#: the attribute of :func:`iter_samples`' "no samples of this direction" warning record
NO_SAMPLES_HINT = "asdflow_no_samples_hint"


def no_samples_error(data, direction: str, problem: str, *, param: str | None = "direction",
                     reads: str = "") -> InputError:
    """The :class:`InputError` (naming ``data``) of a command that found no ``direction`` samples:
    ``problem``, and where ``data`` holds samples of the other direction, :func:`other_direction_error`."""
    other = OTHER_DIRECTION.get(direction)
    n_other = 0
    if other is not None:
        try:
            n_other = count_samples(data, other)
        except (InputError, OSError):
            n_other = 0
    return other_direction_error(problem, data, direction, n_other, param=param, reads=reads)


#: the other direction of each
OTHER_DIRECTION = {"forward": "backward", "backward": "forward"}


def other_direction_error(problem: str, path, direction: str, n_other: int, *, what: str = "sample(s)",
                          param: str | None = "direction", reads: str = "") -> InputError:
    """The one message for "nothing of ``direction`` here" (``problem``, naming ``path``): where
    there are ``n_other`` of the other direction (``what``: "sample(s)", "prediction(s) of these
    frame pairs"), it says how many, with a suggestion of ``param`` (the caller's direction
    parameter) = the other direction, or, for a caller without one (``param=None``), ``reads``
    (what it reads instead: "export reads forward samples only")."""
    from ..errors import Suggestion
    if not n_other:
        return InputError(problem, path)
    other = OTHER_DIRECTION[direction]
    text = f"{problem}; it holds {n_other} {other} {what}"
    if param is None:
        return InputError(f"{text}{'; ' + reads if reads else ''}", path)
    return InputError(text, path, suggestion=Suggestion(param, other, "reads them"))


def count_samples(data, direction: str = "forward") -> int:
    """Number of samples :func:`iter_samples` will yield (from the manifest or the file names)."""
    return layout_of(data).count(directions_of(direction))


def to_record(sample: Sample) -> dict:
    """A sample as plain numpy data::

        {"key", "sequence", "camera", "frame", "direction", "meta",
         "full":   {"flow" (H, W, 2) float32 px, "valid", "noc" (H, W) bool, "instance" (H, W) uint32,
                    "depth", "depth1" (H, W) float32 m},
         "layers": {0: {"flow", "mask", "valid", "depth", "depth1"}, n: {"flow", "mask", "valid",
                        "visible" bool, "instance", "class" uint32, "depth", "depth1"}, ...},
                                                              # levels present, M0 first
         "rgb": (H, W, 3) uint8 or None, "rgb1": ... or None}

    Invalid flow is 0 (as stored). ``depth`` (z at t, camera t) and ``depth1`` (z of the moved
    point, camera t+1) are 0 where the layer has no surface / no valid flow; a sample written
    before the format had them has neither key."""
    ch = sample.channels
    full = {"flow": sample.flow("full"), "valid": ch["full.valid"] > 0, "noc": ch["full.noc"] > 0,
            "instance": ch["full.instance"]}
    for f in DEPTH_FIELDS:
        if f"full.{f}" in ch:
            full[f] = ch[f"full.{f}"]
    layers = {}
    for n in sample.levels:
        lay = sample.layer(f"M{n}")
        rec = {"flow": sample.flow(f"M{n}")}
        for f, a in lay.items():
            if f in ("mask", "valid", "visible"):
                rec[f] = a > 0
            elif f in ("instance", "class") + DEPTH_FIELDS:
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
        self.layout = layout_of(data)
        self.data = self.layout.path
        self._index: dict[str, tuple[Path, dict]] = {}
        if self.layout.kind == "samples":
            self.keys = self.layout.keys()
        else:
            for p, entry in self.layout.shard_entries():
                if not p.is_file():
                    raise InputError("shard listed in manifest.json is missing", p)
                check_shard_size(p, entry)
                check_shard_keys(p, entry, self._index_shard(p))
            self.keys = sorted(self._index)
        self._keyset = set(self.keys)

    def _index_shard(self, p: Path) -> list[str]:
        """Index the members of shard ``p``; returns its keys in file order."""
        keys = []
        for key, ext, offset, size in iter_tar_members(p):
            if key not in self._index:
                keys.append(key)
            where, offs = self._index.setdefault(key, (p, {}))
            if where != p or ext in offs:
                raise InputError(f"key {key!r} is stored twice ({where} and {p})", self.data, step=VERIFY)
            offs[ext] = (offset, size)
        return keys

    def __len__(self) -> int:
        return len(self.keys)

    def __contains__(self, key) -> bool:
        return key in self._keyset

    def members(self, key: str) -> tuple[str, dict]:
        """``(where, {extension: bytes})`` of one key."""
        if key not in self._keyset:
            raise InputError(f"no key {key!r} in the data set", self.data)
        if self.layout.kind == "samples":
            return str(self.data), directory_entry(self.data, key)
        path, offs = self._index[key]
        out = {}
        with open(path, "rb") as f:
            for ext in EXTENSIONS:
                if ext in offs:
                    f.seek(offs[ext][0])
                    out[ext] = f.read(offs[ext][1])
        return str(path), out

    def extensions(self, key: str) -> frozenset:
        """The member extensions that ``key`` has (none for an unknown key), without reading them."""
        if self.layout.kind == "samples":
            if key not in self._keyset:
                return frozenset()
            return frozenset(ext for ext in EXTENSIONS if member_path(self.data, key, ext).is_file())
        entry = self._index.get(key)
        return frozenset(entry[1]) if entry else frozenset()

    def member(self, key: str, ext: str) -> tuple[str, bytes]:
        """``(where, bytes)`` of one member of ``key``."""
        if ext not in self.extensions(key):
            raise InputError(f"key {key!r} has no member {ext}", self.data)
        if self.layout.kind == "samples":
            return str(self.data), read_member(member_path(self.data, key, ext), ext)
        path, offs = self._index[key]
        with open(path, "rb") as f:
            f.seek(offs[ext][0])
            return str(path), f.read(offs[ext][1])

    def get(self, key: str, direction: str = "both") -> list[Sample]:
        where, members = self.members(key)
        return self.layout.decode(where, key, members, directions_of(direction))

    def __getitem__(self, i: int) -> list[Sample]:
        return self.get(self.keys[i])


__all__ = ["OTHER_DIRECTION", "DataSet", "NO_SAMPLES_HINT", "count_samples", "decode_entry", "iter_records",
           "iter_samples", "no_samples_error", "other_direction_error", "to_record"]
