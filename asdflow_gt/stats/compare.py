"""Distances between two histograms of the same bins (``below``/``above`` folded into the end bins,
i.e. the values are clipped to the range):

* ``js`` Jensen-Shannon divergence of the normalised histograms, natural log (nats): 0 for identical
  histograms, ln 2 = 0.6931 for disjoint ones.
* ``wasserstein`` 1-D earth mover's distance between the normalised histograms with all mass at the
  bin centres, in the unit of the quantity: ``w * sum_i |P_i - Q_i|`` with P, Q the cumulative
  distributions; for ``direction`` the circular version ``w * sum_i |D_i - median(D)|``, D = P - Q
  (the shortest way round the circle), so a delta shifted by k bins is k * w (at most pi) away.

(The module is not called ``distances`` so that ``asdflow_gt.stats.distances`` stays the function.)
"""
from __future__ import annotations

import numpy as np

from .histograms import FLOW_BINS, OURS, Histogram, StatsAccumulator

__all__ = ["distances", "js_divergence", "kitti_distances", "wasserstein"]


def _normalised(counts: np.ndarray) -> np.ndarray:
    c = np.asarray(counts, np.float64)
    if c.ndim != 1 or (c < 0).any():
        raise ValueError(f"expected a 1-D histogram of non-negative counts, got shape {c.shape}")
    total = c.sum()
    if total <= 0:
        raise ValueError("empty histogram: no distance defined")
    return c / total


def _same_bins(p_counts, q_counts) -> tuple[np.ndarray, np.ndarray]:
    p, q = _normalised(p_counts), _normalised(q_counts)
    if p.shape != q.shape:
        raise ValueError(f"histograms differ in length: {p.shape} vs {q.shape}")
    return p, q


def js_divergence(p_counts: np.ndarray, q_counts: np.ndarray) -> float:
    """Jensen-Shannon divergence of two histograms on the same bins.

    Parameters
    ----------
    p_counts, q_counts : array_like, shape (n,), non-negative counts (any dtype)
        Normalised here; neither may be all zero.

    Returns
    -------
    float
        In nats (natural log), 0 .. ln 2: 0 for proportional histograms, ln 2 for disjoint ones.

    Raises
    ------
    ValueError
        A histogram that is not 1-D, has a negative count or is empty; lengths that differ.
    """
    p, q = _same_bins(p_counts, q_counts)
    m = 0.5 * (p + q)

    def kl(a):
        nz = a > 0
        return float(np.sum(a[nz] * np.log(a[nz] / m[nz])))
    return max(0.0, 0.5 * kl(p) + 0.5 * kl(q))


def wasserstein(p_counts: np.ndarray, q_counts: np.ndarray, width: float, *, circular: bool = False) -> float:
    """1-D Wasserstein (earth mover's) distance of two histograms on the same uniform bins, with each
    bin's mass at its centre.

    Parameters
    ----------
    p_counts, q_counts : array_like, shape (n,), non-negative counts
        Normalised here; neither may be all zero.
    width : float
        Bin width, in the unit of the quantity.
    circular : bool
        The bins cover one period (``n * width``) of an angle: the distance goes the short way round.

    Returns
    -------
    float
        In the unit of the bins: ``width * sum |P_i - Q_i|`` over the cumulative distributions, or
        ``width * sum |D_i - median(D)|`` with D = P - Q when ``circular`` (at most half a period).
    """
    p, q = _same_bins(p_counts, q_counts)
    d = np.cumsum(p - q)
    if circular:
        return float(width * np.sum(np.abs(d - np.median(d))))
    return float(width * np.sum(np.abs(d[:-1])))


def distances(a: Histogram, b: Histogram) -> dict | None:
    """``{'js': nats, 'wasserstein': unit of the bins}`` between two histograms, None if either is empty."""
    if a.n == 0 or b.n == 0:
        return None
    pa, pb = a.clipped(), b.clipped()
    return {"js": js_divergence(pa, pb),
            "wasserstein": wasserstein(pa, pb, a.bins.width, circular=a.bins.circular)}


def kitti_distances(acc: StatsAccumulator) -> dict:
    """``{our source: {histogram: distances to KITTI or None}}`` for every source of ours."""
    k = acc.flow["kitti"]
    return {s: {h: distances(acc.flow[s].hist[h], k.hist[h]) for h in FLOW_BINS} for s in OURS}
