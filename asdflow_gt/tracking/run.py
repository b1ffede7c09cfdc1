"""Mask-propagation tracking (Modal-MaskProp vs Amodal-MaskProp) over sample data, and its report.

Per (sequence, camera), frames in order, each frame's detections (:mod:`.degrade`) get track ids:

1. every live track's mask at t is propagated to t+1 (:func:`.propagate.warp_mask`) with the flow
   of sample t: **modal** warps the visible mask with the standard flow ``full`` (valid where
   ``full.valid``); **amodal** warps the amodal mask with the amodal layer M_n (n >= 1) that
   overlaps it most (:func:`amodal_layer`: highest IoU with the layer's object under the mask),
   valid where that layer's ``valid``; a mask that overlaps no object layer (an object without a
   level, e.g. dropped beyond level 7, or a spurious detection) is warped with ``full``, which
   holds its own motion at its visible pixels (M0 would move it with the static world);
2. IoU of propagated masks and the detections at t+1 (visible masks for modal, amodal masks for
   amodal), Hungarian assignment (:func:`.matching.match`, IoU > ``min_iou``, default 0.5);
3. matched detections inherit the track id, unmatched detections start new ids (1, 2, ... per
   sequence and camera); an unmatched track survives ``max_age`` frames (default 0: it ends),
   coasting at constant velocity (the mean displacement of its last warp).

Modal-MaskProp ignores detections with an empty visible mask. The predicted panoptic image of a
frame paints every detection's visible mask with its track id (in detection order: a pixel two
degraded masks claim goes to the later one) and is scored against ``full.instance`` with
:class:`.metrics.PanopticTrackingEval`. Both methods see the same (degraded) detections.
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import staged_output
from ..io.jsonio import write_json
from ..sample import Sample
from .degrade import DegradeOptions, Detection, degrade, gt_detections, object_classes
from .matching import MIN_IOU, iou_matrix, match
from .metrics import PanopticTrackingEval
from .pictures import IdTile, picture_scale, row_band, write_picture
from .propagate import BoxMask, shift_mask, warp_mask

__all__ = ["METHODS", "MaskPropTracker", "NoSamplesToTrack", "REPORT_FORMAT", "TrackOptions", "amodal_layer",
           "propagate", "track_samples", "write_report"]

log = logging.getLogger(__name__)
METHODS = ("modal", "amodal")
REPORT_FORMAT = "asdflow-track-report/1"



class NoSamplesToTrack(InputError):
    """:func:`track_samples` was given no samples (the command line says where and why)."""

@dataclass(frozen=True)
class TrackOptions:
    """Tracker and metric settings. ``degrade`` None = perfect ground-truth detections."""
    min_iou: float = MIN_IOU
    max_age: int = 0
    close: int = 1
    min_pixels: int = 10
    degrade: DegradeOptions | None = None
    seed: int = 0

    def __post_init__(self):
        if not 0.0 <= self.min_iou < 1.0:
            raise ValueError(f"min_iou must be in [0, 1), got {self.min_iou}")
        if self.max_age < 0 or self.close < 0 or self.min_pixels < 1:
            raise ValueError("max_age and close must be >= 0, min_pixels >= 1")


@dataclass
class _Track:
    track_id: int
    mask: BoxMask                 # at the previous frame (detection mask, or coasted prediction)
    age: int = 0                  # frames since the last matched detection
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))


def amodal_layer(sample: Sample, mask: BoxMask) -> str:
    """The object layer ('M1'..) that overlaps ``mask`` most, 'full' if none does.

    A layer's overlap is the IoU of ``mask`` with the layer's object covering most of it (object
    areas from meta.json ``amodal_pixels``): a raw pixel count would not tell a hidden object
    from the large occluder in front of it, whose amodal mask contains it. Ties: the lower level.
    No object layer under the mask means the mask is background or an object without a level
    (dropped beyond the last level): the standard flow ``full`` moves both as they move, M0 would
    move an unlevelled object with the static world."""
    best, name = 0.0, "full"
    win = mask.window
    area = mask.area
    sizes = {int(o["instance_id"]): int(o["amodal_pixels"]) for o in sample.meta.get("objects", [])}
    for n in sample.levels:
        if n == 0:
            continue
        inst = sample.channels[f"M{n}.instance"][win][mask.bits]
        inst = inst[inst > 0]
        if inst.size == 0:
            continue
        ids, counts = np.unique(inst, return_counts=True)
        k = int(np.argmax(counts))
        inter = int(counts[k])
        iou = inter / (area + max(sizes.get(int(ids[k]), inter), inter) - inter)
        if iou > best:
            best, name = iou, f"M{n}"
    return name


def propagate(sample: Sample, mask: BoxMask, method: str, *, close: int = 1,
              fields: dict | None = None) -> tuple[BoxMask, np.ndarray]:
    """``mask`` at frame t of ``sample`` warped to t+1 by ``method`` ('modal' | 'amodal').
    ``fields``: a dict kept per sample that caches each layer's (H, W, 2) flow."""
    layer = "full" if method == "modal" else amodal_layer(sample, mask)
    fields = {} if fields is None else fields
    if layer not in fields:
        fields[layer] = sample.flow(layer)
    return warp_mask(mask, fields[layer], sample.channels[f"{layer}.valid"], close=close)


