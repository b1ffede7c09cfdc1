"""Split regeneration: a split file -> independent sequence tasks (joblib; dask.distributed on a
cluster) -> one shard data set, resumable and byte-identical however it is run.

Layout of ``DATA`` (a data set that every reading command accepts)::

    manifest.json                       written last, lists every shard (path, sha256, bytes, keys)
    sequences/{name}/shard-000000.tar   the shards of one sequence
    sequences/{name}/manifest.json      that sequence's own manifest = its "done" record
    run/                                run facts (timings, memory, hosts): not part of the data set

A task gets only the split config (a plain dict) and the sequence index; the sequence's seed is
``SeedSequence([split seed, index])``, so any sequence can be regenerated alone. A sequence is
done when its own manifest exists (written last, atomically, by the shard writer); a rerun skips
done sequences whose shards still match their sha256, removes what a killed run left behind, and
rebuilds the rest. The data set holds no timestamps or host names, so ``--jobs 1``, ``--jobs 2``
and a dask cluster give identical bytes.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import resource
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .errors import InputError
from .flow import FlowOptions, compute_sample
from .pipeline import sample_pairs

log = logging.getLogger(__name__)

SPLIT_FORMAT = "asdflow-split/1"
SOURCES = ("town", "analytic")


@dataclass(frozen=True)
class SplitConfig:
    """A split: ``sequences`` sequences of ``frames`` frames from ``source`` (see the README)."""
    name: str
    seed: int
    sequences: int
    frames: int = 4
    cameras: tuple = ("front", "back")
    resolution: tuple = (480, 270)
    source: str = "town"
    direction: str = "forward"
    shard_size: str = "1GB"
    compression: str = "zip"
    flow: dict = field(default_factory=dict)
    scene: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.name or "/" in self.name:
            raise ValueError(f"name must be a non-empty word, got {self.name!r}")
        if self.sequences < 1 or self.frames < 2:
            raise ValueError("sequences must be >= 1 and frames >= 2")
        if self.source not in SOURCES:
            raise ValueError(f"source must be one of {SOURCES}, got {self.source!r}")
        if self.direction not in ("forward", "backward", "both"):
            raise ValueError(f"direction must be forward, backward or both, got {self.direction!r}")
        object.__setattr__(self, "cameras", tuple(self.cameras))
        object.__setattr__(self, "resolution", tuple(int(x) for x in self.resolution))
        FlowOptions(**self.flow)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["cameras"], d["resolution"] = list(self.cameras), list(self.resolution)
        return d


def load_split(path) -> SplitConfig:
    """Read a split YAML file; errors name the file and the key."""
    path = Path(path)
    if not path.is_file():
        raise InputError("split file is missing", path)
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise InputError(f"not valid YAML ({exc})", path) from None
    if not isinstance(raw, dict):
        raise InputError("expected a mapping of split settings", path)
    if raw.get("format", SPLIT_FORMAT) != SPLIT_FORMAT:
        raise InputError(f"key 'format': expected {SPLIT_FORMAT!r}, got {raw.get('format')!r}", path)
    raw.pop("format", None)
    known = set(SplitConfig.__dataclass_fields__)
    unknown = sorted(set(raw) - known)
    if unknown:
        raise InputError(f"unknown key(s) {unknown}; known keys are {sorted(known)}", path)
    if isinstance(raw.get("resolution"), str):
        try:
            raw["resolution"] = tuple(int(x) for x in raw["resolution"].lower().split("x"))
        except ValueError:
            raise InputError(f"key 'resolution': expected WxH, got {raw['resolution']!r}", path) from None
    try:
        return SplitConfig(**raw)
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), path) from None


def sequence_seed(split_seed: int, index: int) -> int:
    """The seed of sequence ``index``: a pure function of (split seed, index)."""
    return int(np.random.SeedSequence([int(split_seed), int(index)]).generate_state(1, np.uint32)[0])


def sequence_name(cfg: SplitConfig, index: int) -> str:
    return f"{cfg.name}_{index:04d}"


def config_digest(cfg: SplitConfig) -> str:
    return hashlib.sha256(json.dumps(cfg.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


def sequence_capture(cfg: SplitConfig, index: int):
    """The capture source of one sequence (in memory)."""
    seed, name = sequence_seed(cfg.seed, index), sequence_name(cfg, index)
    w, h = cfg.resolution
    if cfg.source == "analytic":
        from .analytic import AnalyticCapture, random_street
        scene = random_street(seed, w, h, cfg.frames, sequence=name, **cfg.scene)
        cap = AnalyticCapture(scene, seed=seed)
    else:
        from .render.sequence import render_split_sequence
        cap = render_split_sequence(seed=seed, sequence=name, frames=cfg.frames, cameras=cfg.cameras,
                                    resolution=(w, h), **cfg.scene)
    cap.info.extra["config_hash"] = config_digest(cfg)
    cap.info.extra["seed"] = seed
    return cap


def build_sequence(config: dict, index: int, out: str) -> dict:
    """One task (run in a worker): render, compute and shard sequence ``index`` of the split.

    Returns run facts (seconds per stage, samples, bytes, peak memory); the data set files are
    written under ``out/sequences/{name}/`` and are a pure function of (config, index).
    """
    from .dataset.shards import ShardWriter
    cfg = SplitConfig(**config)
    name = sequence_name(cfg, index)
    final = Path(out) / "sequences" / name
    work = Path(out) / "sequences" / f".{name}.partial{os.getpid()}"
    shutil.rmtree(work, ignore_errors=True)
    t0 = time.perf_counter()
    source = sequence_capture(cfg, index)
    options = FlowOptions(**cfg.flow)
    jobs = sorted(sample_pairs(source, cfg.cameras, None, cfg.direction),
                  key=lambda j: (j[2], j[0] if j[3] == "forward" else j[0], j[3]))
    timings = {"render": 0.0, "flow": 0.0, "encode": 0.0}
    samples = []
    for f0, f1, cam, d in jobs:
        t = time.perf_counter()
        cf0, cf1 = source.camera_frame(f0, cam), source.camera_frame(f1, cam)
        timings["render"] += time.perf_counter() - t
        t = time.perf_counter()
        samples.append(compute_sample(source, f0, f1, cam, options=options, direction=d, cf0=cf0, cf1=cf1))
        timings["flow"] += time.perf_counter() - t
    samples.sort(key=lambda s: (s.key, s.direction != "forward"))
    t = time.perf_counter()
    with ShardWriter(work, shard_size=cfg.shard_size, config=cfg.to_dict(), seed=sequence_seed(cfg.seed, index),
                     compression=cfg.compression) as w:
        for s in samples:
            w.add_sample(s)
    timings["encode"] += time.perf_counter() - t
    shutil.rmtree(final, ignore_errors=True)
    work.rename(final)
    manifest = json.loads((final / "manifest.json").read_text())
    return {"sequence": name, "index": index, "samples": len(samples),
            "bytes": manifest["counts"]["bytes"], "seconds": {k: round(v, 3) for k, v in timings.items()},
            "seconds_total": round(time.perf_counter() - t0, 3),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "pid": os.getpid()}
