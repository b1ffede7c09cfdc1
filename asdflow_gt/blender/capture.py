"""``.blend`` -> ``asdflow-capture/1``: the passes Blender rendered, read, checked and written.

The worker (:mod:`.inside.main`, inside Blender) renders every pass with Cycles: one sample at each
pixel centre for depth, instance ids (the Object Index pass), the empty scene and each participant
alone (inside its projected box); RGB with the requested samples, denoised. This module turns
those files into capture records, writes the capture (staged: nothing is left behind on failure)
and keeps Blender's own full-scene Depth and Vector passes beside it (``blender.exr``), with a
report of how our samples agree with them (``blender_report.json``).

Blender's Vector pass (measured, see docs/blender.md) holds, in image axes with y up, the
displacement to the previous frame in (X, Y) and minus the displacement to the next frame in
(Z, W). In OpenCV pixel axes (u right, v down): forward flow = (-Z, W), backward flow = (X, -Y).
"""
from __future__ import annotations

import json
import logging
import re
import tempfile
import time
from pathlib import Path

import numpy as np

from ..capture import DirectoryCapture
from ..capture.records import (CameraFrame, CaptureInfo, FramePoses, InMemoryCapture, Intrinsics, ObjectDepth,
                               ObjectPose)
from ..capture.writer import check_capture_target, write_capture
from ..errors import InputError
from ..flow import FlowOptions, compute_sample
from ..io import write_json
from ..io.exr import Expect, read_parts, write_channels
from ..io.files import read_png
from ..render.scene import CLASS_IDS, PARTICIPANT_CLASSES
from .runner import run_worker
from .inside.shared import CALIBRATION_AOV, MOTION_AOVS, NO_SURFACE

log = logging.getLogger(__name__)

__all__ = ["BLENDER_FILE", "REPORT_FILE", "agreement", "blender_capture", "check_blend_file", "interior_mask",
           "parse_frames", "vector_flow", "vector_pass_agreement"]

#: Blender's own passes kept in the capture, per frame and camera
BLENDER_FILE = "blender.exr"
#: the agreement report, at the capture's root
REPORT_FILE = "blender_report.json"
#: what marks a pixel outside a render border
_OUTSIDE_BORDER = 5e10
_MAGIC = (b"BLENDER", b"\x28\xb5\x2f\xfd", b"\x1f\x8b")      # plain, zstd-, gzip-compressed


def check_blend_file(path) -> Path:
    """``path`` as a Path when it is a readable ``.blend`` file, else :class:`InputError`."""
    path = Path(path)
    if not path.exists():
        raise InputError("file is missing", path)
    if not path.is_file():
        raise InputError("not a file (expected a .blend file)", path)
    if path.suffix.lower() != ".blend":
        raise InputError("not a .blend file (the name must end in .blend)", path)
    with open(path, "rb") as f:
        head = f.read(8)
    if not any(head.startswith(m) for m in _MAGIC):
        raise InputError("not a .blend file (its first bytes are not Blender's)", path)
    return path


def parse_frames(value: str | None) -> tuple[int, int] | None:
    """``'A:B'`` (Blender frame numbers, both included) -> (A, B); None -> None."""
    if value is None:
        return None
    m = re.fullmatch(r"\s*(-?\d+)\s*:\s*(-?\d+)\s*", value)
    if not m:
        raise InputError(f"must look like A:B (Blender frame numbers, both included), got {value!r}", param="frames")
    a, b = int(m.group(1)), int(m.group(2))
    if a < 0 or b <= a:
        raise InputError(f"{value!r}: need 0 <= A < B (two Blender frames or more, both included)", param="frames")
    return a, b


def _channel(chans: dict, suffix: str, path: Path) -> np.ndarray:
    hits = [k for k in chans if k.endswith(suffix)]
    if len(hits) != 1:
        raise RuntimeError(f"{path}: expected one channel ending in {suffix!r}, got {sorted(chans)}")
    return chans[hits[0]]


def _depth(a: np.ndarray) -> np.ndarray:
    return np.where(a < NO_SURFACE, a, 0).astype(np.float32)


def vector_flow(chans: dict, path: Path) -> dict:
    """Blender's Vector pass -> ``{'forward': (H, W, 2), 'backward': (H, W, 2)}`` float32, OpenCV axes."""
    x, y, z, w = (_channel(chans, f".Vector.{c}", path) for c in "XYZW")
    return {"forward": np.dstack([-z, w]).astype(np.float32), "backward": np.dstack([x, -y]).astype(np.float32)}


