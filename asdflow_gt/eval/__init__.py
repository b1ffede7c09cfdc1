"""Evaluation: the Amodal Flow Quality metric (``afq``), the prediction format (``predictions``),
data-set evaluation and reports (``report``), and the paper's non-learned baselines (``baselines``)."""
from .afq import (AFQResult, LevelSums, add_sums, frame_sums, level_weights, summarise, wauc_weights)

__all__ = ["AFQResult", "LevelSums", "add_sums", "frame_sums", "level_weights", "summarise", "wauc_weights"]
