"""AFQ of a prediction directory against ground-truth samples: matching by key, report, table."""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from ..errors import InputError
from ..io.jsonio import write_json
from ..sample import Sample
from .afq import FULL, NOT_PENALISED, AFQResult, add_sums, check_protocol, frame_sums, summarise
from .predictions import FILE_ENDS, Prediction, find_predictions, read_prediction

log = logging.getLogger(__name__)


def sample_sums(sample: Sample, pred: Prediction, *, protocol: str = "reference") -> dict:
    """``frame_sums`` of one ground-truth sample and its prediction."""
    if tuple(pred.shape) != tuple(sample.shape):
        raise InputError(f"prediction is {pred.shape[1]}x{pred.shape[0]} (W x H), ground truth "
                         f"{sample.key} is {sample.shape[1]}x{sample.shape[0]}", pred.path)
    gt_flows = {n: sample.flow(f"M{n}") for n in sample.levels}
    gt_masks = {n: sample.channels[f"M{n}.mask"] for n in sample.levels}
    return frame_sums(gt_flows, gt_masks, pred.flows, pred.masks, gt_full=sample.flow("full"),
                      pred_full=pred.full, gt_full_valid=sample.channels["full.valid"], protocol=protocol)


@dataclass(frozen=True)
class Evaluation:
    """Result of :func:`evaluate_predictions`: the figures, which direction was evaluated, and which
    keys had no prediction (``missing``) or no ground truth (``extra``)."""
    result: AFQResult
    ground_truth: int
    evaluated: int
    missing: tuple
    extra: tuple
    direction: str = "forward"


def evaluate_predictions(samples: Iterable[Sample], pred_root, *, protocol: str = "reference",
                         direction: str = "forward", gt=None) -> Evaluation:
    """AFQ of the ``direction`` predictions under ``pred_root`` (``{key}.flow.exr``, or
    ``{key}.backward.flow.exr`` for 'backward') for the ground-truth ``samples`` of that direction.

    Predictions are matched by key; a ground-truth sample without a prediction is listed in
    ``missing`` and left out of the figures, a prediction without ground truth in ``extra``. A sample
    of the other direction is an error; ``gt`` (the data set's path) only names it in errors."""
    check_protocol(protocol)
    preds = find_predictions(pred_root, direction)
    total, seen, missing = {}, set(), []
    n_gt = 0
    for sample in samples:
        if sample.direction != direction:
            raise InputError(f"ground-truth sample {sample.key} is {sample.direction}; evaluating {direction} "
                             f"predictions", gt)
        n_gt += 1
        seen.add(sample.key)
        if sample.key not in preds:
            missing.append(sample.key)
            continue
        total = add_sums(total, sample_sums(sample, read_prediction(preds[sample.key], sample.key),
                                            protocol=protocol))
    extra = sorted(set(preds) - seen)
    other = "backward" if direction == "forward" else "forward"
    if n_gt == 0:
        raise InputError(f"no {direction} ground-truth samples found"
                         + (" (try --direction backward)" if direction == "forward" else ""), gt)
    if n_gt == len(missing):
        hint = ""
        n_other = len(find_predictions(pred_root, other))
        if n_other:
            hint = f"; it holds {n_other} {other} prediction(s): evaluate them with --direction {other}"
        raise InputError(f"no {direction} prediction matches any of the {n_gt} ground-truth samples "
                         f"(expected e.g. {missing[0]}{FILE_ENDS[direction]}){hint}", pred_root)
    for what, keys in (("missing", missing), ("extra", extra)):
        if keys:
            log.warning("%d %s prediction(s), e.g. %s", len(keys), what, keys[0])
    return Evaluation(result=summarise(total, protocol=protocol), ground_truth=n_gt,
                      evaluated=n_gt - len(missing), missing=tuple(missing), extra=tuple(extra),
                      direction=direction)


def _round(x):
    return None if x is None else round(float(x), 6)


def report_dict(ev: Evaluation) -> dict:
    """The JSON report: ``AFQ``, ``mWAUC``, ``mIoU`` (percent), ``protocol``, ``direction``, ``levels`` (``M0``..),
    ``full``, ``missing``, ``extra``, sample counts and notes. Figures rounded to 1e-6."""
    r = ev.result

    def fig(f):
        return {k: (_round(v) if isinstance(v, float) else v) for k, v in f.to_dict().items()}

    return {
        "AFQ": _round(r.afq), "mWAUC": _round(r.mwauc), "mIoU": _round(r.miou), "protocol": r.protocol,
        "direction": ev.direction,
        "levels": {f"M{n}": fig(f) for n, f in r.levels.items()},
        "full": None if r.full is None else fig(r.full),
        "samples": {"ground_truth": ev.ground_truth, "evaluated": ev.evaluated},
        "missing": list(ev.missing), "extra": list(ev.extra),
        "units": "AFQ, mWAUC, mIoU, WAUC, IoU, 1px, 3px, 5px in percent; EPE in pixels",
        "notes": [NOT_PENALISED,
                  "missing predictions are listed and left out of the figures"],
    }


def write_report(report: dict, path) -> Path:
    """Write the JSON report atomically (sorted keys: byte-identical for identical input)."""
    return write_json(path, report)


def _f(x, fmt="6.2f"):
    return "     -" if x is None else format(x, fmt)


def report_table(ev: Evaluation) -> str:
    """Human-readable table of the figures (percent; EPE px)."""
    r = ev.result
    lines = [f"AFQ {_f(r.afq)}  mWAUC {_f(r.mwauc)}  mIoU {_f(r.miou)}   protocol {r.protocol}, {ev.direction}; "
             f"{ev.evaluated} of {ev.ground_truth} samples evaluated, {len(ev.missing)} missing, "
             f"{len(ev.extra)} extra",
             "level  weight  frames    WAUC     IoU     EPE     1px     3px     5px"]
    rows = [(f"M{n}", f) for n, f in r.levels.items()]
    if r.full is not None:
        rows.append((FULL, r.full))
    for name, f in rows:
        w = "     -" if f.weight is None else f"{f.weight:6.4f}"
        lines.append(f"{name:5s}  {w}  {f.frames:6d}  {_f(f.wauc)}  {_f(f.iou)}  {_f(f.epe, '6.3f')}  "
                     f"{_f(f.px1)}  {_f(f.px3)}  {_f(f.px5)}")
    lines.append(f"'full' (standard flow) is not part of AFQ; {NOT_PENALISED}.")
    for what, keys in (("missing", ev.missing), ("extra", ev.extra)):
        if keys:
            shown = ", ".join(keys[:5]) + (f", ... ({len(keys)} in all)" if len(keys) > 5 else "")
            lines.append(f"{what} predictions: {shown}")
    return "\n".join(lines)


__all__ = ["Evaluation", "evaluate_predictions", "report_dict", "report_table", "sample_sums",
           "write_report"]
