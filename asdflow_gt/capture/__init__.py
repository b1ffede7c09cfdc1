"""Captures: the pipeline's input (``asdflow-capture/1``), as records, a reader and a writer."""
from .reader import DirectoryCapture, check_camera_frame, open_capture
from .records import (CameraFrame, CaptureInfo, CaptureSource, FramePoses, InMemoryCapture,
                      Intrinsics, ObjectDepth, ObjectPose, to_dict)
from .writer import write_capture

__all__ = ["CameraFrame", "CaptureInfo", "CaptureSource", "DirectoryCapture", "FramePoses",
           "InMemoryCapture", "Intrinsics", "ObjectDepth", "ObjectPose", "check_camera_frame",
           "open_capture", "to_dict", "write_capture"]
