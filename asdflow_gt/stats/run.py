"""``asdflow-gt stats`` as a library call: count a data set's samples and KITTI files, write
``stats.json`` (:data:`STATS_FORMAT`, canonical JSON) and the plots."""
from __future__ import annotations

import logging
from typing import Callable, Iterable

from ..errors import InputError
from ..io import write_json
from ..schema import directions_of
from .compare import kitti_distances
from .histograms import FLOW_BINS, StatsAccumulator
from .kitti import accumulate_kitti, kitti_flow_files
from .plots import plot_report
from .samples import accumulate_samples

__all__ = ["STATS_FORMAT", "report", "run_stats"]

log = logging.getLogger(__name__)

STATS_FORMAT = "asdflow-stats/1"

_DISTANCE_DEFINITIONS = {
    "js": "Jensen-Shannon divergence of the normalised histograms, natural log (nats, 0 .. ln 2)",
    "wasserstein": "1-D earth mover's distance, mass at bin centres, unit of the bins "
                   "(circular for direction); below/above folded into the end bins"}


def report(acc: StatsAccumulator, *, data: str, kitti: str | None, kitti_files: list[str],
           direction: str) -> dict:
    """The stats.json document of an accumulator (plain JSON types)."""
    doc = {"format": STATS_FORMAT, "data": data, "direction": direction, "kitti": kitti,
           "kitti_files": kitti_files,
           "bins": {k: b.to_dict() for k, b in FLOW_BINS.items()},
           "distance_definitions": dict(_DISTANCE_DEFINITIONS),
           **acc.to_dict()}
    doc["distances_to_kitti"] = kitti_distances(acc) if acc.flow["kitti"].pixels else None
    return doc


def _identity(label: str, items: Iterable) -> Iterable:
    return items


def run_stats(data, out, *, kitti=None, direction: str = "forward", n_jobs: int = 1,
              progress: Callable[[str, Iterable], Iterable] | None = None) -> dict:
    """Count the samples of ``data`` and the KITTI PNGs of ``kitti``; write ``out/stats.json`` and
    the PNG plots.

    Parameters
    ----------
    data : path
        Anything :func:`asdflow_gt.dataset.iter_samples` reads (sample directory, shard data set,
        split, one ``.tar``).
    out : path
        Report folder (created); nothing is written there unless every input was read.
    kitti : path or None
        A folder of KITTI flow PNGs or one holding ``flow_occ/`` (:func:`~.kitti.kitti_flow_files`);
        None: no KITTI source, ``distances_to_kitti`` is null.
    direction : {'forward', 'backward', 'both'}
        Which samples of ``data`` to count (``'both'`` pools them).
    n_jobs : int
        Joblib workers for our samples (:func:`~.samples.accumulate_samples`; same counts for any value).
    progress : callable ``(label, iterable) -> iterable``, optional
        Wraps the sample and KITTI iterables (a progress bar).

    Returns
    -------
    dict
        The stats.json document (see the README): ``bins``, ``sources.{source}`` with int64 counts of
        shape (n,) per histogram, ``occlusion`` (arrays of shape (8,), one entry per level) and
        ``distances_to_kitti``.

    Raises
    ------
    InputError
        No sample of ``direction`` in ``data``, a missing or empty KITTI folder, an unreadable file.
    """
    from ..dataset import iter_samples
    wrap = progress or _identity
    dirs = directions_of(direction)
    kitti_files = kitti_flow_files(kitti) if kitti is not None else []
    from ..io import check_writable
    check_writable(out, "report folder")                      # before the counting, not after it
    acc = StatsAccumulator()
    for d in dirs:
        acc = accumulate_samples(wrap(f"{d} samples", iter_samples(data, d)), n_jobs=n_jobs, acc=acc)
    if acc.occlusion.samples == 0:
        from ..dataset.reader import no_samples_error
        raise no_samples_error(data, direction, f"no {' or '.join(dirs)} samples found")
    if kitti_files:
        acc = accumulate_kitti(wrap("KITTI", kitti_files), acc=acc)
        if acc.flow["kitti"].pixels == 0:
            raise InputError(f"the {len(kitti_files)} KITTI file(s) hold no valid pixel (the third channel "
                             f"is 0 everywhere): nothing to compare with", kitti)
    doc = report(acc, data=str(data), kitti=None if kitti is None else str(kitti),
                 kitti_files=[p.name for p in kitti_files], direction=direction)
    from ..io import staged_output
    with staged_output(out, "report folder") as stage:        # nothing in ``out`` unless all is written
        plot_report(acc, stage)
        write_json(stage / "stats.json", doc, inline_number_lists=True)
    log.info("stats of %d samples and %d KITTI files -> %s", acc.occlusion.samples, len(kitti_files), out)
    return doc
