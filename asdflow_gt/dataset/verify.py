"""``asdflow-gt verify DATA``: integrity of a shard data set or a sample directory.

For a shard data set: the manifest parses; every shard listed exists with the manifest's byte size
and sha256 (so one flipped byte anywhere in a shard is caught); its tar members are
``{key}.{ext}`` with known extensions, keys adjacent and equal to the manifest's list; no
unlisted ``shard-*.tar`` lies beside them. For every sample (any layout): it decodes, and the
invariants of ``asdflow-sample/1`` hold (:func:`check_sample`). Every problem names its shard
and key; the checks go on after a problem so that one run lists all of them.
"""
from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..sample import NUM_LEVELS, Sample
from .reader import decode_entry
from .shards import (EXTENSIONS, MANIFEST, SHARD_RE, check_key, directory_entry, directory_keys, is_dataset,
                     iter_tar_entries, read_manifest)

BINARY_FIELDS = ("valid", "noc", "mask", "visible")


@dataclass(frozen=True)
class Problem:
    where: str      # shard or directory, with ':key' when a sample is concerned
    message: str

    def line(self) -> str:
        return f"BAD {self.where}: {self.message}"


@dataclass
class VerifyReport:
    data: str
    layout: str                 # 'shards' or 'samples'
    shards: int = 0
    keys: int = 0
    samples: int = 0
    problems: list = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.problems

    def summary(self) -> str:
        what = f"{self.shards} shards, " if self.layout == "shards" else ""
        state = "OK" if self.ok else f"{len(self.problems)} problem(s)"
        return f"verify {self.data}: {what}{self.keys} keys, {self.samples} samples checked: {state} ({self.seconds:.2f} s)"


def _count(mask: np.ndarray) -> int:
    return int(np.count_nonzero(mask))


def check_sample(sample: Sample, key: str | None = None) -> list[str]:
    """Violations of the sample spec's invariants, as messages (empty = fine).

    Checked: the key and direction agree with meta; meta ``levels`` starts at 0, increases, stays
    below 8 and equals the levels of the channels and of the stratified objects; 0/1 masks; finite
    flow; u = v = 0 outside ``valid`` (every layer); ``noc`` within ``valid``; ``valid`` and
    ``visible`` within ``mask``; instance > 0 exactly on the mask; objects of one level do not
    overlap (each object's pixel count in its level equals its meta ``amodal_pixels``, and the
    level's mask is the disjoint union of its objects)."""
    out = []
    ch, meta = sample.channels, sample.meta
    meta_key = f"{meta.get('sequence')}/{meta.get('camera')}/{meta.get('frame')}"
    if key is not None and key != meta_key:
        out.append(f"meta says {meta_key!r}, stored under key {key!r}")
    if meta.get("direction", "forward") != sample.direction:
        out.append(f"meta direction {meta.get('direction')!r} but stored as {sample.direction} sample")
    levels = meta.get("levels")
    if not (isinstance(levels, list) and levels and levels[0] == 0 and all(isinstance(n, int) for n in levels)
            and levels == sorted(set(levels)) and levels[-1] < NUM_LEVELS):
        out.append(f"meta levels {levels!r} must be increasing integers 0..{NUM_LEVELS - 1} starting at 0")
        return out
    chan_levels = sorted({int(c.split(".")[0][1:]) for c in ch if c.startswith("M")})
    if chan_levels != levels:
        out.append(f"meta levels {levels} but the EXR has channels of levels {chan_levels}")
        return out
    objects = meta.get("objects", [])
    by_level: dict[int, list] = {}
    for o in objects:
        if o.get("level") is not None and "dropped_level" not in o:
            by_level.setdefault(int(o["level"]), []).append(o)
    obj_levels = [0] + sorted(by_level)
    if obj_levels != levels:
        out.append(f"meta levels {levels} but its objects are at levels {obj_levels}")
    for name, a in ch.items():
        if name.split(".")[1] in BINARY_FIELDS and a.size and a.max() > 1:
            out.append(f"{name} must be 0/1, has values up to {int(a.max())}")
        if name.endswith((".u", ".v")) and not np.isfinite(a).all():
            out.append(f"{name} has {_count(~np.isfinite(a))} non-finite values")
    for layer in ["full"] + [f"M{n}" for n in levels]:
        valid = ch[f"{layer}.valid"] > 0
        moving = ((ch[f"{layer}.u"] != 0) | (ch[f"{layer}.v"] != 0)) & ~valid
        if moving.any():
            out.append(f"{layer}: u, v nonzero at {_count(moving)} pixels outside valid")
        if layer == "full":
            n = _count((ch["full.noc"] > 0) & ~valid)
            if n:
                out.append(f"full.noc set at {n} pixels outside full.valid")
            continue
        mask = ch[f"{layer}.mask"] > 0
        n = _count(valid & ~mask)
        if n:
            out.append(f"{layer}.valid set at {n} pixels outside {layer}.mask")
        if layer == "M0":
            continue
        n = _count((ch[f"{layer}.visible"] > 0) & ~mask)
        if n:
            out.append(f"{layer}.visible set at {n} pixels outside {layer}.mask")
        inst = ch[f"{layer}.instance"]
        n = _count((inst > 0) != mask)
        if n:
            out.append(f"{layer}.instance is nonzero off the mask (or zero on it) at {n} pixels")
        n = _count((ch[f"{layer}.class"] > 0) & ~mask)
        if n:
            out.append(f"{layer}.class set at {n} pixels outside {layer}.mask")
        lvl = int(layer[1:])
        ids, counts = np.unique(inst[mask], return_counts=True)
        have = dict(zip(ids.tolist(), counts.tolist()))
        expected = {int(o["instance_id"]): int(o["amodal_pixels"]) for o in by_level.get(lvl, [])}
        stray = sorted(set(have) - set(expected))
        if stray:
            out.append(f"{layer} holds instance(s) {stray} that meta does not place at level {lvl}")
        short = {i: (have.get(i, 0), px) for i, px in expected.items() if have.get(i, 0) != px}
        if short:
            detail = ", ".join(f"{i}: {h} of {px}" for i, (h, px) in sorted(short.items()))
            out.append(f"objects of level {lvl} overlap or lost pixels (pixels in {layer} vs meta amodal_pixels: {detail})")
        total = sum(expected.values())
        if total != _count(mask) and not short:
            out.append(f"{layer}.mask has {_count(mask)} pixels, its objects {total}: objects overlap")
    return out