def _instance(chans: dict, path: Path, ids) -> np.ndarray:
    a = _channel(chans, ".Object Index.X", path)
    r = np.rint(a)
    if np.abs(a - r).max(initial=0) > 1e-3 or not set(np.unique(r).astype(int)) <= {0, *ids}:
        raise RuntimeError(f"{path}: object index pass holds {np.unique(a)[:8]} (expected 0 and {sorted(ids)})")
    return r.astype(np.uint32)


def _aov_points(chans: dict, name: str, path: Path) -> np.ndarray:
    """(H, W, 3) float32 of a colour AOV (channels R, G, B or X, Y, Z)."""
    for axes in ("RGB", "XYZ"):
        hits = [[k for k in chans if k.endswith(f".{name}.{a}")] for a in axes]
        if all(len(h) == 1 for h in hits):
            return np.dstack([chans[h[0]] for h in hits]).astype(np.float32)
    raise RuntimeError(f"{path}: no AOV {name!r} (channels {sorted(chans)})")


def _object(chans: dict, path: Path, oid: int, box, shape, motion=()) -> ObjectDepth | None:
    """One participant's record from its (group's) object-alone render ``chans``."""
    x0, y0, x1, y1 = box
    raw = _channel(chans, ".Depth.Z", path)[y0:y1, x0:x1]
    if np.any(raw >= _OUTSIDE_BORDER):
        raise RuntimeError(f"{path}: the render border does not cover the object's box {box}")
    depth = _depth(raw)
    points = {}
    for d in motion:
        pts = np.ascontiguousarray(_aov_points(chans, MOTION_AOVS[d], path)[y0:y1, x0:x1])
        pts[depth <= 0] = 0
        points[f"{d}_points"] = pts
    od = ObjectDepth(oid, x0, y0, depth, **points)
    m = od.mask
    H, W = shape
    edges = [(m[:, 0].any() and x0 > 0), (m[:, -1].any() and x1 < W), (m[0].any() and y0 > 0),
             (m[-1].any() and y1 < H)]
    if any(edges):
        raise RuntimeError(f"{path}: object {oid}'s mask reaches an inner edge of its box {box}")
    return od.tight()


#: the largest standard deviation (px) of the measured sample offset over the image for it to count
#: as one offset (the float32 hit points alone give about 3e-5 px)
_OFFSET_SPREAD = 1e-4


def sample_offset(path: Path, calibration: dict, width: int, height: int) -> tuple[float, float] | None:
    """Where Cycles' one sample of each pixel lands relative to the pixel centre, (du, dv) in our
    pixel axes, measured on the calibration render (``path``: each pixel's hit point on a plane,
    camera at the origin looking down -Z). None when it is not one offset for every pixel."""
    chans, _, _ = read_parts(path, expect=Expect(size=(width, height), max_parts=64))
    pos = _aov_points(chans, CALIBRATION_AOV, path).astype(np.float64)
    f = calibration["lens_mm"] / calibration["sensor_mm"] * width
    x, y, z = pos[..., 0], -pos[..., 1], -pos[..., 2]          # Blender camera -> OpenCV axes
    rows, cols = np.mgrid[0:height, 0:width]
    du = f * x / z + (width - 1) / 2 - cols
    dv = f * y / z + (height - 1) / 2 - rows
    spread = max(float(np.std(du)), float(np.std(dv)))        # float32 hit points alone: ~3e-5 px
    if spread > _OFFSET_SPREAD:
        log.warning("%s: Cycles' sample offset varies over the image (std %.2g px): not corrected", path, spread)
        return None
    return float(np.median(du)), float(np.median(dv))


