"""The paper's non-learned baselines (Tab. I): amodal flow from the standard flow and amodal masks.

Every object's occluded region is filled from the standard flow of its visible region:

``mean``
    with the mean standard flow of the object's visible pixels;
``near-boundary``
    with the standard flow of the nearest visible pixel of the same object (Euclidean distance;
    ``scipy.ndimage.distance_transform_edt`` with ``return_indices``, once per object on its crop).

Visible pixels keep the standard flow. The background level M0 is one object covering the whole
frame, visible where no level's visible region lies. Only visible pixels whose standard flow is
defined (``full.valid``) are sources; an object with none keeps flow 0 on its occluded part and is
recorded in the summary.

Masks come from the ground truth (``M{n}.mask``, ``M{n}.visible``, objects = ``M{n}.instance``) or
from prediction-format files (``M{n}.mask`` > 0.5); for those, the visible part of level n is its
mask minus the masks of levels 1..n-1 (lower levels lie in front), and objects are the
8-connected components of each level's mask.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
from scipy import ndimage

from ..errors import InputError, require_dir
from ..sample import Sample
from .report import write_report
from .predictions import Prediction, prediction_path, read_prediction, write_prediction
from ..io import staged_replacement

__all__ = ["BaselineSummary", "LevelMasks", "METHODS", "SUMMARY", "baseline_layers", "fill_region",
           "gt_level_masks", "predicted_level_masks", "run_baseline"]

log = logging.getLogger(__name__)
METHODS = ("mean", "near-boundary")
SUMMARY = "baseline.json"   # written beside the predictions: method, masks, objects left unfilled


@dataclass(frozen=True)
class LevelMasks:
    """Masks of one level: ``mask`` and ``visible`` (H, W) bool; ``objects`` (H, W) int labels, 0 = none."""
    mask: np.ndarray
    visible: np.ndarray
    objects: np.ndarray


def fill_region(flow: np.ndarray, source: np.ndarray, target: np.ndarray, method: str) -> np.ndarray:
    """(h, w, 2) float32: ``flow`` with the ``target`` pixels not in ``source`` filled from ``source``.

    flow : (h, w, 2) float px; source, target : (h, w) bool. ``source`` must not be empty."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    out = np.where(source[..., None], flow, 0).astype(np.float32)
    fill = target & ~source
    if not fill.any():
        return out
    if method == "mean":
        out[fill] = flow[source].astype(np.float64).mean(axis=0).astype(np.float32)
    else:
        idx = ndimage.distance_transform_edt(~source, return_distances=False, return_indices=True)
        out[fill] = flow[idx[0][fill], idx[1][fill]]
    return out


def gt_level_masks(sample: Sample) -> dict:
    """``{n: LevelMasks}`` of the ground truth's object levels (objects = instance ids)."""
    out = {}
    for n in sample.levels:
        if n == 0:
            continue
        layer = sample.layer(f"M{n}")
        mask = layer["mask"] > 0
        ids = np.unique(layer["instance"][mask])
        lab = np.zeros(mask.shape, np.int64)
        lab[mask] = np.searchsorted(ids, layer["instance"][mask]) + 1
        out[n] = LevelMasks(mask=mask, visible=mask & (layer["visible"] > 0), objects=lab)
    return out


def predicted_level_masks(pred: Prediction) -> dict:
    """``{n: LevelMasks}`` from prediction-format masks (> 0.5); visible = mask minus lower levels."""
    out = {}
    in_front = np.zeros(pred.shape, bool)
    for n in sorted(pred.masks):
        mask = pred.masks[n] > 0.5
        lab, _ = ndimage.label(mask, structure=np.ones((3, 3), bool))
        out[n] = LevelMasks(mask=mask, visible=mask & ~in_front, objects=lab)
        in_front |= mask
    return out


def baseline_layers(full: np.ndarray, full_valid: np.ndarray, levels: dict, method: str):
    """Baseline flows of one frame.

    full : (H, W, 2) float32 standard flow px; full_valid : (H, W) bool; levels : ``{n: LevelMasks}``.
    Returns ``(flows {n: (H, W, 2) float32}, masks {n: (H, W) uint32}, unfilled)`` where ``unfilled``
    lists ``(level, object label, occluded pixels)`` of objects with an occluded part but no visible
    pixel of defined flow (level 0 = the background): their occluded part is left 0."""
    H, W = full_valid.shape
    flows, masks, unfilled = {}, {}, []
    hidden_bg = np.zeros((H, W), bool)
    for n in sorted(levels):
        lm = levels[n]
        hidden_bg |= lm.visible
        out = np.zeros((H, W, 2), np.float32)
        for k, crop in enumerate(ndimage.find_objects(lm.objects), start=1):
            if crop is None:
                continue
            obj = lm.objects[crop] == k
            src = obj & lm.visible[crop] & full_valid[crop]
            if not src.any():
                occluded = int(np.count_nonzero(obj & ~lm.visible[crop]))
                if occluded:
                    unfilled.append((n, k, occluded))
                vis = obj & lm.visible[crop]
                out[crop][vis] = full[crop][vis]
                continue
            filled = fill_region(full[crop], src, obj, method)
            vis = obj & lm.visible[crop]
            filled[vis] = full[crop][vis]
            out[crop][obj] = filled[obj]
        flows[n] = out
        masks[n] = lm.mask.astype(np.uint32)
    src = ~hidden_bg & full_valid
    if src.any():
        bg = fill_region(full, src, np.ones((H, W), bool), method)
        visible_bg = ~hidden_bg
        bg[visible_bg] = full[visible_bg]
    else:
        if hidden_bg.any():
            unfilled.append((0, 0, int(np.count_nonzero(hidden_bg))))
        bg = np.where(hidden_bg[..., None], 0, full).astype(np.float32)
    flows[0] = bg
    return dict(sorted(flows.items())), masks, unfilled


