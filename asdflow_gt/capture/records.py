"""Records of a capture (``asdflow-capture/1``): what a renderer hands the ground-truth pipeline.

All depth here is planar z-depth, float32 metres, 0 = no surface (range depth and +inf are
converted at the reader boundary). Every record validates itself in ``__post_init__``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Mapping
from typing import Protocol

import numpy as np

from ..geometry import check_intrinsics, check_pose
from .rules import check_camera_frame

CAPTURE_FORMAT = "asdflow-capture/1"


def as_int(value, what: str) -> int:
    """``value`` as an int: an integer (or an integral float such as 96.0); a bool, a string or a
    fraction is a ValueError naming ``what``."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{what} must be an integer, got {value!r}")
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)) and np.isfinite(value) and float(value).is_integer():
        return int(value)
    raise ValueError(f"{what} must be an integer, got {value!r}")


def as_id(key, what: str) -> int:
    """A JSON object key (or an int) as an id: decimal digits only."""
    if isinstance(key, str) and key.isascii() and key.isdigit():
        return int(key)
    return as_int(key, what)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera: image ``width`` x ``height`` pixels and ``K`` (3, 3) float64 (OpenCV)."""
    width: int
    height: int
    K: np.ndarray

    def __post_init__(self):
        width, height = as_int(self.width, "width"), as_int(self.height, "height")
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, got {width}x{height}")
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "height", height)
        object.__setattr__(self, "K", check_intrinsics(self.K))

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def cropped(self, x0: int, y0: int, width: int, height: int) -> "Intrinsics":
        """The intrinsics of the sub-image whose pixel (0, 0) is this image's pixel (x0, y0)."""
        K = self.K.copy()
        K[0, 2] -= x0
        K[1, 2] -= y0
        return Intrinsics(width, height, K)


@dataclass(frozen=True)
class ObjectPose:
    """A traffic participant's pose at one frame: ``world_from_object`` (4, 4) and its class id.

    ``parts``: optional, for an object made of rigid pieces that turn relative to it (limbs,
    wheels): ``object_from_part`` (4, 4) of piece k = 1, 2, ... at ``parts[k - 1]``, mapping the
    piece's own coordinates to the object's at this frame; the ``part`` channel of the object's
    depth file says which piece each pixel shows (see :class:`ObjectDepth`)."""
    world_from_object: np.ndarray
    class_id: int
    parts: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "world_from_object", check_pose(self.world_from_object, "world_from_object"))
        object.__setattr__(self, "class_id", as_int(self.class_id, "class_id"))
        object.__setattr__(self, "parts", tuple(check_pose(m, f"parts[{k}]") for k, m in enumerate(self.parts)))


@dataclass(frozen=True)
class FramePoses:
    """All poses of one frame: cameras by name and every object that exists in the world."""
    world_from_camera: dict
    objects: dict

    def __post_init__(self):
        cams = {str(k): check_pose(v, f"world_from_camera[{k}]") for k, v in self.world_from_camera.items()}
        objs = {}
        for k, v in self.objects.items():
            oid = as_id(k, "an object id")
            if oid <= 0:
                raise ValueError(f"object ids must be positive, got {k}")
            objs[oid] = v if isinstance(v, ObjectPose) else ObjectPose(**v)
        object.__setattr__(self, "world_from_camera", cams)
        object.__setattr__(self, "objects", dict(sorted(objs.items())))


#: the channel groups of per-pixel surface motion in ``objects/{id}.exr`` (see :class:`ObjectDepth`)
MOTION_CHANNELS = {"next": ("next.X", "next.Y", "next.Z"), "prev": ("prev.X", "prev.Y", "prev.Z")}


