"""Streaming histograms on fixed bins: one quantity (:class:`Histogram`), the four flow histograms
of one source (:class:`FlowStats`), the occlusion structure of our samples (:class:`OcclusionStats`)
and everything ``asdflow-gt stats`` counts (:class:`StatsAccumulator`).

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
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..sample import Sample
from ..schema import NUM_LEVELS

__all__ = ["Bins", "DIRECTION_BINS", "DUDX_BINS", "DUDY_BINS", "FLOW_BINS", "FlowStats", "Histogram",
           "MAGNITUDE_BINS", "OCCLUDED_FRACTION_BINS", "OURS", "OcclusionStats", "SOURCES", "StatsAccumulator"]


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

    def count(self, values: np.ndarray) -> np.ndarray:
        """How many of ``values`` fall in each cell.

        Parameters
        ----------
        values : ndarray, any shape, float (unit of the bins)

        Returns
        -------
        ndarray, shape (n + 2,), int64
            [below, bin 0 .. bin n-1, above]; a circular quantity is wrapped (below = above = 0).
        """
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
    """Accumulator of one quantity on fixed bins: ``cells`` (n + 2,) int64 = [below, counts, above]
    (the counts of :meth:`Bins.count`, summed)."""

    def __init__(self, bins: Bins, cells: np.ndarray | None = None):
        self.bins = bins
        self.cells = np.zeros(bins.n + 2, np.int64) if cells is None else np.asarray(cells, np.int64).copy()
        if self.cells.shape != (bins.n + 2,):
            raise ValueError(f"histogram {bins.name}: expected {bins.n + 2} cells, got {self.cells.shape}")

    def add(self, values: np.ndarray) -> None:
        """Count ``values`` (in place)."""
        if np.size(values):
            self.cells += self.bins.count(values)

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
        for layer in ["full"] + [f"M{n}" for n in sample.levels]:
            valid = ch[f"{layer}.valid"] > 0
            bad = int(np.count_nonzero(~np.isfinite(ch[f"{layer}.u"][valid]))
                      + np.count_nonzero(~np.isfinite(ch[f"{layer}.v"][valid])))
            if bad:       # the format's flow is finite (asdflow-gt verify says the same)
                raise InputError(f"{layer}.u / {layer}.v hold {bad} non-finite value(s) where valid", sample.key)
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
