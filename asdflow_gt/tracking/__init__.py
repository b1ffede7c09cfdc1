"""Downstream task: panoptic tracking by mask propagation with modal vs amodal flow.

``propagate`` (masks on their box, forward splatting) -> ``degrade`` (detections from ground truth,
optionally spoiled) -> ``matching`` (IoU, Hungarian) -> ``run`` (Modal-/Amodal-MaskProp over sample
data) -> ``metrics`` (PQ, TQ, PAT as in the nuScenes panoptic-tracking devkit); ``pictures`` draws a
run. ``scene`` holds an analytic scene where a car passes fully behind a truck.
"""
from .degrade import DegradeOptions, Detection, degrade, gt_detections
from .matching import iou_matrix, match
from .metrics import PanopticTrackingEval, TrackingResult
from .propagate import BoxMask, box_mask, warp_mask
from .run import MaskPropTracker, TrackOptions, track_samples, write_report

__all__ = ["BoxMask", "DegradeOptions", "Detection", "MaskPropTracker", "PanopticTrackingEval", "TrackOptions",
           "TrackingResult", "box_mask", "degrade", "gt_detections", "iou_matrix", "match", "track_samples",
           "warp_mask", "write_report"]
