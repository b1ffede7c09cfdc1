"""KITTI-comparison statistics: streaming histograms of flow, occlusion structure, distances, plots.

The paper (its Fig. 4) argues that its data is realistic by comparing log histograms of the flow
direction and of the horizontal derivative du/dx with KITTI 2015. This module computes those and a
few more, for our samples and for KITTI ground truth, on fixed bins shared by every source.

Quantities (flow (u, v) in pixels, u right, v down; only where the layer's flow is valid):

* ``direction``  atan2(v, u) in radians (pi/2 = downwards in the image); 72 bins of 5 degrees
  centred on 0, +-5, ..., +-180 degrees. Angles in [pi - w/2, pi] are wrapped into the first bin (the
  one centred on +-pi), so leftward flow with v = +0 or -0 lands in one bin. Exactly-zero flow
  vectors have no direction: they are left out and counted as ``zero_flow``.
* ``dudx``  u(x+1, y) - u(x, y), px/px, only over horizontally adjacent pairs that are *both* valid.
* ``dudy``  u(x, y+1) - u(x, y), px/px, over vertically adjacent valid pairs.
  Derivative bins are 1/64 wide, centred on k/64 for k = -256..256 (range -4.0078 .. 4.0078). KITTI
  stores flow in steps of 1/64 px, so each of its derivative values sits at a bin centre (never on an
  edge, no comb artefacts).
* ``magnitude``  sqrt(u^2 + v^2), px; 1024 bins of 0.5 px on [0, 512) (KITTI's encodable range).

Values below/above the range of a linear histogram are counted in ``below``/``above``, so that
``n = below + sum(counts) + above`` is the number of pixels (pixel pairs) that went in. Counts are
int64; accumulators hold only their fixed-size arrays (memory is flat however much data is seen) and
``merge`` adds them exactly, so partial accumulators from parallel workers give the same counts as
one pass.

Distances between two histograms of the same bins (``below``/``above`` folded into the end bins,
i.e. the values are clipped to the range):

* ``js`` Jensen-Shannon divergence of the normalised histograms, natural log (nats): 0 for identical
  histograms, ln 2 = 0.6931 for disjoint ones.
* ``wasserstein`` 1-D earth mover's distance between the normalised histograms with all mass at the
  bin centres, in the unit of the quantity: ``w * sum_i |P_i - Q_i|`` with P, Q the cumulative
  distributions; for ``direction`` the circular version ``w * sum_i |D_i - median(D)|``, D = P - Q
  (the shortest way round the circle), so a delta shifted by k bins is k * w (at most pi) away.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from .errors import InputError
from .sample import Sample
from .schema import NUM_LEVELS, directions_of
from .io import write_bytes, write_json

log = logging.getLogger(__name__)

STATS_FORMAT = "asdflow-stats/1"


@dataclass(frozen=True)
class Bins:
    """``n`` bins of width ``width`` starting at ``lo`` (edges ``lo + k * width``, k = 0..n).

    ``circular``: the quantity is an angle of period ``n * width``; values are wrapped, never out of range.
    """
    name: str
    quantity: str
    unit: str
    lo: float
    width: float
    n: int
    circular: bool = False

    def __post_init__(self):
        if self.n < 1 or not self.width > 0:
            raise ValueError(f"bins {self.name}: need n >= 1 and width > 0, got {self.n}, {self.width}")

    @property
    def edges(self) -> np.ndarray:
        """(n + 1,) float64 bin edges."""
        return self.lo + self.width * np.arange(self.n + 1, dtype=np.float64)

    @property
    def centres(self) -> np.ndarray:
        """(n,) float64 bin centres."""
        return self.lo + self.width * (np.arange(self.n, dtype=np.float64) + 0.5)

    def cells(self, values: np.ndarray) -> np.ndarray:
        """(n + 2,) int64 counts of ``values`` (any shape, float): [below, bin 0 .. bin n-1, above]."""
        x = np.asarray(values, np.float64).ravel()
        k = np.floor((x - self.lo) / self.width)
        if self.circular:
            k = np.mod(k, self.n) + 1
        else:
            k = np.clip(k, -1, self.n) + 1
        return np.bincount(k.astype(np.int64), minlength=self.n + 2).astype(np.int64)

    def to_dict(self) -> dict:
        return {"quantity": self.quantity, "unit": self.unit, "lo": self.lo, "width": self.width, "n": self.n,
                "circular": self.circular, "edges": self.edges.tolist()}


DIRECTION_BINS = Bins("direction", "atan2(v, u) (v down; pi/2 = downwards)", "rad",
                      -math.pi - math.pi / 72, 2 * math.pi / 72, 72, circular=True)
DUDX_BINS = Bins("dudx", "u(x+1, y) - u(x, y), both pixels valid", "px/px", -256.5 / 64, 1 / 64, 513)
DUDY_BINS = Bins("dudy", "u(x, y+1) - u(x, y), both pixels valid", "px/px", -256.5 / 64, 1 / 64, 513)
MAGNITUDE_BINS = Bins("magnitude", "sqrt(u^2 + v^2)", "px", 0.0, 0.5, 1024)
FLOW_BINS = {b.name: b for b in (DIRECTION_BINS, DUDX_BINS, DUDY_BINS, MAGNITUDE_BINS)}

OCCLUDED_FRACTION_BINS = Bins("occluded_fraction", "occluded_pixels / amodal_pixels of an object", "1",
                              0.0, 0.05, 20)

SOURCES = {
    "full": "our standard (modal) flow full.u/full.v where full.valid",
    "amodal": "our amodal layers M0..M7 pooled, each where its .valid (a pixel counts once per layer)",
    "M0": "our background layer M0 where M0.valid",
    "objects": "our object layers M1..M7 pooled, each where its .valid",
    **{f"M{n}": f"our level-{n} object layer where M{n}.valid" for n in range(1, NUM_LEVELS)},
    "kitti": "KITTI ground truth (flow_occ PNGs) where valid (B > 0)",
}
OURS = tuple(s for s in SOURCES if s != "kitti")


class Histogram:
    """Accumulator of one quantity on fixed bins. ``cells`` (n + 2,) int64 = [below, counts, above]."""

    def __init__(self, bins: Bins, cells: np.ndarray | None = None):
        self.bins = bins
        self.cells = np.zeros(bins.n + 2, np.int64) if cells is None else np.asarray(cells, np.int64).copy()
        if self.cells.shape != (bins.n + 2,):
            raise ValueError(f"histogram {bins.name}: expected {bins.n + 2} cells, got {self.cells.shape}")

    def add(self, values: np.ndarray) -> None:
        """Count ``values`` (in place)."""
        if np.size(values):
            self.cells += self.bins.cells(values)

    def merge(self, other: "Histogram") -> "Histogram":
        if other.bins != self.bins:
            raise ValueError(f"cannot merge histograms of different bins ({self.bins.name}, {other.bins.name})")
        return Histogram(self.bins, self.cells + other.cells)

    @property
    def n(self) -> int:
        return int(self.cells.sum())

    @property
    def counts(self) -> np.ndarray:
        return self.cells[1:-1]

    def clipped(self) -> np.ndarray:
        """(n,) int64 counts with below/above folded into the end bins."""
        c = self.counts.copy()
        c[0] += self.cells[0]
        c[-1] += self.cells[-1]
        return c

    def to_dict(self) -> dict:
        return {"n": self.n, "below": int(self.cells[0]), "above": int(self.cells[-1]),
                "counts": self.counts.tolist()}


class FlowStats:
    """Histograms of direction, du/dx, du/dy and magnitude of one source, plus pixel counts."""

    def __init__(self):
        self.hist = {name: Histogram(b) for name, b in FLOW_BINS.items()}
        self.pixels = 0
        self.zero_flow = 0
        self.images = 0

    def add(self, u: np.ndarray, v: np.ndarray, valid: np.ndarray) -> None:
        """Count one flow field (in place). ``u``, ``v`` (H, W) float px; ``valid`` (H, W) bool / 0-1."""
        if u.shape != v.shape or u.shape != valid.shape or u.ndim != 2:
            raise ValueError(f"expected (H, W) u, v and valid, got {u.shape}, {v.shape}, {valid.shape}")
        valid = np.asarray(valid).astype(bool)
        u = np.asarray(u, np.float64)
        v = np.asarray(v, np.float64)
        self.images += 1
        uu, vv = u[valid], v[valid]
        self.pixels += int(uu.size)
        mag = np.hypot(uu, vv)
        self.hist["magnitude"].add(mag)
        moving = mag > 0
        self.zero_flow += int(uu.size - np.count_nonzero(moving))
        self.hist["direction"].add(np.arctan2(vv[moving], uu[moving]))
        px = valid[:, 1:] & valid[:, :-1]
        self.hist["dudx"].add((u[:, 1:] - u[:, :-1])[px])
        py = valid[1:, :] & valid[:-1, :]
        self.hist["dudy"].add((u[1:, :] - u[:-1, :])[py])

    def merge(self, other: "FlowStats") -> "FlowStats":
        out = FlowStats()
        out.hist = {k: h.merge(other.hist[k]) for k, h in self.hist.items()}
        out.pixels = self.pixels + other.pixels
        out.zero_flow = self.zero_flow + other.zero_flow
        out.images = self.images + other.images
        return out

    def to_dict(self) -> dict:
        return {"images": self.images, "pixels": self.pixels, "zero_flow": self.zero_flow,
                "histograms": {k: h.to_dict() for k, h in self.hist.items()}}


class OcclusionStats:
    """Occlusion structure of our samples (from meta.json objects and the layer masks).

    Arrays are indexed by level 0..7 (int64): ``objects_per_level`` (stratified objects),
    ``mask_pixels`` / ``valid_pixels`` / ``occluded_pixels`` per level (sums of ``M{n}.mask``,
    ``.valid`` and ``mask & !visible`` over samples), ``deepest_level`` (samples whose deepest object
    level is n; 0 = no object); ``occluded_fraction`` one histogram entry per stratified object.
    """

    def __init__(self):
        self.objects_per_level = np.zeros(NUM_LEVELS, np.int64)
        self.mask_pixels = np.zeros(NUM_LEVELS, np.int64)
        self.valid_pixels = np.zeros(NUM_LEVELS, np.int64)
        self.occluded_pixels = np.zeros(NUM_LEVELS, np.int64)
        self.deepest_level = np.zeros(NUM_LEVELS, np.int64)
        self.occluded_fraction = Histogram(OCCLUDED_FRACTION_BINS)
        self.unoccluded_objects = 0
        self.unstratified_objects = 0
        self.dropped_objects = 0
        self.samples = 0
        self.image_pixels = 0

    def add(self, sample: Sample) -> None:
        """Count one sample (in place); per-object work reads meta.json, once per object."""
        self.samples += 1
        h, w = sample.shape
        self.image_pixels += h * w
        for n in sample.levels:
            layer = sample.layer(f"M{n}")
            mask = layer["mask"] > 0
            self.mask_pixels[n] += int(np.count_nonzero(mask))
            self.valid_pixels[n] += int(np.count_nonzero(layer["valid"]))
            if n > 0:
                self.occluded_pixels[n] += int(np.count_nonzero(mask & (layer["visible"] == 0)))
        fractions = []
        for o in sample.meta["objects"]:
            if o.get("level") is None:
                self.unstratified_objects += 1
                continue
            self.objects_per_level[int(o["level"])] += 1
            amodal = int(o["amodal_pixels"])
            occluded = int(o["occluded_pixels"])
            fractions.append(occluded / amodal if amodal else 0.0)
            self.unoccluded_objects += int(occluded == 0)
        self.occluded_fraction.add(np.minimum(np.asarray(fractions, np.float64), 1.0 - 1e-12))
        self.dropped_objects += len(sample.meta.get("dropped_objects", []))
        self.deepest_level[max(sample.levels)] += 1

    def merge(self, other: "OcclusionStats") -> "OcclusionStats":
        out = OcclusionStats()
        for k, a in vars(self).items():
            b = getattr(other, k)
            setattr(out, k, a.merge(b) if isinstance(a, Histogram) else a + b)
        return out

    def to_dict(self) -> dict:
        return {
            "samples": self.samples,
            "image_pixels": self.image_pixels,
            "levels": list(range(NUM_LEVELS)),
            "objects_per_level": self.objects_per_level.tolist(),
            "mask_pixels_per_level": self.mask_pixels.tolist(),
            "valid_pixels_per_level": self.valid_pixels.tolist(),
            "occluded_pixels_per_level": self.occluded_pixels.tolist(),
            "deepest_level_per_sample": self.deepest_level.tolist(),
            "occluded_fraction_per_object": {**OCCLUDED_FRACTION_BINS.to_dict(), **self.occluded_fraction.to_dict(),
                                             "unoccluded": self.unoccluded_objects},
            "unstratified_objects": self.unstratified_objects,
            "dropped_objects": self.dropped_objects,
        }


class StatsAccumulator:
    """Everything ``asdflow-gt stats`` counts: ``flow[source]`` (:data:`SOURCES`) and ``occlusion``.

    ``add_sample`` / ``add_kitti`` count in place; ``merge`` returns a new accumulator whose counts
    are the exact sums (so any split of the data into parts, merged in any order, equals one pass).
    """

    def __init__(self):
        self.flow = {s: FlowStats() for s in SOURCES}
        self.occlusion = OcclusionStats()

    def add_sample(self, sample: Sample) -> None:
        ch = sample.channels
        self.flow["full"].add(ch["full.u"], ch["full.v"], ch["full.valid"])
        for n in sample.levels:
            u, v, valid = ch[f"M{n}.u"], ch[f"M{n}.v"], ch[f"M{n}.valid"]
            single = FlowStats()
            single.add(u, v, valid)
            for name in ("amodal", f"M{n}") if n == 0 else ("amodal", "objects", f"M{n}"):
                self.flow[name] = self.flow[name].merge(single)
        self.occlusion.add(sample)

    def add_kitti(self, flow: np.ndarray, valid: np.ndarray) -> None:
        """Count one KITTI ground truth: ``flow`` (H, W, 2) float px, ``valid`` (H, W) bool."""
        if flow.ndim != 3 or flow.shape[2] != 2:
            raise ValueError(f"expected (H, W, 2) flow, got {flow.shape}")
        self.flow["kitti"].add(flow[..., 0], flow[..., 1], valid)

    def merge(self, other: "StatsAccumulator") -> "StatsAccumulator":
        out = StatsAccumulator()
        out.flow = {k: f.merge(other.flow[k]) for k, f in self.flow.items()}
        out.occlusion = self.occlusion.merge(other.occlusion)
        return out

    def to_dict(self) -> dict:
        return {"sources": {k: {"description": SOURCES[k], **f.to_dict()} for k, f in self.flow.items()},
                "occlusion": self.occlusion.to_dict()}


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
    """Count ``samples`` into ``acc`` (a new one if None), streaming.

    ``n_jobs > 1`` counts chunks of ``chunk`` samples in joblib workers and merges their partial
    accumulators (exact integer sums: the result equals ``n_jobs = 1``). At most ``2 * n_jobs`` chunks
    are in flight, so memory stays bounded.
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


