"""Split regeneration: a split file -> independent sequence tasks (local processes; dask.distributed
through joblib on a cluster) -> one shard data set, resumable and byte-identical however it is run.

Layout of ``DATA`` (a data set that every reading command accepts)::

    manifest.json                       written last, lists every shard (path, sha256, bytes, keys) and tracks file
    sequences/{name}/shard-000000.tar   the shards of one sequence
    sequences/{name}/manifest.json      that sequence's own manifest = its "done" record
    sequences/{name}/tracks/{camera}.npz  point tracks (``tracks: N`` in the split file), listed there and above
    run/                                run facts (timings, memory, hosts): not part of the data set

A task gets only the split config (a plain dict) and the sequence index; the sequence's seed is
``SeedSequence([split seed, index])``, so any sequence can be regenerated alone. A sequence is
done when its own manifest exists (written last, atomically, by the shard writer); a rerun skips
done sequences whose shards still match their sha256, removes what a killed run left behind, and
rebuilds the rest. The data set holds no timestamps or host names, so ``jobs=1``, ``jobs=2``
and a dask cluster give identical bytes.

``config``    :class:`SplitConfig`, :func:`load_split`, :func:`config_digest`
``seeding``   :func:`sequence_seed`, :func:`sequence_name`
``tasks``     :func:`build_sequence`: one sequence, in a worker
``resume``    which sequences are done, what a killed run left
``schedule``  where the tasks run (this process, a process pool, dask)
here          :func:`build_split` (the whole run) and :func:`split_manifest` (the data set manifest)
"""
from __future__ import annotations

import json
import logging
import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..errors import InputError
from ..io import (check_replaceable, first_missing, make_folder, read_json, remove_leftovers, write_file, write_json,
                  write_marker)
from .config import SOURCES, SPLIT_FORMAT, SplitConfig, check_scene, config_digest, load_split
from .resume import clean_leftovers, sequence_done
from .schedule import WORKER_THREAD_ENV, sequence_tasks, worker_environment, worker_start_method
from .seeding import sequence_name, sequence_seed
from .tasks import build_sequence, peak_rss_mb, sequence_capture

__all__ = ["SOURCES", "SPLIT_FORMAT", "SplitConfig", "SplitSummary", "WORKER_THREAD_ENV", "build_sequence",
           "build_split", "config_digest", "load_split", "peak_rss_mb", "sequence_capture", "sequence_name",
           "sequence_seed", "split_manifest", "worker_environment", "worker_start_method"]

log = logging.getLogger(__name__)


def split_manifest(cfg: SplitConfig, out: Path) -> dict:
    """The data set manifest: every sequence's shards and point tracks files, in sequence order,
    paths relative to DATA."""
    from ..dataset.manifest import build_manifest
    from ..dataset.shards import parse_size
    shards, generators, tracks = [], [], []
    for i in range(cfg.sequences):
        name = sequence_name(cfg, i)
        m = read_json(out / "sequences" / name / "manifest.json")
        shards.extend(dict(s, name=f"sequences/{name}/{s['name']}") for s in m["shards"])
        tracks.extend(dict(t, name=f"sequences/{name}/{t['name']}") for t in m.get("tracks", []))
        generators.extend(m.get("generators", []))
    return build_manifest(
        shards, shard_size=parse_size(cfg.shard_size), seed=cfg.seed, generators=generators,
        config=dict(cfg.to_dict(), split_format=SPLIT_FORMAT, config_hash=config_digest(cfg)),
        sequences=[{"name": sequence_name(cfg, i), "index": i, "seed": sequence_seed(cfg.seed, i)}
                   for i in range(cfg.sequences)], tracks=tracks)


#: what a split's folder holds (a rerun into it resumes)
SPLIT_ENTRIES = ("manifest.json", "sequences", "run")


#: the kind of output a split's folder is (its ``.asdflow-output`` marker)
SPLIT_KIND = "split"


def _split_layout(out: Path) -> list[str]:
    """What a split's folder written before the marker existed does not account for."""
    return sorted(p.name for p in out.iterdir() if p.name not in SPLIT_ENTRIES)