class MaskPropTracker:
    """Online tracker of one (sequence, camera); call :meth:`step` once per frame, in order."""

    def __init__(self, method: str, *, min_iou: float = MIN_IOU, max_age: int = 0, close: int = 1):
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        self.method, self.min_iou, self.max_age, self.close = method, min_iou, max_age, close
        self.tracks: list[_Track] = []
        self.prev: Sample | None = None
        self.next_id = 1

    def _mask(self, d: Detection) -> BoxMask:
        return d.visible if self.method == "modal" else d.amodal

    def step(self, sample: Sample, detections: list[Detection]) -> list[int]:
        """Track ids for ``detections`` of ``sample``'s frame (0 for a detection the method cannot
        use: an empty visible mask in modal mode)."""
        usable = [i for i, d in enumerate(detections) if not self._mask(d).is_empty]
        predicted, moved = [], []
        fields: dict = {}
        for tr in self.tracks:
            if tr.age == 0:
                m, v = propagate(self.prev, tr.mask, self.method, close=self.close, fields=fields)
            else:
                m, v = shift_mask(tr.mask, tr.velocity, close=self.close), tr.velocity
            predicted.append(m)
            moved.append(v)
        iou = iou_matrix(predicted, [self._mask(detections[i]) for i in usable])
        pairs = match(iou, min_iou=self.min_iou)
        ids = [0] * len(detections)
        taken = set()
        new_tracks = []
        for ti, dj in pairs:
            tr = self.tracks[ti]
            ids[usable[dj]] = tr.track_id
            taken.add(ti)
            new_tracks.append(_Track(tr.track_id, self._mask(detections[usable[dj]]), 0, moved[ti]))
        matched = {usable[dj] for _, dj in pairs}
        for i in usable:
            if i not in matched:
                ids[i] = self.next_id
                new_tracks.append(_Track(self.next_id, self._mask(detections[i])))
                self.next_id += 1
        for ti, tr in enumerate(self.tracks):
            if ti not in taken and tr.age < self.max_age and not predicted[ti].is_empty:
                new_tracks.append(_Track(tr.track_id, predicted[ti], tr.age + 1, moved[ti]))
        self.tracks = new_tracks
        self.prev = sample
        return ids


def _panoptic_image(detections: list[Detection], ids: list[int], shape) -> tuple[np.ndarray, dict]:
    """(H, W) uint32 track-id image painting each detection's visible mask, and id -> class."""
    out = np.zeros(shape, np.uint32)
    classes = {}
    for d, tid in zip(detections, ids):
        if tid and not d.visible.is_empty:
            out[d.visible.window][d.visible.bits] = tid
            classes[tid] = d.class_id
    present = set(np.unique(out).tolist()) - {0}
    return out, {k: v for k, v in classes.items() if k in present}


def _box(mask: BoxMask):
    """(x0, y0, x1, y1) bounding box (exclusive ends) of a non-empty mask, None for an empty one."""
    if mask.is_empty:
        return None
    rs, cs = mask.window
    return cs.start, rs.start, cs.stop, rs.stop


def _boxes(masks: dict, ids) -> tuple:
    """Boxes of ``masks[i]`` (BoxMask) for the ids in ``ids`` that have a non-empty mask."""
    boxes = (_box(masks[i]) for i in sorted(ids) if i in masks)
    return tuple(b for b in boxes if b is not None)


