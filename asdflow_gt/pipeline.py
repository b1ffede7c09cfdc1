"""From a capture source to samples on disk: pairs of frames x cameras, with progress and a summary."""
from __future__ import annotations

import dataclasses
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from .capture.records import CaptureSource
from .errors import InputError
from .flow import FlowOptions, SampleBuffers, compute_sample
from .io import staged_output
from .schema import directions_of
from .sample import DEFAULT_COMPRESSION, DEFAULT_LAYOUT, write_sample


def parse_frames(spec: str | None, n_frames: int) -> range:
    """``'A:B'`` (python slice over frame indices, either end optional) -> range of indices."""
    if spec in (None, "", ":"):
        return range(n_frames)
    try:
        a, b = spec.split(":")
        return range(*slice(int(a) if a else None, int(b) if b else None).indices(n_frames))
    except ValueError:
        raise InputError(f"must look like A:B (a slice of frame indices), got {spec!r}", param="frames") from None


@dataclass
class Summary:
    samples: int = 0
    objects_per_level: Counter = field(default_factory=Counter)
    dropped: int = 0
    broken_edges: int = 0
    seconds: float = 0.0
    paths: list = field(default_factory=list)

    def line(self) -> str:
        lv = " ".join(f"M{k}:{v}" for k, v in sorted(self.objects_per_level.items())) or "none"
        return (f"{self.samples} samples; objects per level {lv}; {self.dropped} dropped; "
                f"{self.broken_edges} cycle edges broken; {self.seconds:.2f} s")


def sample_pairs(source: CaptureSource, cameras=None, frames: str | None = None, direction: str = "forward"):
    """The (frame0, frame1, camera, direction) jobs of a capture, in a fixed order."""
    info = source.info
    cams = list(info.cameras) if not cameras else list(cameras)
    for c in cams:
        if c not in info.cameras:
            raise InputError(f"names unknown camera {c!r}; the capture has {', '.join(info.cameras)}", param="cameras")
    idx = list(parse_frames(frames, len(info.frames)))
    if len(idx) < 2:
        raise InputError(f"{frames!r} selects {len(idx)} of the capture's {len(info.frames)} frames; a sample "
                         f"needs a pair", param="frames")
    dirs = directions_of(direction)
    jobs = []
    for cam in cams:
        for i, j in zip(idx[:-1], idx[1:]):
            f0, f1 = info.frames[i], info.frames[j]
            for d in dirs:
                jobs.append((f0, f1, cam, d) if d == "forward" else (f1, f0, cam, d))
    return jobs


def compute_samples(source: CaptureSource, jobs, *, options: FlowOptions = FlowOptions(),
                    timings: dict | None = None):
    """Yield the sample of every job ``(frame0, frame1, camera, direction)`` (see
    :func:`sample_pairs`) in order. Camera frames are read once each (a small cache covers
    consecutive pairs); the last forward pair of each camera carries frame t+1's RGB (``rgb1``).
    ``timings``, when given, accumulates seconds under 'render' (reading or rendering camera
    frames) and 'flow' (computing samples).

    The samples share one :class:`~asdflow_gt.flow.SampleBuffers`: a sample's arrays are valid
    until the next sample is requested, so write (or copy) each one before asking for the next."""
    last = {}
    for _f0, f1, cam, d in jobs:
        if d == "forward":
            last[cam] = max(last.get(cam, f1), f1, key=source.info.frames.index)
    cache: dict = {}
    timings = {} if timings is None else timings
    buffers = SampleBuffers()

    def camera_frame(frame, cam):
        key = (frame, cam)
        if key not in cache:
            if len(cache) > 4:
                cache.pop(next(iter(cache)))
            cache[key] = source.camera_frame(frame, cam)
        return cache[key]

    for f0, f1, cam, d in jobs:
        t = time.perf_counter()
        cf0, cf1 = camera_frame(f0, cam), camera_frame(f1, cam)
        t1 = time.perf_counter()
        sample = compute_sample(source, f0, f1, cam, options=options, direction=d, cf0=cf0, cf1=cf1,
                                buffers=buffers)
        if d == "forward" and f1 == last.get(cam) and cf1.rgb is not None:
            sample = dataclasses.replace(sample, rgb1=cf1.rgb)
        timings["render"] = timings.get("render", 0.0) + t1 - t
        timings["flow"] = timings.get("flow", 0.0) + time.perf_counter() - t1
        yield sample


def run_capture(source: CaptureSource, out, *, cameras=None, frames: str | None = None,
                options: FlowOptions = FlowOptions(), direction: str = "forward",
                progress=None, compression: str = DEFAULT_COMPRESSION, layout: str = DEFAULT_LAYOUT) -> Summary:
    """Compute and write every sample of ``source`` under ``out``; ``progress(n_done, n_total)``
    after each.

    The samples are staged (:func:`asdflow_gt.io.staged_output`) and moved into ``out`` only when
    every one succeeded: a capture that fails at its last frame leaves ``out`` as it was. Samples
    already in ``out`` (other captures', or an earlier run's) stay, except those this run replaces."""
    t_start = time.perf_counter()
    jobs = sample_pairs(source, cameras, frames, direction)
    summary = Summary()
    out = Path(out)
    with staged_output(out, "sample folder") as stage:
        for k, sample in enumerate(compute_samples(source, jobs, options=options)):
            flow_path = write_sample(sample, stage, compression, layout)["flow"]
            summary.paths.append(out / flow_path.relative_to(stage))
            _count(summary, sample)
            if progress:
                progress(k + 1, len(jobs))
    summary.seconds = time.perf_counter() - t_start
    return summary


def _count(summary: Summary, sample) -> None:
    summary.samples += 1
    for o in sample.meta["objects"]:
        if o["level"] is not None:
            summary.objects_per_level[o["level"]] += 1
    summary.dropped += len(sample.meta["dropped_objects"])
    summary.broken_edges += len(sample.meta["broken_cycle_edges"])


__all__ = ["Summary", "compute_samples", "parse_frames", "run_capture", "sample_pairs"]
