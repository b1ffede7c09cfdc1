"""Split regeneration: a split file -> independent sequence tasks (local processes; dask.distributed
through joblib on a cluster) -> one shard data set, resumable and byte-identical however it is run.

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

import contextlib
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
from .flow import FlowOptions
from .io.jsonio import read_json, write_json
from .pipeline import compute_samples, sample_pairs
from .io import short_hash, swap_folder
from .schema import check_direction

log = logging.getLogger(__name__)

SPLIT_FORMAT = "asdflow-split/1"
SOURCES = ("town", "analytic")
#: environment of parallel workers (one core each): EXR compression on one thread, and Mesa's
#: llvmpipe rasterising in the calling thread (LP_NUM_THREADS=0) instead of a thread per core
WORKER_THREAD_ENV = {"ASDFLOW_EXR_THREADS": "1", "LP_NUM_THREADS": "0"}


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
        check_direction(self.direction, both=True)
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
    return short_hash(cfg.to_dict())


def sequence_capture(cfg: SplitConfig, index: int):
    """The capture source of one sequence (in memory) and the renderer's seconds per pass."""
    seed, name = sequence_seed(cfg.seed, index), sequence_name(cfg, index)
    w, h = cfg.resolution
    if cfg.source == "analytic":
        from .analytic import AnalyticCapture, random_street
        scene = random_street(seed, w, h, cfg.frames, sequence=name, **cfg.scene)
        cap = AnalyticCapture(scene, seed=seed)
        seconds = {}
    else:
        import dataclasses
        from .render.capture import render_capture
        from .render.town import town_scene
        scene = town_scene(seed, n_frames=cfg.frames, width=w, height=h, **cfg.scene)
        scene = dataclasses.replace(scene, name=name).with_overrides(cameras=list(cfg.cameras))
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
    source, render_seconds = sequence_capture(cfg, index)
    options = FlowOptions(**cfg.flow)
    # in shard key order, so that each sample is encoded as soon as it is computed (one sample's
    # arrays in memory at a time, reused from one to the next)
    jobs = sorted(sample_pairs(source, cfg.cameras, None, cfg.direction),
                  key=lambda j: (f"{name}/{j[2]}/{j[0]}", j[3] != "forward"))
    timings = {"render": time.perf_counter() - t0, "flow": 0.0, "encode": 0.0}
    n_samples = 0
    with ShardWriter(work, shard_size=cfg.shard_size, config=cfg.to_dict(), seed=sequence_seed(cfg.seed, index),
                     compression=cfg.compression) as w:
        for s in compute_samples(source, jobs, options=options, timings=timings):
            t = time.perf_counter()
            w.add_sample(s)
            timings["encode"] += time.perf_counter() - t
            n_samples += 1
        t = time.perf_counter()
        w.close()
        timings["encode"] += time.perf_counter() - t
    swap_folder(work, final)
    manifest = read_json(final / "manifest.json")
    return {"sequence": name, "index": index, "samples": n_samples,
            "bytes": manifest["counts"]["bytes"], "seconds": {k: round(v, 3) for k, v in timings.items()},
            "seconds_total": round(time.perf_counter() - t0, 3),
            "render_passes": {k: round(v, 3) for k, v in render_seconds.items()},
            "peak_rss_mb": peak_rss_mb(),
            "pid": os.getpid()}


def _sequence_done(out: Path, name: str) -> bool:
    """A sequence is done when its manifest exists and every shard it lists matches its sha256."""
    d = out / "sequences" / name
    try:
        manifest = json.loads((d / "manifest.json").read_text())
        for s in manifest["shards"]:
            p = d / s["name"]
            if p.stat().st_size != s["bytes"] or hashlib.sha256(p.read_bytes()).hexdigest() != s["sha256"]:
                return False
        return True
    except (OSError, KeyError, ValueError):
        return False


def _clean_leftovers(out: Path, cfg: SplitConfig) -> None:
    """Remove what a killed run left: partial sequence folders and half-done sequences."""
    seq_dir = out / "sequences"
    if not seq_dir.is_dir():
        return
    names = {sequence_name(cfg, i) for i in range(cfg.sequences)}
    for p in seq_dir.iterdir():
        if p.name.startswith(".") or (p.name in names and not (p / "manifest.json").exists()):
            shutil.rmtree(p, ignore_errors=True)