@dataclass(frozen=True)
class ObjectDepth:
    """One object rendered alone, as a crop: z-depth (h, w) float32 placed at pixel (x0, y0).

    Depth is 0 outside the object's amodal mask; the amodal mask is ``depth > 0``.

    ``next_points`` / ``prev_points``: optional per-pixel motion of a non-rigid surface, (h, w, 3)
    float32 metres (the ``next.X/Y/Z`` / ``prev.X/Y/Z`` channels): the surface point rendered at
    each pixel, at the next (previous) listed frame, in the object's coordinates at that frame
    (``object_from_world(t+1) . X_world(t+1)``). None = the object moves rigidly with its pose.
    Only the values inside the amodal mask mean anything (they must be finite there, see
    :func:`asdflow_gt.capture.rules.check_camera_frame`).

    ``part``: optional (h, w) uint32 (the ``part`` channel), for an object of rigid pieces: the
    piece each pixel of the amodal mask shows, 0 = the object's body (moves with its pose), k = the
    piece whose ``object_from_part`` is ``ObjectPose.parts[k - 1]``. Point tracks follow a point on
    a piece exactly through every frame; the flow reads ``next_points``/``prev_points`` only.
    """
    instance_id: int
    x0: int
    y0: int
    depth: np.ndarray
    next_points: np.ndarray | None = None
    prev_points: np.ndarray | None = None
    part: np.ndarray | None = None

    def __post_init__(self):
        d = np.asarray(self.depth)
        if d.ndim != 2 or d.dtype != np.float32:
            raise ValueError(f"object {self.instance_id}: expected (h, w) float32 depth, got {d.shape} {d.dtype}")
        if self.x0 < 0 or self.y0 < 0:
            raise ValueError(f"object {self.instance_id}: crop origin ({self.x0}, {self.y0}) is negative")
        bad = int(np.count_nonzero(~(d >= 0)))          # NaN or negative (+inf is "no surface")
        if bad:
            raise ValueError(f"object {self.instance_id}: depth is NaN or negative at {bad} pixel(s)")
        for name in ("next_points", "prev_points"):
            p = getattr(self, name)
            if p is not None and not isinstance(p, np.ndarray):
                raise ValueError(f"object {self.instance_id}: expected {name} as a numpy array of shape "
                                 f"{d.shape + (3,)} float32, got {type(p).__name__}")
            if p is not None and (p.shape != d.shape + (3,) or p.dtype != np.float32):
                raise ValueError(f"object {self.instance_id}: expected {name} of shape {d.shape + (3,)} float32 "
                                 f"(the depth's window), got {p.shape} {p.dtype}")
        if self.part is not None and (not isinstance(self.part, np.ndarray) or self.part.shape != d.shape
                                      or self.part.dtype != np.uint32):
            got = f"{self.part.shape} {self.part.dtype}" if isinstance(self.part, np.ndarray) else type(self.part).__name__
            raise ValueError(f"object {self.instance_id}: expected part of shape {d.shape} uint32 (the depth's window), "
                             f"got {got}")

    @property
    def mask(self) -> np.ndarray:
        return self.depth > 0

    @property
    def rigid(self) -> bool:
        """True when the object carries no per-pixel motion (neither ``next`` nor ``prev``)."""
        return self.next_points is None and self.prev_points is None

    def motion(self, which: str) -> np.ndarray | None:
        """``next_points`` (``which='next'``) or ``prev_points`` (``'prev'``)."""
        if which not in MOTION_CHANNELS:
            raise ValueError(f"which must be 'next' or 'prev', got {which!r}")
        return self.next_points if which == "next" else self.prev_points

    @property
    def window(self) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) with exclusive x1, y1."""
        h, w = self.depth.shape
        return (self.x0, self.y0, self.x0 + w, self.y0 + h)

    def tight(self) -> "ObjectDepth | None":
        """The same object cropped to its amodal mask's bounding box (None when the mask is empty);
        motion values outside the mask are set to 0."""
        m = self.mask
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        if rows.size == 0:
            return None
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1

        def crop(p):
            if p is None:
                return None
            inside = m[r0:r1, c0:c1] if p.ndim == 2 else m[r0:r1, c0:c1, None]
            return np.ascontiguousarray(np.where(inside, p[r0:r1, c0:c1], p.dtype.type(0)))
        return ObjectDepth(self.instance_id, self.x0 + int(c0), self.y0 + int(r0),
                           np.ascontiguousarray(self.depth[r0:r1, c0:c1]),
                           crop(self.next_points), crop(self.prev_points), crop(self.part))


@dataclass(frozen=True)
class CameraFrame:
    """What one camera saw at one frame.

    depth, background: (H, W) float32 z-depth, 0 = no surface; instance: (H, W) uint32 visible id,
    0 = background; objects: id -> ObjectDepth; semantic: (H, W) uint16 or None; rgb: (H, W, 3) uint8 or None.
    """
    camera: str
    frame: str
    intrinsics: Intrinsics
    depth: np.ndarray
    instance: np.ndarray
    background: np.ndarray
    objects: dict = field(default_factory=dict)
    semantic: np.ndarray | None = None
    rgb: np.ndarray | None = None

    def __post_init__(self):
        shape = self.intrinsics.shape
        for name in ("depth", "background"):
            a = getattr(self, name)
            if a.shape != shape or a.dtype != np.float32:
                raise ValueError(f"{name}: expected {shape} float32, got {a.shape} {a.dtype}")
        if self.instance.shape != shape or self.instance.dtype.kind != "u":
            raise ValueError(f"instance: expected {shape} unsigned ids, got {self.instance.shape} {self.instance.dtype}")
        object.__setattr__(self, "instance", self.instance.astype(np.uint32, copy=False))
        if self.semantic is not None and self.semantic.shape != shape:
            raise ValueError(f"semantic: expected {shape}, got {self.semantic.shape}")
        if self.rgb is not None and (self.rgb.shape != shape + (3,) or self.rgb.dtype != np.uint8):
            raise ValueError(f"rgb: expected {shape + (3,)} uint8, got {self.rgb.shape} {self.rgb.dtype}")
        for oid, od in self.objects.items():
            x0, y0, x1, y1 = od.window
            if x1 > shape[1] or y1 > shape[0]:
                raise ValueError(f"object {oid}: crop {od.window} leaves the {shape[1]}x{shape[0]} image")
        object.__setattr__(self, "objects", dict(sorted((int(k), v) for k, v in self.objects.items())))


@dataclass(frozen=True)
class CaptureInfo:
    """The contents of ``capture.json`` (depth kind, cameras, classes, frames in time order)."""
    sequence: str
    cameras: dict
    frames: tuple
    classes: dict = field(default_factory=dict)
    depth: str = "z"
    units: str = "m"
    frame_rate_hz: float = 10.0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.depth not in ("z", "range"):
            raise ValueError(f"depth must be 'z' or 'range', got {self.depth!r}")
        if self.units != "m":
            raise ValueError(f"units must be 'm', got {self.units!r}")
        if not self.cameras:
            raise ValueError("no cameras")
        cams = {str(k): v if isinstance(v, Intrinsics) else Intrinsics(**v) for k, v in self.cameras.items()}
        object.__setattr__(self, "cameras", cams)
        frames = tuple(str(f) for f in self.frames)
        if len(set(frames)) != len(frames):
            raise ValueError("key 'frames': a frame is listed twice")
        bad = [f for f in frames if not f.isdigit()]
        if bad:
            raise ValueError(f"key 'frames': frames are zero-padded decimal strings, got {bad[:3]}")
        object.__setattr__(self, "frames", frames)
        if not isinstance(self.classes, Mapping):
            raise ValueError(f"key 'classes': expected a mapping of class id to name, got {type(self.classes).__name__}")
        classes = {}
        for k, v in self.classes.items():
            cid = as_id(k, f"key 'classes': class id {k!r}")
            if not isinstance(v, str) or not v:
                raise ValueError(f"key 'classes': the name of class {k} must be a non-empty string, got {v!r}")
            classes[cid] = v
        object.__setattr__(self, "classes", classes)

    def to_json(self) -> dict:
        out = {"format": CAPTURE_FORMAT, "sequence": self.sequence, "depth": self.depth,
               "units": self.units, "frame_rate_hz": self.frame_rate_hz,
               "cameras": {n: {"width": c.width, "height": c.height, "K": c.K.tolist()}
                           for n, c in self.cameras.items()},
               "classes": {str(k): v for k, v in sorted(self.classes.items())},
               "frames": list(self.frames)}
        out.update(self.extra)
        return out


class CaptureSource(Protocol):
    """What the pipeline reads: a directory capture or a renderer's in-memory one."""
    info: CaptureInfo

    def poses(self, frame: str) -> FramePoses: ...

    def camera_frame(self, frame: str, camera: str) -> CameraFrame: ...


@dataclass
class InMemoryCapture:
    """A capture held in memory (the renderer's output); same interface as a directory capture."""
    info: CaptureInfo
    frame_poses: dict = field(default_factory=dict)     # frame -> FramePoses
    frames_by_camera: dict = field(default_factory=dict)  # (frame, camera) -> CameraFrame

    def poses(self, frame: str) -> FramePoses:
        return self.frame_poses[frame]

    def camera_frame(self, frame: str, camera: str) -> CameraFrame:
        cf = self.frames_by_camera[(frame, camera)]
        check_camera_frame(cf, self.frame_poses[frame],
                           lambda part: f"<{self.info.sequence}>/frames/{frame}/{camera}/{part}")
        return cf


__all__ = ["CAPTURE_FORMAT", "MOTION_CHANNELS", "CameraFrame", "CaptureInfo", "CaptureSource", "FramePoses", "InMemoryCapture",
           "Intrinsics", "ObjectDepth", "ObjectPose", "as_id", "as_int"]
