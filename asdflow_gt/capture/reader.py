"""Reader of ``asdflow-capture/1`` directories (:class:`DirectoryCapture`, the pair of
:func:`asdflow_gt.capture.write_capture`).

Every rule of the capture format is checked (the cross-file rules in :mod:`.rules`); each error
names the file (and key) and says what was wrong. Range depth is converted to z-depth and +inf
to 0 here, once.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError, require_dir
from ..io.exr import Expect, read_channels
from ..io.headers import check_pixels
from ..geometry import check_pose, pixel_grid, range_to_z
from ..io.jsonio import read_json
from ..io.files import read_png
from .records import CAPTURE_FORMAT, MOTION_CHANNELS, CameraFrame, CaptureInfo, FramePoses, Intrinsics, ObjectDepth, ObjectPose, as_id
from .rules import check_camera_frame, check_depth
from ..io.schemas import NAME, Field, Fields, Int, List, MapOf, Matrix, Number, Str, validate

#: a frame's name, an id: decimal digits
_DIGITS = Str(pattern=r"[0-9]+", meaning="a decimal string (digits only)")
_ID = Str(pattern=r"[0-9]*[1-9][0-9]*", meaning="a positive decimal id")
#: ``capture.json`` (see docs/capture-format.md); other keys are kept (``CaptureInfo.extra``)
CAPTURE_JSON = Fields({
    "format": Field(Str(choices=(CAPTURE_FORMAT,)), doc="the format"),
    "sequence": Field(NAME, doc="the sequence name; samples are stored under `{sequence}/{camera}/`"),
    "cameras": Field(MapOf(Fields({
        "width": Field(Int(1, integral_float=True), doc="image width in pixels (`96.0` reads as 96)"),
        "height": Field(Int(1, integral_float=True), doc="image height in pixels"),
        "K": Field(Matrix(3, 3, limit=1e7), doc="`[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`, fx, fy > 0 (skew allowed)"),
    }), name=NAME, placeholder="{camera}", min_len=1), doc="the cameras by name"),
    "frames": Field(List(_DIGITS), doc="distinct zero-padded decimal strings, in time order"),
    "depth": Field(Str(choices=("z", "range")), "z", doc="`z`: planar depth; `range`: distance along the ray"),
    "units": Field(Str(choices=("m",)), "m", doc="the unit of depth and poses"),
    "frame_rate_hz": Field(Number(positive=True), 10.0, doc="recorded, not used by the flow"),
    "classes": Field(MapOf(Str(nonempty=True), name=_DIGITS, placeholder="{class_id}"), {},
                     doc="class id (a decimal string) -> name"),
})
#: ``frames/{frame}/poses.json``
POSES_JSON = Fields({
    "world_from_camera": Field(MapOf(Matrix(4, 4, limit=1e7), placeholder="{camera}"),
                               doc="each camera's 4 x 4 pose (rigid, last row `[0, 0, 0, 1]`)"),
    "objects": Field(MapOf(Fields({
        "world_from_object": Field(Matrix(4, 4, limit=1e7), doc="the object's 4 x 4 pose (rigid)"),
        "class_id": Field(Int(0, integral_float=True), doc="its class (a JSON integer)"),
        "parts": Field(List(Matrix(4, 4, limit=1e7)), [],
                       doc="optional: `object_from_part` (4 x 4, rigid) of each rigid piece that turns relative to the "
                           "object (piece k at index k - 1), for the `part` channel of its depth files"),
    }), name=_ID, placeholder="{id}"), {}, doc="every traffic participant in the world at that frame, by id"),
})

_MOTION_NAMES = tuple(n for names in MOTION_CHANNELS.values() for n in names)


def _read_png(path: Path, shape, kinds=("uint8", "uint16"), channels=None) -> np.ndarray:
    img = read_png(path, flags="unchanged", shape=shape)
    if img.dtype.name not in kinds:
        raise InputError(f"expected {' or '.join(kinds)} pixels, got {img.dtype}", path)
    want = shape if channels is None else shape + (channels,)
    if img.shape != want:
        raise InputError(f"expected shape {want}, got {img.shape}", path)
    return img


def _reason(exc: Exception) -> str:
    """A record's complaint as a sentence: a KeyError names the missing key."""
    if isinstance(exc, KeyError):
        return f"key {exc.args[0]!r} is missing"
    return str(exc)