class _Raw:
    """What the worker wrote, read into capture records (plus Blender's own passes)."""

    def __init__(self, raw: Path, blend: Path, keep_aovs=()):
        self.raw, self.blend, self.keep_aovs = raw, blend, tuple(keep_aovs)
        self.info = json.loads((raw / "info.json").read_text())
        self.ids = [int(k) for k in self.info["participants"]]
        self.blender_passes = {}
        self.aovs = {}              # (frame, camera) -> {name: (H, W) float32} of ``keep_aovs``
        self.offset = sample_offset(raw / "calibration.exr", self.info["calibration"], self.info["width"],
                                    self.info["height"])

    def intrinsics(self, K) -> np.ndarray:
        """Blender's K with the principal point moved by minus the sample offset, so that pixel
        (u, v) of every pass is exactly where its sample was taken."""
        K = np.array(K, dtype=np.float64)
        if self.offset is not None:
            K[0, 2] -= self.offset[0]
            K[1, 2] -= self.offset[1]
        return K

    def capture_info(self) -> CaptureInfo:
        i = self.info
        cams = {n: Intrinsics(i["width"], i["height"], self.intrinsics(K)) for n, K in i["cameras"].items()}
        used = sorted({p["class"] for p in i["participants"].values()}, key=lambda c: CLASS_IDS[c])
        extra = {"blender": {
            "version": i["blender"], "file": self.blend.name, "scene": i["scene"],
            "blender_frames": i["frames"],
            "objects": {k: p["object"] for k, p in i["participants"].items()},
            "members": {k: p["members"] for k, p in i["participants"].items()},
            "nonrigid": i.get("nonrigid", {}),
            "sample_offset_px": None if self.offset is None else [round(v, 9) for v in self.offset],
            "passes": BLENDER_FILE}}
        name = re.sub(r"[^A-Za-z0-9._-]+", "_", self.blend.stem) or "blender"
        return CaptureInfo(sequence=name, cameras=cams, frames=tuple(f"{f:06d}" for f in i["frames"]),
                           classes={CLASS_IDS[c]: c for c in used}, frame_rate_hz=float(i["frame_rate_hz"]),
                           extra=extra)

    def poses(self, frame: str) -> FramePoses:
        p = self.info["poses"][frame]
        parts = self.info["participants"]
        return FramePoses(world_from_camera={k: np.array(v) for k, v in p["cameras"].items()},
                          objects={int(k): ObjectPose(np.array(v), CLASS_IDS[parts[k]["class"]])
                                   for k, v in p["objects"].items()})

    def camera_frame(self, frame: str, camera: str, intr: Intrinsics) -> CameraFrame:
        folder = self.raw / frame / camera
        size = Expect(size=(intr.width, intr.height), max_parts=64)    # Blender's files, of the camera's size
        chans, _, _ = read_parts(folder / "passes.exr", expect=size)
        bg, _, _ = read_parts(folder / "background.exr", expect=size)
        self.blender_passes[(frame, camera)] = {"depth": _depth(_channel(chans, ".Depth.Z", folder / "passes.exr")),
                                                **vector_flow(chans, folder / "passes.exr")}
        self.aovs[(frame, camera)] = {a: _channel(chans, f".{a}.X", folder / "passes.exr") for a in self.keep_aovs}
        objects, files = {}, {}
        for oid, box in self.info["boxes"][f"{frame}/{camera}"].items():
            name = self.info["object_files"][f"{frame}/{camera}/{oid}"]
            motion = self.info.get("motion_files", {}).get(f"{frame}/{camera}/{oid}", ())
            path = folder / "objects" / name
            if path not in files:                   # participants rendered together share one file
                files[path] = read_parts(path, expect=size)[0]
            od = _object(files[path], path, int(oid), box, intr.shape, motion)
            if od is not None:
                objects[int(oid)] = od
        rgb_path = folder / "rgb.png"
        rgb = read_png(rgb_path, shape=intr.shape) if rgb_path.is_file() else None
        return CameraFrame(camera=camera, frame=frame, intrinsics=intr,
                           depth=self.blender_passes[(frame, camera)]["depth"],
                           instance=_instance(chans, folder / "passes.exr", self.ids),
                           background=_depth(_channel(bg, ".Depth.Z", folder / "background.exr")),
                           objects=objects, rgb=rgb)

    def capture(self) -> InMemoryCapture:
        info = self.capture_info()
        cap = InMemoryCapture(info)
        for frame in info.frames:
            cap.frame_poses[frame] = self.poses(frame)
            for cam, intr in info.cameras.items():
                cap.frames_by_camera[(frame, cam)] = self.camera_frame(frame, cam, intr)
        return cap


