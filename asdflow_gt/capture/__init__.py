"""Captures: the pipeline's input (``asdflow-capture/1``), as records, the rules every source must
pass, a reader and a writer."""
from .reader import DirectoryCapture
from .records import (CameraFrame, CaptureInfo, CaptureSource, FramePoses, InMemoryCapture,
                      Intrinsics, ObjectDepth, ObjectPose)
from .rules import check_camera_frame
from .writer import write_capture

__all__ = ["CameraFrame", "CaptureInfo", "CaptureSource", "DirectoryCapture", "FramePoses",
           "InMemoryCapture", "Intrinsics", "ObjectDepth", "ObjectPose", "check_camera_frame",
           "write_capture"]
