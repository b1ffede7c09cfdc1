"""asdflow-gt: ground truth for amodal optical flow.

The package follows the pipeline: capture -> unproject -> move -> reproject (``flow``) ->
stratify -> write (``sample``) -> data sets / statistics / evaluation.

The public face is this module (scikit-image's habit): ``from asdflow_gt import compute_sample,
read_sample, iter_samples, ...``. Names load on first use (PEP 562), so ``import asdflow_gt``
costs nothing and starts no native library; everything not listed in ``__all__`` is an
implementation detail of its module.
"""
from __future__ import annotations

import importlib

__version__ = "0.2.0"
GENERATOR = "asdflow-gt"

#: public name -> module that defines it, by job (docs/api.md lists them with an example each)
_PUBLIC = {
    # captures (input) and the capture sources
    "CameraFrame": "capture", "CaptureInfo": "capture", "CaptureSource": "capture",
    "DirectoryCapture": "capture", "FramePoses": "capture", "InMemoryCapture": "capture",
    "Intrinsics": "capture", "ObjectDepth": "capture", "ObjectPose": "capture",
    "check_camera_frame": "capture", "write_capture": "capture",
    "default_capture": "analytic", "opengl_from_opencv_pose": "geometry",
    "Scene": "render.scene", "load_scene": "render.scene", "save_scene": "render.scene",
    "town_scene": "render.town", "render_capture": "render.gl.capture", "RenderOptions": "render.gl.capture",
    "render_sequence": "render.sequence",
    "blender_capture": "blender",
    # flow and samples
    "FlowOptions": "flow", "SampleBuffers": "flow", "compute_sample": "flow",
    "Sample": "sample", "read_sample": "sample", "write_sample": "sample",
    "run_capture": "pipeline",
    # data sets and splits
    "DataSet": "dataset", "FlowPairs": "dataset", "ShardWriter": "dataset", "collate_pairs": "dataset",
    "iter_samples": "dataset", "iter_records": "dataset", "decode_entry": "dataset", "pack": "dataset",
    "write_shards": "dataset",
    "verify": "dataset.verify",
    "SplitConfig": "splits", "build_split": "splits", "load_split": "splits",
    # export
    "export": "dataset.export",
    # evaluation
    "evaluate_predictions": "eval.report", "report_table": "eval.report", "run_baseline": "eval.baselines",
    "write_prediction": "eval.predictions", "frame_sums": "eval.afq", "add_sums": "eval.afq", "summarise": "eval.afq",
    # statistics
    "run_stats": "stats", "realism_report": "stats",
    # tracking
    "TrackOptions": "tracking", "DegradeOptions": "tracking", "track_samples": "tracking",
    "PanopticTrackingEval": "tracking",
    # pictures
    "flow_to_rgb": "viz", "sample_picture": "viz", "amodal_outlines": "viz",
    # errors
    "InputError": "errors",
}

__all__ = ["GENERATOR", "__version__", *sorted(_PUBLIC)]


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'asdflow_gt' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC))
