"""Point tracks in the layouts other point trackers read: TAP-Vid's DAVIS pickle (``tapvid``),
TAPVid-3D's per-video archive (``tapvid3d``), PointOdyssey's sequence folder (``pointodyssey``)
and CoTracker's Kubric training folder (``cotracker``); ``ours`` is ``tracks.npz``
(:mod:`.files`). docs/point-tracks.md gives every file, key and pixel convention.

Every layout holds the frames too. A frame without RGB becomes a mid-grey placeholder, counted
(as the exports' ``--missing-rgb grey``). Positions a layout cannot hold as NaN (behind the camera,
no pose) are written as 0 and flagged not visible. The bytes depend on the tracks and the capture
only: archives have a fixed time stamp and member order.
"""
from __future__ import annotations

import io
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..capture.records import CaptureSource
from ..geometry import invert_pose, transform_points
from ..io import write_file, write_image, write_png
from .files import npz_bytes, write_tracks
from .tracks import RASTER_OFFSET, PointTracks

LAYOUTS = ("ours", "tapvid", "tapvid3d", "pointodyssey", "cotracker")
#: the value of every channel of a placeholder frame
GREY = 128
JPEG_QUALITY = 95
#: PointOdyssey's 16-bit depth PNG: ``value = metres * 65535 / 1000`` (its readers: ``/ 65535 * 1000``)
POINTODYSSEY_DEPTH_SCALE = 65535.0 / 1000.0
TAPVID_FILE = "tapvid.pkl"


@dataclass(frozen=True)
class Video:
    """One camera of a sequence as the layouts need it: the tracks, T RGB frames (placeholders in),
    T depth maps (metres, 0 = no surface), T world_from_camera poses and our K."""
    tracks: PointTracks
    rgb: tuple
    depth: tuple
    world_from_camera: np.ndarray
    K: np.ndarray
    placeholders: int
    instance: tuple = ()

    @property
    def name(self) -> str:
        return f"{self.tracks.sequence}_{self.tracks.camera}"

    @property
    def size(self) -> tuple[int, int]:
        """(W, H)"""
        h, w = self.depth[0].shape
        return w, h


def video_of(capture: CaptureSource, tracks: PointTracks) -> Video:
    """The frames, depth and poses of ``tracks``' camera in ``capture``."""
    rgb, depth, poses, instance, missing = [], [], [], [], 0
    for frame in tracks.frames:
        cf = capture.camera_frame(frame, tracks.camera)
        if cf.rgb is None:
            missing += 1
            rgb.append(np.full(cf.depth.shape + (3,), GREY, np.uint8))
        else:
            rgb.append(cf.rgb)
        depth.append(cf.depth)
        instance.append(cf.instance)
        poses.append(np.asarray(capture.poses(frame).world_from_camera[tracks.camera], np.float64))
    K = np.asarray(capture.info.cameras[tracks.camera].K, np.float64)
    return Video(tracks, tuple(rgb), tuple(depth), np.stack(poses), K, missing, tuple(instance))


def _finite(a: np.ndarray) -> np.ndarray:
    """``a`` as float32 with every position holding a NaN set to 0."""
    return np.where(np.isnan(a).any(axis=-1, keepdims=True), 0, a).astype(np.float32)


def raster_K(K: np.ndarray) -> np.ndarray:
    """Our K with its principal point moved to the raster convention (+0.5)."""
    out = np.array(K, np.float64)
    out[0, 2] += RASTER_OFFSET
    out[1, 2] += RASTER_OFFSET
    return out


def _npz(members: dict) -> bytes:
    """A ``.npz`` with a fixed time stamp and member order; object arrays are pickled."""
    return npz_bytes(members, pickle_objects=True)


def _jpeg(rgb: np.ndarray) -> bytes:
    import cv2        # here, not at import (see asdflow_gt.io.write_image)
    ok, data = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise OSError("cannot encode a JPEG frame")
    return data.tobytes()


def _write_jpeg(path: Path, rgb: np.ndarray) -> None:
    import cv2
    write_image(path, np.ascontiguousarray(rgb[..., ::-1]), (cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY))