def split_manifest(cfg: SplitConfig, out: Path) -> dict:
    """The data set manifest: every sequence's shards, in sequence order, paths relative to DATA."""
    from .dataset.shards import FORMAT, parse_size
    from .schema import SAMPLE_FORMAT
    shards, generators = [], {}
    for i in range(cfg.sequences):
        name = sequence_name(cfg, i)
        m = read_json(out / "sequences" / name / "manifest.json")
        for s in m["shards"]:
            shards.append(dict(s, name=f"sequences/{name}/{s['name']}"))
        for g in m.get("generators", []):
            generators.setdefault(json.dumps(g, sort_keys=True), g)
    return {
        "format": FORMAT, "sample_format": SAMPLE_FORMAT, "shard_size": parse_size(cfg.shard_size),
        "config": dict(cfg.to_dict(), split_format=SPLIT_FORMAT, config_hash=config_digest(cfg)),
        "seed": cfg.seed,
        "sequences": [{"name": sequence_name(cfg, i), "index": i, "seed": sequence_seed(cfg.seed, i)}
                      for i in range(cfg.sequences)],
        "generators": [generators[k] for k in sorted(generators)],
        "counts": {"shards": len(shards), "keys": sum(s["count"] for s in shards),
                   "forward": sum(s["forward"] for s in shards), "backward": sum(s["backward"] for s in shards),
                   "bytes": sum(s["bytes"] for s in shards), "sequences": cfg.sequences},
        "shards": shards,
    }


@dataclass
class SplitSummary:
    sequences: int = 0
    built: int = 0
    skipped: int = 0
    samples: int = 0
    bytes: int = 0
    seconds: float = 0.0
    stages: dict = field(default_factory=dict)
    peak_rss_mb: dict = field(default_factory=dict)     # worker pid -> MB

    def line(self) -> str:
        st = ", ".join(f"{k} {v:.1f} s" for k, v in sorted(self.stages.items()))
        mem = max(self.peak_rss_mb.values(), default=0.0)
        return (f"{self.sequences} sequences ({self.built} built, {self.skipped} already done), "
                f"{self.samples} samples, {self.bytes / 1e6:.1f} MB, {self.seconds:.1f} s "
                f"[{st or 'nothing to do'}], peak memory per worker {mem:.0f} MB")


@contextlib.contextmanager
def worker_environment():
    """:data:`WORKER_THREAD_ENV` in ``os.environ`` while workers start (they inherit it), each
    variable unless the user has set it; the environment is restored on leaving."""
    saved = {k: os.environ.get(k) for k in WORKER_THREAD_ENV}
    for k, v in WORKER_THREAD_ENV.items():
        os.environ[k] = saved[k] or v
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def worker_start_method(requested: str | None = None) -> str:
    """How local workers start: ``fork`` where it is safe, else ``forkserver`` (``spawn`` where
    neither exists). A forked worker starts at once with this process's modules already imported;
    the others start a new interpreter. Fork is safe when this process runs one Python thread and
    has started none of the native thread pools or GL state a child would inherit broken: no
    OpenGL stack, no OpenCV, OpenEXR's thread pool off (the CLI's parent process, which imports
    only what it schedules with, qualifies)."""
    import multiprocessing
    import sys
    import threading
    if requested is not None:
        return requested
    methods = multiprocessing.get_all_start_methods()
    exr = sys.modules.get("OpenEXR")
    safe = (threading.active_count() == 1 and not any(m in sys.modules for m in ("OpenGL", "pyrender", "cv2"))
            and (exr is None or exr.global_thread_count() == 0))
    if "fork" in methods and safe:
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


def _local_pool(config: dict, todo: list, out: str, jobs: int, method: str | None):
    """Run the sequence tasks on ``jobs`` local processes (the standard library's process pool),
    yielding each task's facts as it finishes. A worker that dies (killed, out of memory, a crash
    in the GL driver) stops the run with :class:`~asdflow_gt.errors.WorkerError`."""
    import concurrent.futures as cf
    import multiprocessing
    from .errors import WorkerError
    method = worker_start_method(method)
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload([__name__])
    from .render import defer_trimesh_init
    pool = cf.ProcessPoolExecutor(jobs, mp_context=ctx, initializer=defer_trimesh_init)   # workers run only our code
    try:
        futures = {pool.submit(build_sequence, config, i, out): i for i in todo}
        for f in cf.as_completed(futures):
            try:
                fact = f.result()
            except cf.process.BrokenProcessPool:
                raise WorkerError(f"a worker process died while building sequence {futures[f]} (killed, out of "
                                  f"memory, or a crash in the OpenGL driver); rerun to resume") from None
            yield dict(fact, start_method=method)
    except BaseException:
        # an error, Ctrl-C or a dead worker: stop the other workers now rather than after their
        # current sequence (which, at 1080p, can take minutes); a rerun redoes what they had
        _terminate_workers(pool)
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _terminate_workers(pool) -> None:
    """End a process pool's workers at once (Python 3.14 has ``terminate_workers``; before, the
    pool's processes are only reachable through its ``_processes`` table)."""
    if hasattr(pool, "terminate_workers"):
        pool.terminate_workers()
        return
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.join(timeout=10)