def kitti_flow_files(kitti_dir) -> list[Path]:
    """The KITTI flow PNGs of ``kitti_dir``: ``kitti_dir/flow_occ/*.png`` if that folder exists, else
    ``kitti_dir/*.png``; sorted by name. Raises InputError if there are none."""
    d = Path(kitti_dir)
    if not d.is_dir():
        raise InputError("KITTI folder is missing (expected a folder of flow_occ PNGs or one holding flow_occ/)", d)
    if (d / "flow_occ").is_dir():
        d = d / "flow_occ"
    files = sorted(p for p in d.glob("*.png") if p.is_file())
    if not files:
        raise InputError("no KITTI flow PNGs found (expected *.png, or a flow_occ/ folder of them)", d)
    return files


def accumulate_kitti(paths: Iterable, *, acc: StatsAccumulator | None = None) -> StatsAccumulator:
    """Count KITTI flow PNGs (read with :func:`asdflow_gt.dataset.kitti.read_kitti_flow`) into ``acc``."""
    from .dataset.kitti import read_kitti_flow
    acc = StatsAccumulator() if acc is None else acc
    for p in paths:
        acc.add_kitti(*read_kitti_flow(p))
    return acc


# ---------------------------------------------------------------------------------------------- distances

def _normalised(counts: np.ndarray) -> np.ndarray:
    c = np.asarray(counts, np.float64)
    if c.ndim != 1 or (c < 0).any():
        raise ValueError(f"expected a 1-D histogram of non-negative counts, got shape {c.shape}")
    total = c.sum()
    if total <= 0:
        raise ValueError("empty histogram: no distance defined")
    return c / total