# ------------------------------------------------------------------ the layouts
def tapvid_entry(v: Video) -> dict:
    """TAP-Vid DAVIS's entry: video uint8 (T, H, W, 3), points float32 (N, T, 2) ``(x, y)`` raster
    divided by (W, H), occluded bool (N, T)."""
    w, h = v.size
    return {"video": np.stack(v.rgb),
            "points": (_finite(v.tracks.target_points) / np.array([w, h], np.float32)).astype(np.float32),
            "occluded": v.tracks.occluded.astype(bool)}


def write_tapvid(videos, out) -> list[Path]:
    data = {v.name: tapvid_entry(v) for v in videos}
    return [write_file(Path(out) / TAPVID_FILE, pickle.dumps(data, protocol=4))]


def tapvid3d_members(v: Video) -> dict:
    tr = v.tracks
    K = raster_K(v.K)
    q = tr.query_points
    jpegs = np.empty(len(v.rgb), dtype=object)
    jpegs[:] = [_jpeg(im) for im in v.rgb]
    return {"images_jpeg_bytes": jpegs,
            "fx_fy_cx_cy": np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]], np.float32),
            "tracks_XYZ": _finite(tr.points_3d).transpose(1, 0, 2).copy(),
            "visibility": ~tr.occluded.T,
            "queries_xyt": np.stack([q[:, 2], q[:, 1], q[:, 0]], axis=1).astype(np.float32),
            "extrinsics_w2c": np.stack([invert_pose(p) for p in v.world_from_camera]).astype(np.float32)}


def write_tapvid3d(videos, out) -> list[Path]:
    return [write_file(Path(out) / f"{v.name}.npz", _npz(tapvid3d_members(v))) for v in videos]


def pointodyssey_members(v: Video) -> dict:
    tr = v.tracks
    T = tr.n_frames
    world = np.stack([transform_points(v.world_from_camera[t], tr.points_3d[:, t].astype(np.float64))
                      for t in range(T)]) if tr.n_tracks else np.zeros((T, 0, 3))
    valid = ~np.isnan(tr.target_points).any(axis=-1) & ~tr.behind_camera
    return {"trajs_2d": _finite(tr.target_points).transpose(1, 0, 2).copy(),
            "trajs_3d": _finite(world),
            "visibs": ~tr.occluded.T,
            "valids": valid.T.copy(),
            "visibilities": np.where(valid.T, (~tr.occluded.T).astype(np.uint8), np.uint8(2)).astype(np.uint8),
            "intrinsics": np.repeat(raster_K(v.K)[None], T, axis=0).astype(np.float32),
            "extrinsics": np.stack([invert_pose(p) for p in v.world_from_camera]).astype(np.float32)}


def pointodyssey_mask(instance: np.ndarray) -> np.ndarray:
    """PointOdyssey's 8-bit segmentation PNG (its readers look for edges in it): 1 for the static
    world and the sky, ``2 + id % 254`` for participant ``id``; never 0, which its readers fill in
    as fog."""
    ids = instance.astype(np.int64)
    return np.where(ids > 0, 2 + ids % 254, 1).astype(np.uint8)