def _sha256(path: Path) -> tuple[str, int]:
    h, n = hashlib.sha256(), 0
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
            n += len(block)
    return h.hexdigest(), n


def _check_entry(report: VerifyReport, where: str, key: str, members: dict) -> None:
    label = f"{where}:{key}"
    try:
        check_key(key)
    except ValueError as exc:
        report.problems.append(Problem(label, str(exc)))
    unknown = sorted(set(members) - set(EXTENSIONS))
    if unknown:
        report.problems.append(Problem(label, f"unknown member extension(s) {unknown}"))
    try:
        samples = decode_entry(key, {k: v for k, v in members.items() if k in EXTENSIONS}, where=where)
    except InputError as exc:
        report.problems.append(Problem(label, f"cannot decode: {exc}"))
        return
    if not samples:
        report.problems.append(Problem(label, "no sample (no flow.exr / meta.json member)"))
    for s in samples:
        report.samples += 1
        for msg in check_sample(s, key):
            report.problems.append(Problem(label, f"{s.direction}: {msg}"))


def verify(data, *, progress=None) -> VerifyReport:
    """Check a shard data set or a sample directory; ``progress(done, total)`` after each key."""
    t0 = time.perf_counter()
    data = Path(data)
    if not data.exists():
        raise InputError("data set is missing", data)
    if data.is_dir() and not is_dataset(data):
        report = VerifyReport(str(data), "samples")
        keys = directory_keys(data)
        for i, key in enumerate(keys):
            report.keys += 1
            _check_entry(report, str(data), key, directory_entry(data, key))
            if progress:
                progress(i + 1, len(keys))
        report.seconds = time.perf_counter() - t0
        return report

    report = VerifyReport(str(data), "shards")
    if data.is_file():
        shards, manifest = [{"name": data.name}], None
        root = data.parent
    else:
        root = data
        try:
            manifest = read_manifest(data)
        except InputError as exc:
            report.problems.append(Problem(str(data / MANIFEST), str(exc)))
            report.seconds = time.perf_counter() - t0
            return report
        shards = manifest["shards"]
        listed = {s["name"] for s in shards}
        for p in sorted(data.rglob("shard-*.tar")):
            if SHARD_RE.match(p.name) and p.relative_to(data).as_posix() not in listed:
                report.problems.append(Problem(str(p), "shard not listed in manifest.json"))
        counts = manifest.get("counts", {})
        n_keys = sum(len(s.get("keys", [])) for s in shards)
        if counts.get("shards") != len(shards) or counts.get("keys") != n_keys:
            report.problems.append(Problem(str(data / MANIFEST),
                                           f"counts {counts} disagree with {len(shards)} shards / {n_keys} keys listed"))
    total = sum(len(s.get("keys", [])) for s in shards) if manifest else 0
    done = 0
    for s in shards:
        path = root / s["name"]
        report.shards += 1
        if not path.is_file():
            report.problems.append(Problem(str(path), "shard is missing"))
            continue
        if manifest is not None:
            sha, size = _sha256(path)
            if size != s.get("bytes"):
                report.problems.append(Problem(str(path), f"size {size} bytes, manifest says {s.get('bytes')}"))
            if sha != s.get("sha256"):
                report.problems.append(Problem(str(path), f"sha256 {sha} differs from the manifest's {s.get('sha256')}"))
        keys = []
        try:
            for key, members in iter_tar_entries(path):
                keys.append(key)
                report.keys += 1
                _check_entry(report, str(path), key, members)
                done += 1
                if progress:
                    progress(done, max(total, done))
        except InputError as exc:
            report.problems.append(Problem(str(path), f"tar unreadable after {len(keys)} keys: {exc}"))
            continue
        if manifest is not None and keys != list(s.get("keys", [])):
            missing = sorted(set(s.get("keys", [])) - set(keys))
            extra = sorted(set(keys) - set(s.get("keys", [])))
            report.problems.append(Problem(str(path), f"keys differ from the manifest (missing {missing[:5]}, "
                                                      f"unlisted {extra[:5]}, or out of order)"))
    report.seconds = time.perf_counter() - t0
    return report


def report_dict(report: VerifyReport) -> dict:
    """JSON-able form of a report (for ``--json``)."""
    return {"data": report.data, "layout": report.layout, "shards": report.shards, "keys": report.keys,
            "samples": report.samples, "ok": report.ok,
            "problems": [{"where": p.where, "message": p.message} for p in report.problems]}


__all__ = ["verify", "check_sample", "VerifyReport", "Problem", "report_dict"]