def js_divergence(p_counts: np.ndarray, q_counts: np.ndarray) -> float:
    """Jensen-Shannon divergence (nats; 0 .. ln 2) of two histograms on the same bins."""
    p, q = _normalised(p_counts), _normalised(q_counts)
    if p.shape != q.shape:
        raise ValueError(f"histograms differ in length: {p.shape} vs {q.shape}")
    m = 0.5 * (p + q)

    def kl(a):
        nz = a > 0
        return float(np.sum(a[nz] * np.log(a[nz] / m[nz])))
    return max(0.0, 0.5 * kl(p) + 0.5 * kl(q))


def wasserstein(p_counts: np.ndarray, q_counts: np.ndarray, width: float, *, circular: bool = False) -> float:
    """1-D Wasserstein (earth mover's) distance of two histograms on the same uniform bins, mass at the
    bin centres, in the unit of the bins; ``circular``: on a circle of period ``len * width``."""
    p, q = _normalised(p_counts), _normalised(q_counts)
    if p.shape != q.shape:
        raise ValueError(f"histograms differ in length: {p.shape} vs {q.shape}")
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


# ---------------------------------------------------------------------------------------------- report

def report(acc: StatsAccumulator, *, data: str, kitti: str | None, kitti_files: list[str],
           direction: str) -> dict:
    """The stats.json document of an accumulator (plain JSON types)."""
    doc = {"format": STATS_FORMAT, "data": data, "direction": direction, "kitti": kitti,
           "kitti_files": kitti_files,
           "bins": {**{k: b.to_dict() for k, b in FLOW_BINS.items()}},
           "distance_definitions": {
               "js": "Jensen-Shannon divergence of the normalised histograms, natural log (nats, 0 .. ln 2)",
               "wasserstein": "1-D earth mover's distance, mass at bin centres, unit of the bins "
                              "(circular for direction); below/above folded into the end bins"},
           **acc.to_dict()}
    doc["distances_to_kitti"] = kitti_distances(acc) if acc.flow["kitti"].pixels else None
    return doc




