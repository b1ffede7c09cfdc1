"""Evaluation: the Amodal Flow Quality metric (``afq``), the prediction format (``predictions``),
data-set evaluation and reports (``report``), the paper's non-learned baselines (``baselines``), and
amodal instance segmentation scored with pycocotools (``amodal_segm``, the ``segm`` extra; not
imported here)."""
from .afq import (AFQResult, LevelSums, add_sums, frame_sums, level_weights, summarise, wauc_weights)

__all__ = ["AFQResult", "LevelSums", "add_sums", "frame_sums", "level_weights", "summarise", "wauc_weights"]
