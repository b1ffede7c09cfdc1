"""Panoptic tracking metrics PQ, TQ and PAT, following the nuScenes devkit
(``nuscenes/eval/panoptic/panoptic_track_evaluator.py``, ``PanopticTrackingEval.get_pat``; PAT is
from Panoptic nuScenes, Fong et al. 2021), with image pixels in place of lidar points.

Per frame, ground truth and prediction are label images (H, W) of instance / track ids (0 = none,
each pixel one label) with a class per id. An id's segment is all its pixels; segments with fewer
than ``min_pixels`` pixels take no part as ground truth (no FN, no track frame) or as unmatched
prediction (no FP), the devkit's ``min_points``. A prediction p and a ground truth g *match* in a
frame when IoU(p, g) > 0.5 (unique, since segments of a label image do not overlap).

* **PQ** (Kirillov et al.): per class c, matching only segments of class c,
  PQ_c = sum IoU(TP) / (|TP| + |FP|/2 + |FN|/2); PQ is the mean over classes. *Deviation:* the
  devkit averages over every class of its fixed list; here the classes averaged are those with at
  least one TP, FP or FN (a class absent from both would count 0).
* **TQ**: per ground-truth track g (one (scene, class, instance id), its frames are those where it
  has >= min_pixels pixels, L of them), class-agnostic matching gives per frame the matched track
  id or none. For each predicted id p matched to g: TPA = frames g matched p, FPA = frames p
  appears (>= min_pixels) minus TPA, FNA = L - TPA.
  AQ(g) = (1/L) sum_p TPA^2 / (TPA + FPA + FNA).
  IS(g) = 1 - ids / (L - 1) (1 when L = 1), where a frame after the first is an id switch when
  its matched id differs from the previous frame's or the previous frame had no match (the
  devkit's rule: a missed frame costs the switch into and the switch out of it).
  TQ(g) = sqrt(AQ(g) IS(g)); TQ = mean over all ground-truth tracks of all scenes.
* **PAT** = 2 PQ TQ / (PQ + TQ) (0 when both are 0).

Results are fractions in [0, 1]; sums in float64.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ClassScore", "PanopticTrackingEval", "TP_IOU", "TrackScore", "TrackingResult", "track_score"]

TP_IOU = 0.5
_OFFSET = np.uint64(2 ** 32)


@dataclass(frozen=True)
class TrackScore:
    """One ground-truth track: ``length`` frames, association quality, id-switch score."""
    scene: str
    instance_id: int
    class_id: int
    length: int
    id_switches: int
    AQ: float
    IS: float

    @property
    def TQ(self) -> float:
        return float(np.sqrt(self.AQ * self.IS))


@dataclass(frozen=True)
class ClassScore:
    class_id: int
    tp: int
    fp: int
    fn: int
    iou_sum: float

    @property
    def SQ(self) -> float:
        return self.iou_sum / self.tp if self.tp else 0.0

    @property
    def RQ(self) -> float:
        d = self.tp + 0.5 * self.fp + 0.5 * self.fn
        return self.tp / d if d else 0.0

    @property
    def PQ(self) -> float:
        return self.SQ * self.RQ


def _mean(items, attr: str) -> float:
    """Mean of one score over classes or tracks (0 when there are none)."""
    return float(np.mean([getattr(x, attr) for x in items])) if items else 0.0


@dataclass(frozen=True)
class TrackingResult:
    """PQ, TQ, PAT (fractions) with their parts."""
    classes: tuple            # ClassScore per class, sorted by class id
    tracks: tuple             # TrackScore per ground-truth track, sorted by (scene, class, id)

    @property
    def PQ(self) -> float:
        return _mean(self.classes, "PQ")

    @property
    def SQ(self) -> float:
        return _mean(self.classes, "SQ")

    @property
    def RQ(self) -> float:
        return _mean(self.classes, "RQ")

    @property
    def TQ(self) -> float:
        return _mean(self.tracks, "TQ")

    @property
    def AQ(self) -> float:
        return _mean(self.tracks, "AQ")

    @property
    def IS(self) -> float:
        return _mean(self.tracks, "IS")

    @property
    def PAT(self) -> float:
        pq, tq = self.PQ, self.TQ
        return 2 * pq * tq / (pq + tq) if pq + tq > 0 else 0.0

    @property
    def id_switches(self) -> int:
        return sum(t.id_switches for t in self.tracks)

    def to_dict(self, *, percent: bool = True, digits: int = 4) -> dict:
        """Plain JSON: headline numbers (percent by default), counts, per class and per track."""
        s = 100.0 if percent else 1.0
        r = lambda x: round(float(x) * s, digits)
        return {
            "PQ": r(self.PQ), "SQ": r(self.SQ), "RQ": r(self.RQ), "TQ": r(self.TQ), "AQ": r(self.AQ),
            "IS": r(self.IS), "PAT": r(self.PAT),
            "tp": sum(c.tp for c in self.classes), "fp": sum(c.fp for c in self.classes),
            "fn": sum(c.fn for c in self.classes), "gt_tracks": len(self.tracks),
            "id_switches": self.id_switches,
            "per_class": {str(c.class_id): {"PQ": r(c.PQ), "SQ": r(c.SQ), "RQ": r(c.RQ), "tp": c.tp,
                                            "fp": c.fp, "fn": c.fn} for c in self.classes},
            "tracks": [{"scene": t.scene, "instance_id": t.instance_id, "class_id": t.class_id,
                        "length": t.length, "id_switches": t.id_switches, "AQ": r(t.AQ), "IS": r(t.IS),
                        "TQ": r(t.TQ)} for t in self.tracks],
        }


def _segments(labels: np.ndarray):
    ids, counts = np.unique(labels[labels > 0], return_counts=True)
    return dict(zip(ids.tolist(), counts.tolist()))


def _check_labels(name: str, a: np.ndarray, shape=None) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 2 or not np.issubdtype(a.dtype, np.integer) or (a.size and a.min() < 0):
        raise ValueError(f"{name}: expected (H, W) non-negative integer ids, got {a.shape} {a.dtype}")
    if shape is not None and a.shape != shape:
        raise ValueError(f"{name}: shape {a.shape} differs from ground truth {shape}")
    return a.astype(np.uint64)


@dataclass
class PanopticTrackingEval:
    """Accumulates frames in order (per scene) and scores them (see the module docstring)."""
    min_pixels: int = 10
    _classes: dict = field(default_factory=lambda: defaultdict(lambda: [0, 0, 0, 0.0]))
    _track_ids: dict = field(default_factory=lambda: defaultdict(list))   # (scene, cls, g) -> [p or 0]
    _pred_frames: dict = field(default_factory=lambda: defaultdict(int))  # (scene, p) -> frames

    def add_frame(self, scene: str, gt_labels: np.ndarray, gt_classes: dict, pred_labels: np.ndarray,
                  pred_classes: dict) -> None:
        """One frame of ``scene``. gt_labels / pred_labels: (H, W) integer ids, 0 = none;
        gt_classes / pred_classes: id -> class id for every id present."""
        gt = _check_labels("ground truth", gt_labels)
        pr = _check_labels("prediction", pred_labels, gt.shape)
        g_area, p_area = _segments(gt), _segments(pr)
        for name, area, cls in (("ground truth", g_area, gt_classes), ("prediction", p_area, pred_classes)):
            missing = sorted(set(area) - set(int(k) for k in cls))
            if missing:
                raise ValueError(f"{name} ids {missing} have no class")
        both = (gt > 0) & (pr > 0)
        combo, inter = np.unique(gt[both] * _OFFSET + pr[both], return_counts=True)
        pairs = []   # (g, p, iou) with iou > 0.5
        for key, n in zip(combo.tolist(), inter.tolist()):
            g, p = key // 2 ** 32, key % 2 ** 32
            iou = n / (g_area[g] + p_area[p] - n)
            if iou > TP_IOU:
                pairs.append((g, p, iou))
        big_g = {g for g, a in g_area.items() if a >= self.min_pixels}
        big_p = {p for p, a in p_area.items() if a >= self.min_pixels}
        # PQ: matches within a class
        gcls = {g: int(gt_classes[g]) for g in g_area}
        pcls = {p: int(pred_classes[p]) for p in p_area}
        tp_g, tp_p = set(), set()
        for g, p, iou in pairs:
            if gcls[g] == pcls[p]:
                acc = self._classes[gcls[g]]
                acc[0] += 1
                acc[3] += iou
                tp_g.add(g)
                tp_p.add(p)
        for g in big_g - tp_g:
            self._classes[gcls[g]][2] += 1
        for p in big_p - tp_p:
            self._classes[pcls[p]][1] += 1
        # TQ: class-agnostic matches, per ground-truth track frame
        matched = {g: p for g, p, _ in pairs}
        for g in sorted(big_g):
            self._track_ids[(scene, gcls[g], g)].append(matched.get(g, 0))
        for p in big_p:
            self._pred_frames[(scene, p)] += 1

    def result(self) -> TrackingResult:
        classes = tuple(ClassScore(c, a[0], a[1], a[2], float(a[3]))
                        for c, a in sorted(self._classes.items()) if a[0] + a[1] + a[2] > 0)
        tracks = tuple(track_score(scene, g, cls, ids, self._pred_frames)
                       for (scene, cls, g), ids in sorted(self._track_ids.items()))
        return TrackingResult(classes, tracks)


def track_score(scene: str, instance_id: int, class_id: int, matched_ids: list, pred_frames: dict) -> TrackScore:
    """AQ and IS of one ground-truth track from its per-frame matched prediction ids (0 = no match)
    and ``pred_frames[(scene, p)]``, the frames each prediction id appears in."""
    L = len(matched_ids)
    ids = np.asarray(matched_ids, np.int64)
    aq = 0.0
    for p in np.unique(ids[ids > 0]).tolist():
        tpa = int(np.sum(ids == p))
        fpa = max(pred_frames.get((scene, p), tpa) - tpa, 0)
        aq += tpa * tpa / float(L + fpa)
    aq /= L
    switches = sum(1 for prev, cur in zip(matched_ids[:-1], matched_ids[1:]) if cur != prev or prev == 0)
    is_ = 1.0 - switches / (L - 1) if L > 1 else 1.0
    return TrackScore(scene, int(instance_id), int(class_id), L, switches, aq, is_)