PLOT_SOURCES = (("full", "ours: standard flow", "C0", "-"), ("M0", "ours: M0 background", "C2", "-"),
                ("objects", "ours: objects M1..M7", "C1", "-"), ("kitti", "KITTI flow_occ", "k", "--"))


PLOT_LABELS = {"direction": "direction atan2(v, u) [deg] (90 = downwards)",
               "dudx": "du/dx [px/px] (horizontally adjacent valid pixels)",
               "dudy": "du/dy [px/px] (vertically adjacent valid pixels)",
               "magnitude": "flow magnitude [px]"}


def _plot_hist(ax, acc: StatsAccumulator, name: str, sources=PLOT_SOURCES) -> None:
    b = FLOW_BINS[name]
    scale = 180 / math.pi if name == "direction" else 1.0
    edges = b.edges * scale
    for src, label, colour, style in sources:
        h = acc.flow[src].hist[name]
        if h.n == 0:
            continue
        frac = h.counts / h.n
        ax.stairs(np.where(frac > 0, frac, np.nan), edges, color=colour, linestyle=style,
                  label=f"{label} (n={h.n})")
    ax.set_yscale("log")
    ax.set_xlabel(PLOT_LABELS[name])
    ax.set_ylabel("fraction of pixels per bin (log)" if name in ("direction", "magnitude")
                  else "fraction of pixel pairs per bin (log)")
    if name == "direction":
        ax.set_xlim(edges[0], edges[-1])
    if name in ("dudx", "dudy"):
        ax.set_xlim(-2, 2)
    if name == "magnitude":
        top = max([acc.flow[s].hist[name].bins.edges[np.nonzero(acc.flow[s].hist[name].counts)[0].max() + 1]
                   for s, *_ in sources if acc.flow[s].hist[name].n] or [10.0])
        ax.set_xlim(0, min(512, top * 1.05))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)