def _mapping(value, where: str) -> dict:
    if not isinstance(value, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(value).__name__}")
    return value


def _motion(chans: dict, path: Path) -> dict:
    """The per-pixel motion groups (``'next'``, ``'prev'``) present in an object file's channels,
    each (h, w, 3) float32. A group with only some of its three channels, or not float32, is an
    error naming the file."""
    out = {}
    for which, names in MOTION_CHANNELS.items():
        have = [n for n in names if n in chans]
        if not have:
            continue
        if len(have) < 3:
            missing = [n for n in names if n not in chans]
            raise InputError(f"has {', '.join(have)} but not {', '.join(missing)} (per-pixel motion needs "
                             f"all three of {', '.join(names)})", path)
        for n in names:
            if chans[n].dtype != np.float32:
                raise InputError(f"channel {n} must be float32, got {chans[n].dtype}", path)
        out[which] = np.stack([chans[n] for n in names], axis=-1)
    return out


class DirectoryCapture:
    """A capture on disk, read lazily frame by frame (``CaptureSource``)."""

    def __init__(self, root):
        self.root = require_dir(root, "capture")
        path = self.root / "capture.json"
        raw = read_json(path)
        if not isinstance(raw, dict):
            raise InputError(f"expected a JSON object, got {type(raw).__name__}", path)
        validate(raw, CAPTURE_JSON, path)
        if raw.get("format") != CAPTURE_FORMAT:
            raise InputError(f"key 'format': expected {CAPTURE_FORMAT!r}, got {raw.get('format')!r}", path)
        for key in ("sequence", "cameras", "frames"):
            if key not in raw:
                raise InputError(f"key {key!r} is missing", path)
        known = {"format", "sequence", "depth", "units", "frame_rate_hz", "cameras", "classes", "frames"}
        try:
            cams = {}
            for name, c in _mapping(raw["cameras"], "key 'cameras'").items():
                try:
                    cams[name] = Intrinsics(c["width"], c["height"], c["K"])
                except (KeyError, TypeError, ValueError) as exc:
                    raise ValueError(f"cameras.{name}: {_reason(exc)}") from None
            self.info = CaptureInfo(sequence=str(raw["sequence"]), cameras=cams, frames=raw["frames"],
                                    classes=raw.get("classes", {}), depth=raw.get("depth", "z"),
                                    units=raw.get("units", "m"),
                                    frame_rate_hz=float(raw.get("frame_rate_hz", 10.0)),
                                    extra={k: v for k, v in raw.items() if k not in known})
        except (TypeError, ValueError) as exc:
            raise InputError(str(exc), path) from None
        for name, cam in self.info.cameras.items():       # before any image of it is read
            check_pixels(cam.width, cam.height, path, f"camera {name!r}")

    @staticmethod
    def _expect(cam: Intrinsics) -> Expect:
        """What a depth file of camera ``cam`` must be, checked from its header: the camera's size,
        float32 depth and motion."""
        return Expect(size=(cam.width, cam.height),
                      types=dict.fromkeys(("Z", *_MOTION_NAMES), "float") | {"part": "uint"})

    def frame_dir(self, frame: str) -> Path:
        return self.root / "frames" / frame

    def poses(self, frame: str) -> FramePoses:
        path = self.frame_dir(frame) / "poses.json"
        raw = read_json(path)
        if not isinstance(raw, dict):
            raise InputError(f"expected a JSON object, got {type(raw).__name__}", path)
        validate(raw, POSES_JSON, path)
        if "world_from_camera" not in raw:
            raise InputError("key 'world_from_camera' is missing", path)
        try:
            cams = {}
            for name, m in _mapping(raw["world_from_camera"], "key 'world_from_camera'").items():
                where = f"world_from_camera.{name}"
                try:
                    cams[name] = check_pose(np.asarray(m, dtype=np.float64), where)
                except (TypeError, ValueError) as exc:       # check_pose's own errors name ``where``
                    raise ValueError(str(exc) if str(exc).startswith(where) else f"{where}: {exc}") from None
            objs = {}
            for oid, o in _mapping(raw.get("objects", {}), "key 'objects'").items():
                try:
                    objs[as_id(oid, "the id")] = ObjectPose(o["world_from_object"], o["class_id"],
                                                            tuple(np.asarray(m, np.float64) for m in o.get("parts", ())))
                except (KeyError, TypeError, ValueError) as exc:
                    raise ValueError(f"objects.{oid}: {_reason(exc)}") from None
            return FramePoses(cams, objs)
        except ValueError as exc:
            raise InputError(str(exc), path) from None

    def _depth(self, path: Path, cam: Intrinsics, crop_ok: bool, chans=None) -> tuple[np.ndarray, int, int]:
        if chans is None:
            chans, (x0, y0), size = read_channels(path, names=["Z"], expect=self._expect(cam))
        else:
            chans, (x0, y0), size = chans
        if size != (cam.width, cam.height):
            raise InputError(f"display window {size[0]}x{size[1]} differs from the camera's "
                             f"{cam.width}x{cam.height}", path)
        z = check_depth(chans["Z"], path)
        if not crop_ok and (x0, y0, z.shape[1], z.shape[0]) != (0, 0, cam.width, cam.height):
            full = np.zeros(cam.shape, np.float32)
            full[y0:y0 + z.shape[0], x0:x0 + z.shape[1]] = z
            z, x0, y0 = full, 0, 0
        if self.info.depth == "range":
            us, vs = pixel_grid(x0, y0, z.shape[1], z.shape[0])
            z = range_to_z(z, us, vs, cam.K)
        return z, x0, y0

    def object_files(self, frame: str, camera: str) -> dict:
        """``{id: path}`` of the object depth files of a camera frame, in id order: ``{id}.exr``
        with a positive id (leading zeros read: ``007.exr`` is object 7); a second file of one id
        is an :class:`InputError` naming both."""
        files = {}
        odir = self.frame_dir(frame) / camera / "objects"
        for p in sorted(odir.glob("*.exr")) if odir.is_dir() else []:
            if not p.stem.isdigit() or int(p.stem) <= 0:
                raise InputError("object depth files are named {id}.exr with a positive id", p)
            if int(p.stem) in files:                 # 7.exr and 007.exr
                raise InputError(f"a second depth file of object {int(p.stem)} (the other is "
                                 f"{files[int(p.stem)].name})", p)
            files[int(p.stem)] = p
        return dict(sorted(files.items()))

    def camera_frame(self, frame: str, camera: str) -> CameraFrame:
        if camera not in self.info.cameras:
            raise InputError(f"unknown camera {camera!r}; capture has {sorted(self.info.cameras)}",
                             self.root / "capture.json")
        cam = self.info.cameras[camera]
        d = self.frame_dir(frame) / camera
        require_dir(d, "camera")
        depth, _, _ = self._depth(d / "depth.exr", cam, crop_ok=False)
        background, _, _ = self._depth(d / "background.exr", cam, crop_ok=False)
        instance = _read_png(d / "instance.png", cam.shape, kinds=("uint16",))
        objects = {}
        odir = d / "objects"
        files = self.object_files(frame, camera)
        for oid, p in files.items():
            raw = read_channels(p, names=["Z"], optional=_MOTION_NAMES + ("part",), expect=self._expect(cam))
            motion = _motion(raw[0], p)
            z, x0, y0 = self._depth(p, cam, crop_ok=True, chans=({"Z": raw[0]["Z"]},) + raw[1:])
            od = ObjectDepth(oid, x0, y0, z, motion.get("next"), motion.get("prev"), raw[0].get("part")).tight()
            if od is not None:
                objects[od.instance_id] = od
        semantic = rgb = None
        if (d / "semantic.png").exists():
            semantic = _read_png(d / "semantic.png", cam.shape).astype(np.uint16)
        if (d / "rgb.png").exists():
            rgb = _read_png(d / "rgb.png", cam.shape, kinds=("uint8",), channels=3)[..., ::-1].copy()
        cf = CameraFrame(camera, frame, cam, depth, instance, background, objects, semantic, rgb)
        poses = self.poses(frame)

        def where(part):
            if part == "instance":
                return d / "instance.png"
            if part == "poses":
                return self.frame_dir(frame) / "poses.json"
            return files.get(int(part), odir / f"{part}.exr")
        check_camera_frame(cf, poses, where)
        return cf


__all__ = ["CAPTURE_JSON", "DirectoryCapture", "POSES_JSON"]
