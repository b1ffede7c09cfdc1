"""Amodal Flow Quality (AFQ): per-frame, per-level sums and their data-set aggregation.

Pure array functions, usable inside a training loop (numpy in, float64 sums out), following
docs/afq-metric.md. Two protocols:

``reference`` (default; the authors' ``evaluate_FlowFormer_tile.py``, class ``Stats``, which produced
the published numbers)
    background level M0 compared unmasked at every pixel; WAUC weights ``w_i = 1 - i/100`` and
    ``e < delta_i``.
``paper`` (Sec. III of the paper)
    background level M0 compared where the background has a surface (the ground truth's ``M0.mask``);
    ``w_i = 1 - (i-1)/100`` and ``e <= delta_i``.

Both: thresholds ``delta_i = i/20`` px, i = 1..100; for object levels n >= 1 the predicted flow counts
only where the predicted mask is > 0.5 (0 elsewhere), the ground-truth flow is 0 outside its mask, the
evaluated pixels are the ground-truth mask, and IoU comes from masks thresholded at 0.5. A level whose
ground truth is empty in a frame records nothing for that frame, so false positives on a level that
is empty in the ground truth are not penalised (the reference behaviour).

End-point errors are computed in float64 from the float32 flows and compared with ``i/20`` in
float64. EPE and the 1/3/5 px fractions (``e < 1, 3, 5`` px in both protocols) are averaged per frame
and then over frames, like WAUC (the reference does the same); IoU sums TP, FP, FN over frames.

Usage in a training loop::

    total = {}
    for batch in loader:
        rec = frame_sums(gt_flows, gt_masks, pred_flows, pred_masks, gt_full=..., pred_full=...)
        total = add_sums(total, rec)
    result = summarise(total)          # result.afq, result.mwauc, result.miou in percent
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from ..schema import NUM_LEVELS

__all__ = ["AFQResult", "FULL", "LevelFigures", "LevelSums", "NOT_PENALISED", "PROTOCOLS", "PX_LIMITS",
           "THRESHOLDS", "add_sums", "check_protocol", "endpoint_error", "frame_sums", "frame_wauc",
           "level_sums", "level_weights", "mask_value_problem", "summarise", "wauc_weights"]

PROTOCOLS = ("reference", "paper")
THRESHOLDS = np.arange(1, 101, dtype=np.float64) / 20.0   # delta_i = i / 20 px, i = 1..100
PX_LIMITS = (1.0, 3.0, 5.0)
FULL = "full"
NOT_PENALISED = "false positives on levels that are empty in the ground truth are not penalised"


def check_protocol(protocol: str) -> str:
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {list(PROTOCOLS)}, got {protocol!r}")
    return protocol


def wauc_weights(protocol: str = "reference") -> np.ndarray:
    """(100,) float64 weights w_i: ``1 - i/100`` (reference) or ``1 - (i-1)/100`` (paper)."""
    i = np.arange(1, 101, dtype=np.float64)
    return 1.0 - i / 100.0 if check_protocol(protocol) == "reference" else 1.0 - (i - 1.0) / 100.0


def level_weights(n_levels: int = NUM_LEVELS, *, k: int = 3, last: float = 0.25) -> np.ndarray:
    """(n_levels,) float64 w_n = exp(-max(-(n - k) / (N - 1 - k) * ln(last), 0)):
    [1, 1, 1, 1, 0.7071, 0.5, 0.3536, 0.25] for N = 8, k = 3, last = 0.25."""
    n = np.arange(n_levels, dtype=np.float64)
    return np.exp(-np.maximum(-(n - k) / (n_levels - 1 - k) * math.log(last), 0.0))


@dataclass(frozen=True)
class LevelSums:
    """Float64 sums of one level over ``frames`` frames (one frame: ``frames`` = 1).

    ``wauc``, ``epe``, ``px1``, ``px3``, ``px5``: sums of per-frame values (WAUC and the px figures as
    fractions in [0, 1], EPE in px); ``pixels``: evaluated pixels; ``tp``, ``fp``, ``fn``: mask pixel
    counts (0 for the background and the standard flow, which have no mask figure)."""
    frames: int = 0
    pixels: int = 0
    wauc: float = 0.0
    epe: float = 0.0
    px1: float = 0.0
    px3: float = 0.0
    px5: float = 0.0
    tp: int = 0
    fp: int = 0
    fn: int = 0

    def __add__(self, other: "LevelSums") -> "LevelSums":
        return LevelSums(**{f.name: getattr(self, f.name) + getattr(other, f.name) for f in fields(self)})


def _check_flow(name: str, a) -> np.ndarray:
    """``a`` as an (H, W, 2) float32 or float64 flow, every value finite (float16 cannot hold a flow
    to the metric's 0.05 px: at 64 px its step is 0.06 px)."""
    a = np.asarray(a)
    if a.ndim != 3 or a.shape[2] != 2 or a.dtype not in (np.float32, np.float64):
        raise ValueError(f"{name}: expected (H, W, 2) float32 or float64 flow, got {a.shape} {a.dtype}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: {int(np.count_nonzero(~np.isfinite(a)))} non-finite values")
    return a


def _check_mask(name: str, a, shape) -> np.ndarray:
    a = np.asarray(a)
    if a.shape != shape:
        raise ValueError(f"{name}: expected an {shape} mask, got {a.shape} {a.dtype}")
    if np.issubdtype(a.dtype, np.floating) and not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: {int(np.count_nonzero(~np.isfinite(a)))} non-finite values")
    problem = mask_value_problem(a)
    if problem:
        raise ValueError(f"{name}: {problem}")
    return a


def mask_value_problem(a: np.ndarray) -> str | None:
    """What is wrong with the values of a mask, or None: a float mask is a probability in [0, 1]
    (> 0.5 is inside), an integer mask holds 0 and 1 only, a bool mask anything."""
    if a.dtype == bool or a.size == 0:
        return None
    lo, hi = a.min(), a.max()
    if np.issubdtype(a.dtype, np.floating):
        if lo < 0 or hi > 1:
            return (f"a float mask is a probability in [0, 1], got values from {float(lo):.4g} to {float(hi):.4g} "
                    f"(logits? apply a sigmoid first)")
    elif lo < 0 or hi > 1:
        return f"an integer mask holds 0 and 1 only, got values from {int(lo)} to {int(hi)}"
    return None


def endpoint_error(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(H, W) float64 px: ||pred - gt||_2 of two (H, W, 2) flows."""
    pred, gt = _check_flow("predicted flow", pred), _check_flow("ground-truth flow", gt)
    if pred.shape != gt.shape:
        raise ValueError(f"predicted flow {pred.shape} and ground-truth flow {gt.shape} differ in shape")
    d = pred.astype(np.float64) - gt.astype(np.float64)
    return np.hypot(d[..., 0], d[..., 1])


def frame_wauc(errors: np.ndarray, protocol: str = "reference") -> float:
    """WAUC in [0, 1] of the 1-D float64 errors of the evaluated pixels of one frame (NaN if empty)."""
    e = np.asarray(errors, np.float64).ravel()
    if e.size == 0:
        return float("nan")
    # index of the first threshold that counts the pixel: e < delta (reference), e <= delta (paper)
    side = "right" if check_protocol(protocol) == "reference" else "left"
    first = np.searchsorted(THRESHOLDS, e, side=side)
    counts = np.cumsum(np.bincount(first, minlength=THRESHOLDS.size + 1)[:THRESHOLDS.size]).astype(np.float64)
    w = wauc_weights(protocol)
    return float(np.sum(w * counts) / (e.size * np.sum(w)))


def _pixel_sums(errors: np.ndarray, *, protocol: str = "reference", tp: int = 0, fp: int = 0,
               fn: int = 0) -> LevelSums | None:
    """Sums of one level in one frame from the 1-D float64 errors (px) of its evaluated pixels P_n
    (None when there are none: nothing recorded) and its mask counts."""
    e = np.asarray(errors, np.float64).ravel()
    n = e.size
    if n == 0:
        return None
    px = [float(np.count_nonzero(e < t)) / n for t in PX_LIMITS]
    return LevelSums(frames=1, pixels=n, wauc=frame_wauc(e, protocol), epe=float(e.sum() / n),
                     px1=px[0], px3=px[1], px5=px[2], tp=int(tp), fp=int(fp), fn=int(fn))


def level_sums(errors: np.ndarray, region: np.ndarray, *, protocol: str = "reference",
               gt_mask: np.ndarray | None = None, pred_mask: np.ndarray | None = None) -> LevelSums | None:
    """Sums of one level in one frame; None when ``region`` is empty (nothing recorded).

    errors : (H, W) float64 px end-point errors; region : (H, W) bool evaluated pixels P_n;
    gt_mask, pred_mask : (H, W) masks (any numeric dtype, > 0.5 = inside) for the IoU counts, or None
    (no mask figure: background, standard flow)."""
    region = np.asarray(region, bool)
    tp = fp = fn = 0
    if gt_mask is not None:
        g, p = np.asarray(gt_mask) > 0.5, np.asarray(pred_mask) > 0.5
        tp = int(np.count_nonzero(g & p))
        fp = int(np.count_nonzero(~g & p))
        fn = int(np.count_nonzero(g & ~p))
    return _pixel_sums(np.asarray(errors, np.float64)[region], protocol=protocol, tp=tp, fp=fp, fn=fn)


def _as_levels(x, what: str) -> dict:
    """``{level: array}`` of a dict, or of a stacked array whose first axis is the level; every
    level in 0 .. M7 (``what`` names the argument in the error)."""
    if x is None:
        return {}
    levels = {int(k): v for k, v in x.items()} if isinstance(x, dict) else dict(enumerate(np.asarray(x)))
    beyond = sorted(n for n in levels if not 0 <= n < NUM_LEVELS)
    if beyond:
        raise ValueError(f"{what}: levels {beyond} are beyond M0 .. M{NUM_LEVELS - 1}")
    return levels


def _level_flows(n: int, gf: dict, pf: dict) -> tuple[np.ndarray, np.ndarray]:
    """The checked ground-truth and predicted (H, W, 2) flows of level ``n`` (zero flow when the
    prediction lacks the level)."""
    if n >= NUM_LEVELS:
        raise ValueError(f"level {n} is beyond M{NUM_LEVELS - 1}")
    if n not in gf:
        raise ValueError(f"level {n} has a ground-truth mask but no ground-truth flow")
    g = _check_flow(f"ground-truth flow of level {n}", gf[n])
    p = _check_flow(f"predicted flow of level {n}", pf[n]) if n in pf else np.zeros(g.shape, np.float32)
    if p.shape != g.shape:
        raise ValueError(f"level {n}: predicted flow {p.shape} and ground-truth flow {g.shape} differ in shape")
    return g, p


def _background_sums(g: np.ndarray, p: np.ndarray, surface, protocol: str) -> LevelSums | None:
    """M0: every pixel (reference), or where the background has a surface (paper, ``surface`` given)."""
    shape = g.shape[:2]
    region = (np.ones(shape, bool) if protocol == "reference" or surface is None
              else _check_mask("ground-truth mask of level 0", surface, shape) > 0.5)
    return level_sums(endpoint_error(p, g), region, protocol=protocol)


def _object_sums(n: int, g: np.ndarray, p: np.ndarray, gt_mask, pm: dict, protocol: str) -> LevelSums | None:
    """Object level n >= 1 on P_n = its ground-truth mask: the ground-truth flow counts as it is, the
    prediction's only where its own mask is (0 elsewhere); TP, FP, FN from the masks."""
    shape = g.shape[:2]
    g_in = _check_mask(f"ground-truth mask of level {n}", gt_mask, shape) > 0.5
    p_in = (_check_mask(f"predicted mask of level {n}", pm[n], shape) > 0.5 if n in pm
            else np.zeros(shape, bool))
    inside = p_in[g_in]
    d = np.where(inside[:, None], p[g_in], 0.0).astype(np.float64) - g[g_in].astype(np.float64)
    tp = int(np.count_nonzero(inside))
    return _pixel_sums(np.hypot(d[:, 0], d[:, 1]), protocol=protocol, tp=tp,
                       fp=int(np.count_nonzero(p_in)) - tp, fn=inside.size - tp)


def _full_sums(gt_full, pred_full, gt_full_valid, protocol: str) -> LevelSums | None:
    """The standard flow: every pixel (reference), or where ``gt_full_valid`` (paper, if given)."""
    g = _check_flow("ground-truth standard flow", gt_full)
    region = (np.ones(g.shape[:2], bool) if protocol == "reference" or gt_full_valid is None
              else _check_mask("ground-truth standard-flow validity", gt_full_valid, g.shape[:2]) > 0.5)
    return level_sums(endpoint_error(pred_full, g), region, protocol=protocol)


def frame_sums(gt_flows, gt_masks, pred_flows, pred_masks=None, *, gt_full=None, pred_full=None,
               gt_full_valid=None, protocol: str = "reference") -> dict:
    """Per-level sums of one frame.

    Parameters
    ----------
    gt_flows, pred_flows : dict ``{n: (H, W, 2) float flow, px}``, or stacked (L, H, W, 2) arrays
        (level = index); n = 0 the background, 1..7 the occlusion levels.
    gt_masks : dict ``{n: (H, W) mask}``, or a stacked (L, H, W) array
        n = 0 is the background's surface mask (``M0.mask``; used by the paper protocol only, every
        pixel counts when it is absent), n >= 1 the amodal masks. A level absent from ``gt_masks``
        or with an empty mask records nothing.
    pred_masks : dict ``{n: (H, W) mask}``, optional
        Float probability or 0/1 ints, thresholded at 0.5. A level absent from the prediction is an
        empty mask with zero flow.
    gt_full, pred_full : (H, W, 2) float flow, px, optional
        The standard flow; recorded as ``'full'`` when both are given.
    gt_full_valid : (H, W) mask, optional
        The standard flow's evaluated pixels under the paper protocol (every pixel under the
        reference protocol).
    protocol : {'reference', 'paper'}

    Returns
    -------
    dict
        ``{level n: LevelSums, 'full': LevelSums}`` (float64 sums, ``frames`` = 1) of the levels that
        recorded something; add frames with :func:`add_sums`, turn totals into figures with
        :func:`summarise`.

    Raises
    ------
    ValueError
        A flow that is not (H, W, 2) float32 or float64, a mask of another shape, a non-finite flow
        or float mask value, a level beyond M7 in any argument, a ground-truth mask without a
        ground-truth flow, an unknown protocol.
    """
    check_protocol(protocol)
    gf, gm = _as_levels(gt_flows, "ground-truth flows"), _as_levels(gt_masks, "ground-truth masks")
    pf, pm = _as_levels(pred_flows, "predicted flows"), _as_levels(pred_masks, "predicted masks")
    out = {}
    for n in sorted(set(gf) | set(gm)):
        g, p = _level_flows(n, gf, pf)
        if n == 0:
            rec = _background_sums(g, p, gm.get(0), protocol)
        elif n in gm:
            rec = _object_sums(n, g, p, gm[n], pm, protocol)
        else:
            continue
        if rec is not None:
            out[n] = rec
    if gt_full is not None and pred_full is not None:
        rec = _full_sums(gt_full, pred_full, gt_full_valid, protocol)
        if rec is not None:
            out[FULL] = rec
    return out


def add_sums(total: dict, frame: dict) -> dict:
    """A new ``{level: LevelSums}`` with one frame's (or another total's) sums added."""
    out = dict(total)
    for k, v in frame.items():
        out[k] = out.get(k, LevelSums()) + v
    return out


@dataclass(frozen=True)
class LevelFigures:
    """Data-set figures of one level: WAUC, IoU, 1/3/5 px in percent; EPE px; mask pixel counts.
    IoU, TP, FP, FN are None for M0 and 'full' (no mask figure); weight is None for 'full'."""
    frames: int
    pixels: int
    wauc: float
    iou: float | None
    epe: float
    px1: float
    px3: float
    px5: float
    tp: int | None
    fp: int | None
    fn: int | None
    weight: float | None

    def to_dict(self) -> dict:
        return {"frames": self.frames, "pixels": self.pixels, "WAUC": self.wauc, "IoU": self.iou,
                "EPE": self.epe, "1px": self.px1, "3px": self.px3, "5px": self.px5,
                "TP": self.tp, "FP": self.fp, "FN": self.fn, "weight": self.weight}


@dataclass(frozen=True)
class AFQResult:
    """AFQ, mWAUC, mIoU in percent (None when undefined: no object level in the ground truth for
    mIoU and AFQ), per-level figures by level number, and the standard flow's figures."""
    protocol: str
    afq: float | None
    mwauc: float | None
    miou: float | None
    levels: dict
    full: LevelFigures | None


def _level_figures(s: LevelSums, *, with_iou: bool, weight: float | None) -> LevelFigures:
    f = s.frames
    iou = tp = fp = fn = None
    if with_iou:
        tp, fp, fn = s.tp, s.fp, s.fn
        denom = s.tp + s.fp + s.fn
        iou = 100.0 * s.tp / denom if denom else None
    return LevelFigures(frames=f, pixels=s.pixels, wauc=100.0 * s.wauc / f, iou=iou, epe=s.epe / f,
                        px1=100.0 * s.px1 / f, px3=100.0 * s.px3 / f, px5=100.0 * s.px5 / f,
                        tp=tp, fp=fp, fn=fn, weight=weight)


def summarise(total: dict, *, protocol: str = "reference") -> AFQResult:
    """Aggregate ``{level: LevelSums}`` over a data set.

    WAUC_n (and EPE, 1/3/5 px) = mean over the frames where level n was recorded; IoU_n = sum TP /
    (sum TP + FP + FN); mWAUC over levels 0..7 and mIoU over levels 1..7 with the level weights,
    renormalised over the levels that occur; AFQ = sqrt(mWAUC mIoU); all in percent."""
    check_protocol(protocol)
    w = level_weights()
    levels = {}
    for n in sorted(k for k in total if k != FULL):
        if not 0 <= n < NUM_LEVELS:
            raise ValueError(f"level {n} is beyond M{NUM_LEVELS - 1}")
        if total[n].frames:
            levels[n] = _level_figures(total[n], with_iou=n >= 1, weight=float(w[n]))
    wl = [(w[n], f.wauc) for n, f in levels.items()]
    il = [(w[n], f.iou) for n, f in levels.items() if n >= 1 and f.iou is not None]
    mwauc = sum(a * b for a, b in wl) / sum(a for a, _ in wl) if wl else None
    miou = sum(a * b for a, b in il) / sum(a for a, _ in il) if il else None
    afq = math.sqrt(mwauc * miou) if mwauc is not None and miou is not None else None
    full = (_level_figures(total[FULL], with_iou=False, weight=None)
            if FULL in total and total[FULL].frames else None)
    return AFQResult(protocol=protocol, afq=afq, mwauc=None if mwauc is None else float(mwauc),
                     miou=None if miou is None else float(miou), levels=levels, full=full)