@dataclass(frozen=True)
class BaselineSummary:
    method: str
    masks: str
    samples: int
    objects: int
    unfilled: tuple   # (key, level, object label, occluded pixels)
    direction: str = "forward"

    def to_dict(self) -> dict:
        return {"method": self.method, "masks": self.masks, "direction": self.direction,
                "samples": self.samples, "objects": self.objects,
                "objects_without_visible_flow": [dict(zip(("key", "level", "object", "occluded_pixels"), u))
                                                 for u in self.unfilled]}

    def line(self) -> str:
        return (f"{self.method}: {self.samples} {self.direction} samples, {self.objects} objects, "
                f"{len(self.unfilled)} without a visible pixel of defined flow (filled with 0), masks {self.masks}")


#: the kind of output a baseline's predictions are (their ``.asdflow-output`` marker)
BASELINE_KIND = "baseline"


def _baseline_layout(out: Path) -> list[str]:
    """What a baseline output written before the marker existed does not account for: with its
    ``baseline.json``, any file but that one at the top, or a folder holding anything but
    prediction files; without it, everything."""
    names = sorted(p.name for p in out.iterdir())
    if not (out / SUMMARY).is_file():
        return names
    def ours(p: Path) -> bool:
        if p.name == SUMMARY:
            return True
        return p.is_dir() and not p.is_symlink() and all(
            q.is_dir() or (q.name.endswith(".flow.exr") and len(q.relative_to(p).parts) == 2) for q in p.rglob("*"))
    return [p.name for p in sorted(out.iterdir()) if not ours(p)]


def run_baseline(samples: Iterable[Sample], out, method: str, *, masks_root=None, direction: str = "forward",
                 data=None) -> BaselineSummary:
    """Write the ``method`` baseline's prediction of every sample under ``out`` (prediction format)
    and its summary ``out/baseline.json``.

    ``samples`` are the ground truth of one ``direction`` (backward predictions are written as
    ``{frame}.backward.flow.exr``). ``masks_root``: a prediction-format directory whose ``M{n}.mask``
    channels replace the ground truth's masks (a missing file for a key is an error); None =
    ground-truth masks. ``out`` must be new, empty or an earlier baseline output; everything is
    written to a temporary directory beside it, which replaces ``out`` only when complete (on an
    error nothing changes). ``data`` only names the data set in errors."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    if masks_root is not None:
        require_dir(masks_root, "mask")
    with staged_replacement(out, "output folder", kind=BASELINE_KIND, layout=_baseline_layout,
                            whose="an earlier baseline output") as tmp:
        return _write_baseline(samples, tmp, method, masks_root=masks_root, direction=direction, data=data)


def _write_baseline(samples, out: Path, method: str, *, masks_root, direction: str, data) -> BaselineSummary:
    n, n_obj, unfilled = 0, 0, []
    for sample in samples:
        if sample.direction != direction:
            raise InputError(f"sample {sample.key} is {sample.direction}, expected {direction}", data)
        if masks_root is None:
            levels = gt_level_masks(sample)
        else:
            p = prediction_path(masks_root, sample.key, direction)
            if not p.is_file():
                raise InputError(f"no mask file for ground-truth sample {sample.key}", p)
            pred = read_prediction(p, sample.key, masks_only=True, shape=sample.shape)
            if tuple(pred.shape) != tuple(sample.shape):
                raise InputError(f"masks are {pred.shape}, ground truth {sample.key} is {sample.shape}", p)
            levels = predicted_level_masks(pred)
        full = sample.flow("full")
        flows, masks, unf = baseline_layers(full, sample.channels["full.valid"] > 0, levels, method)
        n_obj += sum(int(lm.objects.max()) for lm in levels.values())
        unfilled.extend((sample.key, *u) for u in unf)
        for u in unf:
            log.info("%s: level %d object %d has no visible pixel of defined flow; occluded part left 0",
                     sample.key, u[0], u[1])
        write_prediction(out, sample.key, full=full, flows=flows, masks=masks, direction=direction)
        n += 1
    if n == 0:
        from ..dataset.reader import no_samples_error
        raise no_samples_error(data, direction, f"no {direction} ground-truth samples found")
    summary = BaselineSummary(method=method, masks="gt" if masks_root is None else str(masks_root),
                              samples=n, objects=n_obj, unfilled=tuple(unfilled), direction=direction)
    write_report(summary.to_dict(), out / SUMMARY)
    return summary