def _check_split_out(out: Path) -> Path:
    """A split's folder is new, empty, or a split's (finished or interrupted): anything else is
    refused, so that a rerun never mixes with other files (and ``verify`` finds no strays)."""
    return check_replaceable(out, SPLIT_KIND, _split_layout, "output folder", "a split's")


def _built_from(path: Path) -> dict | None:
    """The split config a manifest (a data set's or a sequence's) records, None if it has none."""
    try:
        return read_json(path).get("config")
    except (InputError, OSError, AttributeError, ValueError):
        return None


def _check_same_split(cfg: SplitConfig, out: Path) -> None:
    """A rerun into a split's folder resumes that split: a folder built from another definition (its
    manifests record another config) or holding sequences this split does not have is refused,
    rather than mixed with this one or described by a manifest of the other."""
    if not out.is_dir():
        return
    want = json.loads(json.dumps(cfg.to_dict()))
    names = {sequence_name(cfg, i) for i in range(cfg.sequences)}
    found = [out / "manifest.json"] + sorted((out / "sequences").glob(f"*/{'manifest.json'}"))
    for m in found:
        had = _built_from(m)
        if had is None:
            continue
        had = {k: v for k, v in had.items() if k not in ("split_format", "config_hash")}
        if had.get("name") != cfg.name:
            raise InputError(f"holds split {had.get('name')!r}, not {cfg.name!r}; build into a new folder", out)
        if had != want:
            keys = sorted(k for k in set(had) | set(want) if had.get(k) != want.get(k))
            raise InputError(f"holds split {cfg.name!r} built from another definition (it differs in "
                             f"{', '.join(keys)}); build into a new folder, or remove this one to rebuild it", out)
    seq = out / "sequences"
    other = sorted(p.name for p in seq.iterdir() if not p.name.startswith(".") and p.name not in names) \
        if seq.is_dir() else []
    if other:
        raise InputError(f"holds sequences this split does not have ({', '.join(other[:3])}"
                         f"{', ...' if len(other) > 3 else ''}); build into a new folder, or remove them", out)


@dataclass
class SplitSummary:
    """What :func:`build_split` did: sequences asked for, built and skipped (already done), samples
    and bytes of the data set (of the built sequences only, with ``only``), seconds in all and per
    stage summed over tasks, and the peak memory of each worker process (pid -> MB)."""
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

    def add_facts(self, facts: list[dict]) -> None:
        """Count the run facts of built sequences (:func:`build_sequence`'s returns), in place."""
        self.built = len(facts)
        for f in facts:
            for k, v in f["seconds"].items():
                self.stages[k] = self.stages.get(k, 0.0) + v
            pid = str(f["pid"])
            self.peak_rss_mb[pid] = max(self.peak_rss_mb.get(pid, 0.0), f["peak_rss_mb"])


def _log_fact(k: int, total: int, fact: dict) -> None:
    log.info("[%d/%d] sequence %s: %d samples, %.1f s (render %.1f, flow %.1f, encode %.1f), "
             "peak %.0f MB", k, total, fact["sequence"], fact["samples"],
             fact["seconds_total"], fact["seconds"]["render"], fact["seconds"]["flow"],
             fact["seconds"]["encode"], fact["peak_rss_mb"])


def _run_tasks(cfg: SplitConfig, out: Path, todo: list, *, jobs: int, scheduler: str | None,
               cluster: str | None, start_method: str | None, progress) -> list[dict]:
    """Build the sequences ``todo`` and return their run facts in the order they finished; after a
    failure of local workers, what they left is removed (a dask cluster's workers may still run)."""
    facts = []
    if progress:
        progress(0, len(todo))                # the bar from the start, not after the first sequence
    with sequence_tasks(cfg.to_dict(), todo, str(out), jobs=jobs, scheduler=scheduler, cluster=cluster,
                        start_method=start_method) as results:
        try:
            for k, fact in enumerate(results, start=1):
                facts.append(fact)
                _log_fact(k, len(todo), fact)
                if progress:
                    progress(k, len(todo))
        except BaseException:
            if not (scheduler or cluster):      # local workers are gone: remove what they left
                clean_leftovers(out, cfg)
            raise
    return facts


