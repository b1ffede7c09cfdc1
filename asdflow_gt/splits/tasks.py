"""One task of a split, run in a worker: render (or ray-cast), compute and shard one sequence.

A task receives only the split config (a plain dict), the sequence index and the output folder;
what it writes under ``out/sequences/{name}/`` is a pure function of (config, index). With
``tracks: N`` in the split file it also writes N point tracks of every camera
(:func:`asdflow_gt.points.point_tracks`, the sequence's seed, queries at the first frame) to
``tracks/{camera}.npz`` and lists them (``camera``, ``name``, ``sha256``, ``bytes``) under
``tracks`` in the sequence's manifest.
"""
from __future__ import annotations

import os
import resource
import shutil
import time
from pathlib import Path

from ..io import read_json, swap_folder, write_file
from ..io.jsonio import write_json
from ..pipeline import compute_samples, sample_pairs
from .config import SplitConfig, config_digest
from .seeding import sequence_name, sequence_seed

__all__ = ["build_sequence", "peak_rss_mb", "sequence_capture"]


def sequence_capture(cfg: SplitConfig, index: int):
    """The capture source of one sequence (in memory) and the renderer's seconds per pass."""
    seed, name = sequence_seed(cfg.seed, index), sequence_name(cfg, index)
    w, h = cfg.resolution
    if cfg.source == "analytic":
        from ..analytic import AnalyticCapture, random_street
        scene = random_street(seed, w, h, cfg.frames, sequence=name, **cfg.scene)
        cap = AnalyticCapture(scene, seed=seed)
        seconds = {}
    else:
        import dataclasses
        from ..render.gl.capture import render_capture
        from ..render.town import town_scene
        scene = town_scene(seed, n_frames=cfg.frames, width=w, height=h, rig=cfg.rig, **cfg.scene)
        scene = dataclasses.replace(scene, name=name).with_overrides(baseline=cfg.baseline, cameras=list(cfg.cameras))
        rendered = render_capture(scene)
        cap, seconds = rendered.capture, dict(rendered.seconds)
    cap.info.extra["config_hash"] = config_digest(cfg)
    cap.info.extra["seed"] = seed
    return cap, seconds


def peak_rss_mb() -> float:
    """Peak resident memory of this process in MB (VmHWM: ru_maxrss survives exec on Linux, so
    a process started from a large one would report its parent's peak)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def _shard_jobs(source, cfg: SplitConfig, name: str) -> list:
    """The sequence's sample jobs in shard key order, so that each sample is encoded as soon as it is
    computed (one sample's arrays in memory at a time, reused from one to the next)."""
    return sorted(sample_pairs(source, cfg.cameras, None, cfg.direction),
                  key=lambda j: (f"{name}/{j[2]}/{j[0]}", j[3] != "forward"))


def _write_shards(work: Path, cfg: SplitConfig, index: int, source, jobs: list, timings: dict) -> int:
    """Compute and shard ``jobs`` into ``work``, adding to ``timings``; returns the samples written."""
    from ..dataset.shards import ShardWriter
    options = cfg.flow_options()
    n_samples = 0
    with ShardWriter(work, shard_size=cfg.shard_size, config=cfg.to_dict(), seed=sequence_seed(cfg.seed, index),
                     compression=cfg.compression, layout=cfg.layout) as w:
        for s in compute_samples(source, jobs, options=options, timings=timings):
            t = time.perf_counter()
            w.add_sample(s)
            timings["encode"] += time.perf_counter() - t
            n_samples += 1
        t = time.perf_counter()
        w.close()
        timings["encode"] += time.perf_counter() - t
    return n_samples


def _write_tracks(work: Path, cfg: SplitConfig, index: int, source) -> None:
    """``cfg.tracks`` point tracks of every camera into ``work/tracks/{camera}.npz``, listed in the
    sequence's manifest (rewritten; the folder is swapped into place only afterwards)."""
    from ..dataset.manifest import MANIFEST, file_sha256
    from ..points import point_tracks, tracks_bytes
    listed = []
    for cam in cfg.cameras:
        tracks = point_tracks(source, cam, n=cfg.tracks, seed=sequence_seed(cfg.seed, index), query="first")
        name = f"tracks/{cam}.npz"
        write_file(work / name, tracks_bytes(tracks))
        sha, size = file_sha256(work / name)
        listed.append({"camera": cam, "name": name, "sha256": sha, "bytes": size})
    manifest = read_json(work / MANIFEST)
    manifest["tracks"] = listed
    write_json(work / MANIFEST, manifest)


def build_sequence(config: dict, index: int, out: str) -> dict:
    """One task (run in a worker): render, compute and shard sequence ``index`` of the split.

    Parameters
    ----------
    config : dict
        :meth:`SplitConfig.to_dict` of the split (plain data: it travels to the worker).
    index : int
        The sequence, 0 .. ``sequences - 1``.
    out : str
        The data set folder; the sequence is written to a partial folder and swapped into
        ``out/sequences/{name}/`` when complete.

    Returns
    -------
    dict
        Run facts: ``sequence``, ``index``, ``samples``, ``bytes``, ``seconds`` per stage (render, flow,
        encode), ``seconds_total``, ``render_passes``, ``peak_rss_mb``, ``pid``.
    """
    cfg = SplitConfig(**config)
    name = sequence_name(cfg, index)
    final = Path(out) / "sequences" / name
    work = Path(out) / "sequences" / f".{name}.partial{os.getpid()}"
    shutil.rmtree(work, ignore_errors=True)
    t0 = time.perf_counter()
    source, render_seconds = sequence_capture(cfg, index)
    jobs = _shard_jobs(source, cfg, name)
    timings = {"render": time.perf_counter() - t0, "flow": 0.0, "encode": 0.0}
    n_samples = _write_shards(work, cfg, index, source, jobs, timings)
    if cfg.tracks:
        t = time.perf_counter()
        _write_tracks(work, cfg, index, source)
        timings["tracks"] = time.perf_counter() - t
    swap_folder(work, final)
    manifest = read_json(final / "manifest.json")
    return {"sequence": name, "index": index, "samples": n_samples,
            "bytes": manifest["counts"]["bytes"], "seconds": {k: round(v, 3) for k, v in timings.items()},
            "seconds_total": round(time.perf_counter() - t0, 3),
            "render_passes": {k: round(v, 3) for k, v in render_seconds.items()},
            "peak_rss_mb": peak_rss_mb(),
            "pid": os.getpid()}
