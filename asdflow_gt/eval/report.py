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

__all__ = ["Evaluation", "evaluate_predictions", "report_dict", "report_table",
           "sample_sums", "write_report"]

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


def _counterpart_key(sample: Sample) -> str | None:
    """The key of the other direction's sample of the same frame pair (its frame is this sample's
    target frame), None if meta.json does not say the target."""
    target = sample.meta.get("frame_target")
    return None if target is None else f"{sample.sequence}/{sample.camera}/{target}"


def _no_ground_truth(direction: str, gt) -> InputError:
    """The error for a data set without ``direction`` samples; it suggests the other direction
    when ``gt`` (a path) holds samples of it."""
    from ..dataset.reader import no_samples_error
    problem = f"no {direction} ground-truth samples found"
    return InputError(problem) if gt is None else no_samples_error(gt, direction, problem)


def _no_match(direction: str, pred_root, missing: list, counterparts: set) -> InputError:
    """The error for predictions of which none matches a ground-truth sample; it suggests the other
    direction only when ``pred_root`` holds other-direction predictions of the same frame pairs
    (``counterparts``: their keys)."""
    from ..dataset.reader import OTHER_DIRECTION, other_direction_error
    problem = (f"no {direction} prediction matches any of the {len(missing)} ground-truth samples "
               f"(expected e.g. {missing[0]}{FILE_ENDS[direction]})")
    n_other = len(counterparts & set(find_predictions(pred_root, OTHER_DIRECTION[direction])))
    return other_direction_error(problem, pred_root, direction, n_other, what="prediction(s) of these frame pairs")


def evaluate_predictions(samples: Iterable[Sample], pred_root, *, protocol: str = "reference",
                         direction: str = "forward", gt=None) -> Evaluation:
    """AFQ of the ``direction`` predictions under ``pred_root`` for the ground-truth ``samples`` of
    that direction.

    Parameters
    ----------
    samples : iterable of Sample
        The ground truth, all of ``direction`` (another direction is an error).
    pred_root : path
        Prediction directory: ``{key}.flow.exr`` per sample, ``{key}.backward.flow.exr`` for
        ``direction='backward'`` (:mod:`.predictions`).
    protocol : {'reference', 'paper'}
    direction : {'forward', 'backward'}
    gt : path, optional
        The data set ``samples`` come from: it names the data in errors, and lets the error for a
        data set without ``direction`` samples suggest the other direction.

    Returns
    -------
    Evaluation
        Predictions are matched by key; a ground-truth sample without a prediction is listed in
        ``missing`` and left out of the figures, a prediction without ground truth in ``extra``.

    Raises
    ------
    InputError
        A sample of the other direction, no ground-truth sample, no prediction matching any sample,
        a malformed prediction. :class:`InputError` with a suggestion of ``direction`` where the other
        direction's data would match.
    """
    check_protocol(protocol)
    preds = find_predictions(pred_root, direction)
    total, seen, missing, counterparts = {}, set(), [], set()
    n_gt = 0
    for sample in samples:
        if sample.direction != direction:
            raise InputError(f"ground-truth sample {sample.key} is {sample.direction}; evaluating {direction} "
                             f"predictions", gt)
        n_gt += 1
        seen.add(sample.key)
        if sample.key not in preds:
            missing.append(sample.key)
            counterparts.add(_counterpart_key(sample))
            continue
        total = add_sums(total, sample_sums(sample, read_prediction(preds[sample.key], sample.key, shape=sample.shape),
                                            protocol=protocol))
    extra = sorted(set(preds) - seen)
    if n_gt == 0:
        raise _no_ground_truth(direction, gt)
    if n_gt == len(missing):
        raise _no_match(direction, pred_root, missing, counterparts)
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
