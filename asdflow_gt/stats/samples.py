"""Counting our samples into a :class:`~.histograms.StatsAccumulator`: one pass, or chunks of samples
counted in joblib workers whose partial accumulators are merged exactly."""
from __future__ import annotations

from itertools import islice
from typing import Iterable, Iterator

from ..sample import Sample
from .histograms import StatsAccumulator

__all__ = ["accumulate_samples", "sample_stats"]


def sample_stats(samples: Iterable[Sample]) -> StatsAccumulator:
    """A fresh accumulator over ``samples`` (the unit of work of a parallel worker)."""
    acc = StatsAccumulator()
    for s in samples:
        acc.add_sample(s)
    return acc


def _chunks(it: Iterable, size: int) -> Iterator[list]:
    it = iter(it)
    while chunk := list(islice(it, size)):
        yield chunk


def accumulate_samples(samples: Iterable[Sample], *, n_jobs: int = 1, chunk: int = 4,
                       acc: StatsAccumulator | None = None) -> StatsAccumulator:
    """Count ``samples`` into an accumulator, streaming.

    Parameters
    ----------
    samples : iterable of Sample
    n_jobs : int
        ``> 1``: chunks of ``chunk`` samples are counted in joblib workers and their partial
        accumulators merged (exact integer sums: the result equals ``n_jobs = 1``). At most
        ``2 * n_jobs`` chunks are in flight, so memory stays bounded.
    chunk : int
        Samples per worker task.
    acc : StatsAccumulator, optional
        Counts to add to (a new accumulator if None).

    Returns
    -------
    StatsAccumulator
        ``acc`` itself for ``n_jobs = 1``, else a new accumulator (merges return new ones).
    """
    acc = StatsAccumulator() if acc is None else acc
    if n_jobs == 1:
        for s in samples:
            acc.add_sample(s)
        return acc
    from joblib import Parallel, delayed
    parts = Parallel(n_jobs=n_jobs, return_as="generator_unordered", pre_dispatch="2*n_jobs")(
        delayed(sample_stats)(c) for c in _chunks(samples, chunk))
    for p in parts:
        acc = acc.merge(p)
    return acc