def _save(fig, path: Path) -> None:
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    write_bytes(path, buf.getvalue())


def plot_report(acc: StatsAccumulator, out) -> list[Path]:
    """PNGs under ``out``: fig4.png (direction and du/dx, ours vs KITTI, the paper's Fig. 4 style),
    one per histogram (``{name}.png``) and occlusion.png; returns the paths written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    written = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    fig4 = (("full", "ours: standard flow", "C0", "-"), ("amodal", "ours: amodal M0..M7", "C1", "-"),
            ("kitti", "KITTI flow_occ", "k", "--"))
    _plot_hist(axes[0], acc, "direction", fig4)
    _plot_hist(axes[1], acc, "dudx", fig4)
    fig.tight_layout()
    _save(fig, out / "fig4.png")
    plt.close(fig)
    written.append(out / "fig4.png")
    for name in FLOW_BINS:
        fig, ax = plt.subplots(figsize=(6.5, 4))
        _plot_hist(ax, acc, name)
        fig.tight_layout()
        _save(fig, out / f"{name}.png")
        plt.close(fig)
        written.append(out / f"{name}.png")

    occ = acc.occlusion
    lv = np.arange(NUM_LEVELS)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    axes[0, 0].bar(lv[1:], occ.objects_per_level[1:], color="C1")
    axes[0, 0].set(xlabel="occlusion level", ylabel="objects", title="objects per level")
    axes[0, 1].bar(lv - 0.2, occ.mask_pixels, width=0.4, label="mask (amodal)", color="C0")
    axes[0, 1].bar(lv + 0.2, occ.occluded_pixels, width=0.4, label="occluded (mask & !visible)", color="C3")
    axes[0, 1].set(xlabel="level (0 = M0 background)", ylabel="pixels", title="pixels per level")
    axes[0, 1].set_yscale("log")
    axes[0, 1].legend(fontsize=7)
    ob = OCCLUDED_FRACTION_BINS
    axes[1, 0].stairs(occ.occluded_fraction.counts, ob.edges, fill=True, color="C3")
    axes[1, 0].set(xlabel="occluded fraction of the object", ylabel="objects",
                   title=f"occluded fraction per object ({occ.unoccluded_objects} unoccluded)")
    axes[1, 1].bar(lv, occ.deepest_level, color="C2")
    axes[1, 1].set(xlabel="deepest object level in the sample", ylabel="samples", title="levels per frame")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    _save(fig, out / "occlusion.png")
    plt.close(fig)
    written.append(out / "occlusion.png")
    return written


def run_stats(data, out, *, kitti=None, direction: str = "forward", n_jobs: int = 1,
              progress: Callable[[str, Iterable], Iterable] | None = None) -> dict:
    """``asdflow-gt stats``: count the samples of ``data`` (through :func:`asdflow_gt.dataset.iter_samples`)
    and the KITTI PNGs of ``kitti``, write ``out/stats.json`` and the PNGs; returns the document.

    ``progress(label, iterable)`` may wrap the sample and KITTI iterables (a progress bar). Nothing
    is written unless every input was read.
    """
    from .dataset import iter_samples
    wrap = progress or (lambda label, it: it)
    dirs = directions_of(direction)
    kitti_files = kitti_flow_files(kitti) if kitti is not None else []
    acc = StatsAccumulator()
    for d in dirs:
        acc = accumulate_samples(wrap(f"{d} samples", iter_samples(data, d)), n_jobs=n_jobs, acc=acc)
    if acc.occlusion.samples == 0:
        raise InputError(f"no {' or '.join(dirs)} samples found", data)
    if kitti_files:
        acc = accumulate_kitti(wrap("KITTI", kitti_files), acc=acc)
    doc = report(acc, data=str(data), kitti=None if kitti is None else str(kitti),
                 kitti_files=[p.name for p in kitti_files], direction=direction)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plot_report(acc, out)
    write_json(out / "stats.json", doc, inline_number_lists=True)
    log.info("stats of %d samples and %d KITTI files -> %s", acc.occlusion.samples, len(kitti_files), out)
    return doc