def pointodyssey_normals(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 camera-frame surface normals from ``depth`` (the cross product of the
    unprojected points' differences along rows and columns, turned to face the camera), stored
    as ``(n + 1) * 127.5``; 0 where there is no surface."""
    h, w = depth.shape
    vs, us = np.mgrid[0:h, 0:w].astype(np.float64)
    z = np.where(np.isfinite(depth) & (depth > 0), depth, 0).astype(np.float64)
    pts = np.stack([(us - K[0, 2]) * z / K[0, 0], (vs - K[1, 2]) * z / K[1, 1], z], axis=-1)
    du, dv = np.gradient(pts, axis=1), np.gradient(pts, axis=0)
    n = np.cross(du, dv)
    n *= np.where((n * pts).sum(axis=-1, keepdims=True) > 0, -1.0, 1.0)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)
    out = np.clip(np.rint((n + 1.0) * 127.5), 0, 255).astype(np.uint8)
    out[z <= 0] = 0
    return out


def pointodyssey_depth(depth: np.ndarray) -> np.ndarray:
    """PointOdyssey's 16-bit depth: metres * 65535 / 1000, rounded, clamped to [0, 65535]; no
    surface (0 or not finite) = 0."""
    z = np.where(np.isfinite(depth) & (depth > 0), depth, 0).astype(np.float64)
    return np.clip(np.rint(z * POINTODYSSEY_DEPTH_SCALE), 0, 65535).astype(np.uint16)


def write_pointodyssey(videos, out) -> list[Path]:
    paths = []
    for v in videos:
        folder = Path(out) / v.name
        for t, (rgb, depth) in enumerate(zip(v.rgb, v.depth)):
            _write_jpeg(folder / "rgbs" / f"rgb_{t:05d}.jpg", rgb)
            write_png(folder / "depths" / f"depth_{t:05d}.png", pointodyssey_depth(depth))
            write_png(folder / "masks" / f"mask_{t:05d}.png", pointodyssey_mask(v.instance[t]))
            _write_jpeg(folder / "normals" / f"normal_{t:05d}.jpg", pointodyssey_normals(depth, v.K))
        members = pointodyssey_members(v)
        paths.append(write_file(folder / "anno.npz", _npz(members)))
        paths.append(write_file(folder / "info.npz", _npz({"trajs_3d": np.array(members["trajs_3d"].shape, np.int64)})))
    return paths


def cotracker_annotation(v: Video) -> dict:
    """CoTracker's Kubric ``.npy`` dict: coords float32 (N, T, 2) raster ``(x, y)``, and under
    ``visibility`` the occlusion flags (N, T): CoTracker's reader takes ``np.logical_not`` of it."""
    return {"coords": _finite(v.tracks.target_points), "visibility": v.tracks.occluded.astype(bool)}


def write_cotracker(videos, out) -> list[Path]:
    paths = []
    for v in videos:
        folder = Path(out) / v.name
        digits = max(3, len(str(len(v.rgb) - 1)))
        for t, rgb in enumerate(v.rgb):
            write_png(folder / "frames" / f"{t:0{digits}d}.png", rgb)
        buf = io.BytesIO()
        np.save(buf, np.array(cotracker_annotation(v), dtype=object), allow_pickle=True)
        paths.append(write_file(folder / f"{v.name}.npy", buf.getvalue()))
    return paths


_WRITERS = {"tapvid": write_tapvid, "tapvid3d": write_tapvid3d, "pointodyssey": write_pointodyssey,
            "cotracker": write_cotracker}


def write_layout(layout: str, capture: CaptureSource, tracks, out) -> dict:
    """Write ``tracks`` (one record per camera) in ``layout`` under ``out``; returns
    ``{'frames': ..., 'placeholder_images': ...}`` per camera name (placeholders: 0 for ``ours``)."""
    if layout == "ours":
        for tr in tracks:
            write_tracks(tr, out)
        return {tr.camera: {"frames": tr.n_frames, "placeholder_images": 0} for tr in tracks}
    if layout not in _WRITERS:
        raise ValueError(f"unknown layout {layout!r}")
    videos = [video_of(capture, tr) for tr in tracks]
    _WRITERS[layout](videos, out)
    return {v.tracks.camera: {"frames": v.tracks.n_frames, "placeholder_images": v.placeholders} for v in videos}


__all__ = ["GREY", "JPEG_QUALITY", "LAYOUTS", "POINTODYSSEY_DEPTH_SCALE", "TAPVID_FILE", "Video",
           "cotracker_annotation", "pointodyssey_depth", "pointodyssey_mask", "pointodyssey_normals", "pointodyssey_members", "raster_K", "tapvid3d_members",
           "tapvid_entry", "video_of", "write_cotracker", "write_layout", "write_pointodyssey", "write_tapvid",
           "write_tapvid3d"]