def _write_run_report(out: Path, summary: SplitSummary, facts: list[dict], **run) -> Path:
    """``out/run/report-{time}-{pid}.json``: the summary, every task's facts and how it was run
    (run facts, not part of the data set)."""
    methods = sorted({f["start_method"] for f in facts if "start_method" in f})
    report = {"summary": asdict(summary), "sequences": sorted(facts, key=lambda f: f["index"]), **run,
              "start_method": methods[0] if len(methods) == 1 else None, "host": os.uname().nodename,
              "finished_unix": time.time()}
    run_dir = out / "run"
    run_dir.mkdir(exist_ok=True)
    return write_file(run_dir / f"report-{int(time.time())}-{os.getpid()}.json",
                      (json.dumps(report, indent=1) + "\n").encode())


def build_split(cfg: SplitConfig, out, *, jobs: int = 1, scheduler: str | None = None,
                cluster: str | None = None, progress=None, only: list[int] | None = None,
                start_method: str | None = None) -> SplitSummary:
    """Build (or finish) the data set of a split under ``out``; see the module doc.

    Parameters
    ----------
    cfg : SplitConfig
    out : path
        The data set folder (created). Its ``manifest.json`` is removed when a sequence is to be
        built and written last, once every sequence is done (also by the ``only`` run that
        finishes the last one). A folder of another split, or of this one built from another
        definition, is refused (:class:`InputError`).
    jobs : int
        Local worker processes (see :func:`worker_start_method`), or the workers of a local dask cluster.
    scheduler : str, optional
        Address of a running dask.distributed scheduler, used through joblib's dask backend.
    cluster : {'local'}, optional
        Start a dask LocalCluster with ``jobs`` workers.
    progress : callable ``(done, total)``, optional
        Called as sequences finish.
    only : list of int, optional
        Build only these sequence indices; the data set manifest is written only when that leaves
        every sequence done.
    start_method : {'fork', 'forkserver', 'spawn'}, optional
        Force how local workers start.

    Returns
    -------
    SplitSummary
    """
    out = _check_split_out(Path(out))
    try:
        check_scene(cfg)                      # a scene its source cannot make: before anything is touched
    except ValueError as exc:
        raise InputError(str(exc)) from None
    _check_same_split(cfg, out)
    t0 = time.perf_counter()
    indices = list(range(cfg.sequences)) if only is None else sorted(set(only))
    if out.is_dir():
        remove_leftovers(out)                 # temporary files and staging folders of killed runs
        clean_leftovers(out, cfg)
    todo = [i for i in indices if not sequence_done(out, sequence_name(cfg, i))]
    summary = SplitSummary(sequences=len(indices), skipped=len(indices) - len(todo))
    facts = []
    if todo:
        created = first_missing(out)          # removed again if the run fails before any sequence is done
        make_folder(out)                      # a place that may not be written: one line, before any work
        try:
            write_marker(out, SPLIT_KIND, SPLIT_ENTRIES)
        except BaseException:
            if created is not None:
                shutil.rmtree(created, ignore_errors=True)
            raise
        (out / "manifest.json").unlink(missing_ok=True)      # complete only once every sequence is
        try:
            facts = _run_tasks(cfg, out, todo, jobs=jobs, scheduler=scheduler, cluster=cluster,
                               start_method=start_method, progress=progress)
        except BaseException:
            if created is not None and not any(sequence_done(out, sequence_name(cfg, i))
                                               for i in range(cfg.sequences)):
                shutil.rmtree(created, ignore_errors=True)
            raise
    out.mkdir(parents=True, exist_ok=True)
    manifest = None
    # the data set manifest, once every sequence is done (also after the last of several --sequences runs)
    if all(sequence_done(out, sequence_name(cfg, i)) for i in range(cfg.sequences)):
        manifest = split_manifest(cfg, out)
        write_json(out / "manifest.json", manifest)
    if only is None:
        assert manifest is not None, "every sequence was built, yet one is not done"
        summary.samples = manifest["counts"]["forward"] + manifest["counts"]["backward"]
        summary.bytes = manifest["counts"]["bytes"]
    else:
        summary.samples = sum(f["samples"] for f in facts)
        summary.bytes = sum(f["bytes"] for f in facts)
    summary.add_facts(facts)
    summary.seconds = time.perf_counter() - t0
    _write_run_report(out, summary, facts, jobs=jobs, scheduler=scheduler, cluster=cluster)
    return summary