def interior_mask(instance: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose 3x3 neighbourhood lies inside the image and shows one instance
    (background included): "inside one surface", away from silhouettes."""
    H, W = instance.shape
    out = np.zeros((H, W), bool)
    c = instance[1:-1, 1:-1]
    ok = np.ones_like(c, bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            ok &= instance[1 + dy:H - 1 + dy, 1 + dx:W - 1 + dx] == c
    out[1:-1, 1:-1] = ok
    return out


def agreement(ours: np.ndarray, theirs: np.ndarray, where: np.ndarray, tol: float) -> dict:
    """How ``ours`` matches ``theirs`` over ``where``: count, fraction within ``tol`` (absolute,
    Euclidean over the last axis when there is one), median, p99 and max of the error."""
    err = np.abs(ours - theirs)
    if err.ndim == 3:
        err = np.linalg.norm(err, axis=2)
    e = err[where].astype(np.float64)
    if e.size == 0:
        return {"pixels": 0}
    return {"pixels": int(e.size), f"within_{tol:g}": float(np.mean(e <= tol)), "median": float(np.median(e)),
            "p99": float(np.quantile(e, 0.99)), "max": float(e.max())}


def vector_pass_agreement(cap, raw: _Raw) -> dict:
    """Samples of ``cap`` (any capture source) against Blender's own Vector and Depth passes."""
    frames = cap.info.frames
    pairs, depth_rows = [], []
    for cam in cap.info.cameras:
        for i, frame in enumerate(frames):
            cf = cap.camera_frame(frame, cam)
            theirs = raw.blender_passes[(frame, cam)]
            inside = interior_mask(cf.instance) & (cf.depth > 0)
            rel = np.abs(cf.depth - theirs["depth"]) / np.maximum(theirs["depth"], 1e-12)
            depth_rows.append({"camera": cam, "frame": frame, **agreement(rel, np.zeros_like(rel), inside, 1e-4)})
            for direction, j in (("forward", i + 1), ("backward", i - 1)):
                if not 0 <= j < len(frames):
                    continue
                s = compute_sample(cap, frame, frames[j], cam, options=FlowOptions(), direction=direction)
                valid = s.channels["full.valid"] > 0
                row = agreement(s.flow("full"), theirs[direction], inside & valid, 1e-3)
                pairs.append({"camera": cam, "frame": frame, "to": frames[j], "direction": direction, **row})
    return {"standard_flow_vs_vector_pass": {"rows": pairs, "worst_within_1e-3": min(
                (r.get("within_0.001", 1.0) for r in pairs), default=None)},
            "depth_vs_depth_pass": {"rows": depth_rows, "worst_within_1e-4_relative": min(
                (r.get("within_0.0001", 1.0) for r in depth_rows), default=None)},
            "pixels": "interior: 3x3 neighbourhood of one instance (background included), a surface, valid flow"}


def _report(folder: Path, raw: _Raw, seconds: dict) -> dict:
    """Our samples (read back from the written capture) against Blender's own passes, and timings."""
    cap = DirectoryCapture(folder)
    n_cf = len(cap.info.frames) * len(cap.info.cameras)
    return {**vector_pass_agreement(cap, raw), "seconds": seconds,
            "seconds_per_camera_frame": {k: v / max(n_cf, 1) for k, v in seconds.items()}}


def _write_blender_passes(folder: Path, raw: _Raw, compression: str) -> None:
    for (frame, cam), p in raw.blender_passes.items():
        write_channels(folder / "frames" / frame / cam / BLENDER_FILE, {
            "depth.Z": p["depth"], "forward.u": p["forward"][..., 0], "forward.v": p["forward"][..., 1],
            "backward.u": p["backward"][..., 0], "backward.v": p["backward"][..., 1]}, compression)


def blender_capture(blend, out, *, cameras=None, frames=None, resolution=None, samples: int = 16,
                    progress=None, report: bool = True) -> dict:
    """Render ``blend`` (an animated Blender scene) into the capture folder ``out``.

    Parameters
    ----------
    blend : path
        The ``.blend`` file. Traffic participants are the objects with a custom property
        ``asdflow_class`` (a class of the table, e.g. ``'car'``) and their descendants without one.
    out : path
        The capture folder, replaced as a whole when the capture succeeds.
    cameras : list of str, optional
        Camera object names (default: every camera object, in name order).
    frames : (int, int), optional
        First and last Blender frame, both included (default: the scene's frame range).
    resolution : (int, int), optional
        Width and height (default: the scene's, times its percentage).
    samples : int
        Cycles samples of the RGB render (0: no RGB).
    progress : callable, optional
        ``progress(done, total)`` per rendered camera-frame.
    report : bool
        Compute ``blender_report.json`` (samples against Blender's own Vector and Depth passes).

    Returns
    -------
    dict
        The report (timings; with ``report``, the agreement figures).
    """
    where = check_blend_file(blend)
    check_capture_target(out, (BLENDER_FILE, REPORT_FILE))        # before Blender renders for minutes
    if samples < 0:
        raise InputError(f"samples must be 0 or more, got {samples}", param="samples")
    out = Path(out)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="asdflow-blender-raw-") as tmp:
        job = {"blend": str(where.resolve()), "raw": tmp,
               "cameras": list(cameras) if cameras else None, "frames": list(frames) if frames else None,
               "resolution": list(resolution) if resolution else None, "samples": int(samples),
               "classes": list(PARTICIPANT_CLASSES)}
        run_worker(job, where=where, progress=progress)
        t_render = time.perf_counter() - t0
        raw = _Raw(Path(tmp), where)
        cap = raw.capture()
        seconds = {"render": t_render, **{f"render.{k}": v for k, v in raw.info["seconds"].items()}}
        result = {}

        def finish(folder: Path):
            _write_blender_passes(folder, raw, "zip")
            seconds["capture_total"] = time.perf_counter() - t0
            result.update(_report(folder, raw, seconds) if report else {"seconds": seconds})
            write_json(folder / REPORT_FILE, result)

        write_capture(cap, out, also=finish, also_names=(BLENDER_FILE, REPORT_FILE))
    return result