def _dask_tasks(config: dict, todo: list, out: str, jobs: int):
    """Run the sequence tasks on the dask.distributed client in use, through joblib's dask backend."""
    import joblib
    with joblib.parallel_config(backend="dask"):
        tasks = (joblib.delayed(build_sequence)(config, i, out) for i in todo)
        yield from joblib.Parallel(return_as="generator_unordered", n_jobs=jobs)(tasks)


def build_split(cfg: SplitConfig, out, *, jobs: int = 1, scheduler: str | None = None,
                cluster: str | None = None, progress=None, only: list[int] | None = None,
                start_method: str | None = None) -> SplitSummary:
    """Build (or finish) the data set of a split under ``out``; see the module doc.

    ``jobs``: local worker processes (see :func:`worker_start_method`; ``start_method`` forces ``fork``,
    ``spawn`` or ``forkserver``); ``scheduler``: address of a running dask.distributed scheduler,
    used through joblib's dask backend; ``cluster='local'``: start a dask LocalCluster with
    ``jobs`` workers. ``progress(done, total)`` is called as sequences finish.
    """
    out = Path(out)
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    (out / "manifest.json").unlink(missing_ok=True)      # complete only once every sequence is
    _clean_leftovers(out, cfg)
    indices = list(range(cfg.sequences)) if only is None else sorted(set(only))
    todo = [i for i in indices if not _sequence_done(out, sequence_name(cfg, i))]
    summary = SplitSummary(sequences=len(indices), skipped=len(indices) - len(todo))
    config = cfg.to_dict()
    facts = []
    if todo:
        with contextlib.ExitStack() as stack:
            if jobs > 1 or scheduler or cluster:
                stack.enter_context(worker_environment())       # before any worker starts
            if scheduler or cluster:
                from dask.distributed import Client, LocalCluster
                if cluster == "local":
                    local = stack.enter_context(LocalCluster(n_workers=max(jobs, 1), threads_per_worker=1,
                                                             processes=True, dashboard_address=None))
                    stack.enter_context(Client(local))
                else:
                    stack.enter_context(Client(scheduler))
                results = _dask_tasks(config, todo, str(out), jobs)
            elif jobs > 1:
                results = _local_pool(config, todo, str(out), jobs, start_method)
            else:
                results = (build_sequence(config, i, str(out)) for i in todo)
            try:
                for k, fact in enumerate(results):
                    facts.append(fact)
                    log.info("[%d/%d] sequence %s: %d samples, %.1f s (render %.1f, flow %.1f, encode %.1f), "
                             "peak %.0f MB", k + 1, len(todo), fact["sequence"], fact["samples"],
                             fact["seconds_total"], fact["seconds"]["render"], fact["seconds"]["flow"],
                             fact["seconds"]["encode"], fact["peak_rss_mb"])
                    if progress:
                        progress(k + 1, len(todo))
            except BaseException:
                if not (scheduler or cluster):      # local workers are gone: remove what they left
                    _clean_leftovers(out, cfg)
                raise
    if only is None:
        manifest = split_manifest(cfg, out)
        write_json(out / "manifest.json", manifest)
        summary.samples = manifest["counts"]["forward"] + manifest["counts"]["backward"]
        summary.bytes = manifest["counts"]["bytes"]
    else:
        summary.samples = sum(f["samples"] for f in facts)
        summary.bytes = sum(f["bytes"] for f in facts)
    summary.built = len(facts)
    for f in facts:
        for k, v in f["seconds"].items():
            summary.stages[k] = summary.stages.get(k, 0.0) + v
        summary.peak_rss_mb[str(f["pid"])] = max(summary.peak_rss_mb.get(str(f["pid"]), 0.0), f["peak_rss_mb"])
    summary.seconds = time.perf_counter() - t0
    run = out / "run"
    run.mkdir(exist_ok=True)
    methods = sorted({f["start_method"] for f in facts if "start_method" in f})
    report = {"summary": asdict(summary), "sequences": sorted(facts, key=lambda f: f["index"]),
              "jobs": jobs, "scheduler": scheduler, "cluster": cluster,
              "start_method": methods[0] if len(methods) == 1 else None, "host": os.uname().nodename,
              "finished_unix": time.time()}
    (run / f"report-{int(time.time())}-{os.getpid()}.json").write_text(json.dumps(report, indent=1) + "\n")
    return summary