class _PictureRows:
    """Rows of one (sequence, camera) picture, and the ids seen so far (to mark new ones)."""

    def __init__(self, with_rgb: bool):
        self.with_rgb = with_rgb
        self.rows: list = []
        self.names: list = []
        self.seen = {"gt": set(), **{m: set() for m in METHODS}}
        self.boxes: list = []       # every ground-truth amodal and detected mask: the row band

    def add(self, sample: Sample, gt_dets: list, labels: dict, per_method: dict) -> None:
        """labels: column -> (H, W) ids; per_method: method -> (detections, track ids)."""
        first = not self.rows
        row = []
        if self.with_rgb:
            row.append(sample.rgb if sample.rgb is not None else np.zeros(sample.shape + (3,), np.uint8))
        boxes = (_box(d.amodal) for d in gt_dets + per_method["amodal"][0])
        self.boxes += [b for b in boxes if b is not None]
        gt_masks = {d.instance_id: d.visible for d in gt_dets if not d.visible.is_empty}
        new = set(gt_masks) - self.seen["gt"]
        self.seen["gt"] |= set(gt_masks)
        row.append(IdTile(labels["gt"], () if first else _boxes(gt_masks, new)))
        for m in METHODS:
            dets, ids = per_method[m]
            masks = {tid: (d.visible if m == "modal" else d.amodal) for d, tid in zip(dets, ids) if tid}
            new = set(masks) - self.seen[m]
            self.seen[m] |= set(masks)
            outlines = tuple(sorted(masks.items())) if m == "amodal" else ()
            row.append(IdTile(labels[m], () if first else _boxes(masks, new), outlines))
        self.rows.append(row)
        self.names.append(sample.frame)


def track_samples(samples, *, options: TrackOptions = TrackOptions(), progress=None, pictures=None) -> dict:
    """Run both methods (Modal- and Amodal-MaskProp) over ``samples`` and score them.

    Parameters
    ----------
    samples : iterable of Sample
        Forward samples grouped by (sequence, camera), frames in order within each group (key order,
        as :func:`asdflow_gt.dataset.iter_samples` yields them); each frame's ``full.instance``
        (H, W) uint32 ids and meta.json objects are the ground truth.
    options : TrackOptions
        Tracker, degradation and metric settings.
    progress : callable ``(n_done)``, optional
        Called after each sample.
    pictures : path, optional
        A folder for one PNG per (sequence, camera) (see :mod:`.pictures`); the pictures are staged
        and moved there only when the whole run succeeded.

    Returns
    -------
    dict
        The report (:data:`REPORT_FORMAT`): ``scenes`` ('sequence/camera' in order), ``frames``,
        ``options``, per method ('modal', 'amodal') PQ, SQ, RQ, TQ, AQ, IS, PAT in percent with their
        counts, per class and per track, and ``amodal_minus_modal``.

    Raises
    ------
    InputError
        A backward sample, a (sequence, camera) whose samples are not contiguous, a gap in the frames,
        a change of image size, no samples, or no ground-truth object of ``options.min_pixels`` pixels.
    """
    if pictures is None:
        return _track_samples(samples, options=options, progress=progress, pictures=None)
    with staged_output(pictures, "picture folder") as stage:
        return _track_samples(samples, options=options, progress=progress, pictures=stage)


@dataclass
class _Scene:
    """The (sequence, camera) being tracked: one tracker per method, its last sample, its picture."""
    name: str
    trackers: dict              # method -> MaskPropTracker
    rows: _PictureRows
    last: Sample | None = None


def _start_scene(name: str, sample: Sample, options: TrackOptions) -> _Scene:
    trackers = {m: MaskPropTracker(m, min_iou=options.min_iou, max_age=options.max_age, close=options.close)
                for m in METHODS}
    return _Scene(name, trackers, _PictureRows(sample.rgb is not None))


def _check_continues(last: Sample, sample: Sample) -> None:
    """``sample`` must be the frame after ``last`` (its target frame) with the same image size."""
    if last.meta.get("frame_target") != sample.frame:
        raise InputError(f"sample follows frame {last.frame} whose target frame is "
                         f"{last.meta.get('frame_target')!r}: the sequence has a gap", sample.key)
    if sample.shape != last.shape:
        raise InputError(f"image size {sample.shape} differs from the previous frame's {last.shape}", sample.key)


