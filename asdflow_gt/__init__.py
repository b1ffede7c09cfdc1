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

#: public name -> module that defines it
_PUBLIC = {
    # captures (input)
    "CameraFrame": "capture", "CaptureInfo": "capture", "CaptureSource": "capture",
    "DirectoryCapture": "capture", "FramePoses": "capture", "InMemoryCapture": "capture",
    "Intrinsics": "capture", "ObjectDepth": "capture", "ObjectPose": "capture",
    "write_capture": "capture",
    # flow and samples
    "FlowOptions": "flow", "SampleBuffers": "flow", "compute_sample": "flow",
    "Sample": "sample", "read_sample": "sample", "write_sample": "sample",
    "run_capture": "pipeline",
    "stratify": "stratify",
    # data sets
    "DataSet": "dataset", "FlowPairs": "dataset", "ShardWriter": "dataset", "iter_samples": "dataset", "iter_records": "dataset",
    "decode_entry": "dataset", "pack": "dataset", "write_shards": "dataset",
    "verify": "dataset.verify",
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
