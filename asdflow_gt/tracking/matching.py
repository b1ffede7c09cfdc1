"""IoU of box masks and one-to-one assignment by the Hungarian method.

``match(iou, min_iou=0.5)`` returns the pairs (i, j) of a maximum-total-IoU assignment among the
pairs with IoU strictly greater than ``min_iou`` (pairs at or below the threshold are not
candidates at all, so they never displace a valid pair). With ``min_iou >= 0.5`` and masks that do
not overlap among themselves every mask has at most one candidate, so the assignment is the
unique one; overlapping (amodal) masks are where the Hungarian step decides.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from .propagate import BoxMask

__all__ = ["MIN_IOU", "iou_matrix", "match"]

#: Default IoU threshold of the tracker (strictly greater, as in the nuScenes devkit's TP test).
MIN_IOU = 0.5


def _intersection(a: BoxMask, b: BoxMask) -> int:
    """Pixels in both masks (computed on the overlap of their boxes)."""
    if a.is_empty or b.is_empty:
        return 0
    (ar, ac), (br, bc) = a.window, b.window
    y0, y1 = max(ar.start, br.start), min(ar.stop, br.stop)
    x0, x1 = max(ac.start, bc.start), min(ac.stop, bc.stop)
    if y0 >= y1 or x0 >= x1:
        return 0
    wa = a.bits[y0 - a.y0:y1 - a.y0, x0 - a.x0:x1 - a.x0]
    wb = b.bits[y0 - b.y0:y1 - b.y0, x0 - b.x0:x1 - b.x0]
    return int(np.count_nonzero(wa & wb))


def iou_matrix(a: list[BoxMask], b: list[BoxMask]) -> np.ndarray:
    """(len(a), len(b)) float64 IoU; 0 where either mask is empty. One box test per pair."""
    out = np.zeros((len(a), len(b)))
    area_a = [m.area for m in a]
    area_b = [m.area for m in b]
    for i, ma in enumerate(a):
        for j, mb in enumerate(b):
            inter = _intersection(ma, mb)
            if inter:
                out[i, j] = inter / (area_a[i] + area_b[j] - inter)
    return out


def match(iou: np.ndarray, *, min_iou: float = MIN_IOU) -> list[tuple[int, int]]:
    """Pairs (row, col), sorted by row, of the Hungarian assignment maximising the summed IoU over
    candidate pairs (IoU > ``min_iou``)."""
    iou = np.asarray(iou, np.float64)
    if iou.ndim != 2:
        raise ValueError(f"expected a 2-D IoU matrix, got shape {iou.shape}")
    if not 0.0 <= min_iou < 1.0:
        raise ValueError(f"min_iou must be in [0, 1), got {min_iou}")
    if iou.size == 0:
        return []
    gain = np.where(iou > min_iou, iou, 0.0)
    rows, cols = linear_sum_assignment(gain, maximize=True)
    return sorted((int(r), int(c)) for r, c in zip(rows, cols) if gain[r, c] > 0)