def _detections(sample: Sample, options: TrackOptions) -> tuple[list[Detection], list[Detection]]:
    """The ground-truth detections of ``sample`` and those the trackers see (degraded, if asked)."""
    gt_dets = gt_detections(sample)
    if options.degrade is None:
        return gt_dets, gt_dets
    return gt_dets, degrade(gt_dets, sample.shape, key=sample.key, seed=options.seed, options=options.degrade)


def _track_frame(scene: _Scene, sample: Sample, dets: list[Detection], evals: dict) -> tuple[dict, dict]:
    """Both methods on one frame, each scored into ``evals[method]``. Returns the label images
    ``{'gt' | method: (H, W) ids}`` and ``{method: (detections, track ids)}``."""
    gt = sample.channels["full.instance"]
    gt_cls = object_classes(sample)
    labels, per_method = {"gt": gt}, {}
    for m in METHODS:
        ids = scene.trackers[m].step(sample, dets)
        pred, pred_cls = _panoptic_image(dets, ids, sample.shape)
        evals[m].add_frame(scene.name, gt, gt_cls, pred, pred_cls)
        labels[m], per_method[m] = pred, (dets, ids)
    return labels, per_method


def _write_scene_picture(folder, scene: _Scene, evals: dict) -> None:
    """The picture of a finished scene, its columns headed with each method's TQ on it."""
    rows = scene.rows
    if not rows.rows:
        return
    names = (["rgb"] if rows.with_rgb else []) + ["ground truth"]
    for m in METHODS:
        tq = [t.TQ for t in evals[m].result().tracks if t.scene == scene.name]
        names.append(f"{m}  TQ {100 * np.mean(tq):.1f}" if tq else m)
    path = Path(folder) / f"{scene.name.replace('/', '_')}.png"
    H, W = rows.rows[0][-1].labels.shape
    band = row_band(rows.boxes, H)
    scale = picture_scale(W)
    names[0] += f"  (rows {band[0]}-{band[1] - 1}" + (f", x{scale})" if scale > 1 else ")")
    write_picture(rows.rows, path, names, rows.names, band=band, scale=scale)


def _report(evals: dict, scenes: list[str], frames: int, options: TrackOptions) -> dict:
    results = {m: evals[m].result() for m in METHODS}
    if not results["modal"].tracks:
        raise InputError(f"no ground-truth object has at least {options.min_pixels} visible pixel(s) in any frame: "
                         f"nothing to score", param="min_pixels")
    report = {"format": REPORT_FORMAT, "scenes": scenes, "frames": frames,
              "options": dataclasses.asdict(options)}
    for m in METHODS:
        report[m] = results[m].to_dict()
    report["amodal_minus_modal"] = {k: round(report["amodal"][k] - report["modal"][k], 4)
                                    for k in ("PQ", "TQ", "PAT", "AQ", "IS")}
    log.info("modal PAT %.2f, amodal PAT %.2f over %d frames", report["modal"]["PAT"], report["amodal"]["PAT"], frames)
    return report


def _track_samples(samples, *, options: TrackOptions, progress, pictures) -> dict:
    evals = {m: PanopticTrackingEval(min_pixels=options.min_pixels) for m in METHODS}
    scenes: list[str] = []
    scene: _Scene | None = None
    frames = 0
    for sample in samples:
        if sample.direction != "forward":
            raise InputError("tracking needs forward samples", sample.key)
        name = f"{sample.sequence}/{sample.camera}"
        if scene is None or name != scene.name:
            if name in scenes:
                raise InputError(f"samples of {name} are not contiguous (key order)", sample.key)
            if scene is not None and pictures is not None:
                _write_scene_picture(pictures, scene, evals)
            scene = _start_scene(name, sample, options)
            scenes.append(name)
        else:
            _check_continues(scene.last, sample)
        gt_dets, dets = _detections(sample, options)
        labels, per_method = _track_frame(scene, sample, dets, evals)
        if pictures is not None:
            scene.rows.add(sample, gt_dets, labels, per_method)
        scene.last = sample
        frames += 1
        if progress:
            progress(frames)
    if scene is not None and pictures is not None:
        _write_scene_picture(pictures, scene, evals)
    if not frames:
        raise NoSamplesToTrack("no samples to track")
    return _report(evals, scenes, frames, options)


def write_report(report: dict, path) -> Path:
    """Write the report as canonical JSON (sorted keys) via a temporary name."""
    return write_json(path, report)
