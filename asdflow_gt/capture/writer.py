"""Writer of ``asdflow-capture/1`` directories (object depth as crops with EXR data windows; an
object's per-pixel motion, where it has any, as the ``next.X/Y/Z`` / ``prev.X/Y/Z`` channels of
its file, in the same data window).

The whole capture is written into a temporary sibling directory and renamed into place at the end,
so an interrupted write leaves no half capture; an existing capture is replaced only then.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.exr import write_channels
from ..io import staged_replacement, write_json, write_png
from ..geometry import pixel_grid, ray_directions
from .records import MOTION_CHANNELS, CaptureSource


def _as_depth(z: np.ndarray, x0: int, y0: int, K: np.ndarray, depth: str) -> np.ndarray:
    if depth == "z":
        return z
    us, vs = pixel_grid(x0, y0, z.shape[1], z.shape[0])
    norm = np.linalg.norm(ray_directions(us.ravel(), vs.ravel(), K), axis=1).reshape(z.shape)
    return (z * norm).astype(np.float32)


def write_capture(source: CaptureSource, root, compression: str = "zip", depth: str = "z", *,
                  also=None) -> Path:
    """Write every frame and camera of ``source`` to ``root``; returns ``root``.

    ``depth='range'`` stores Euclidean range along each pixel's ray instead of z-depth.
    ``also(folder)``, when given, runs on the staged capture folder before it is moved into place
    (a writer's extra files go there; an exception leaves nothing behind).
    """
    if depth not in ("z", "range"):
        raise ValueError(f"depth must be 'z' or 'range', got {depth!r}")
    root = Path(root)
    with staged_replacement(root, "capture folder") as tmp:
        _write_frames(source, tmp, compression, depth)
        if also is not None:
            also(tmp)
    return root


def _write_frames(source: CaptureSource, tmp: Path, compression: str, depth: str) -> None:
    info = source.info
    meta = info.to_json()
    meta["depth"] = depth
    write_json(tmp / "capture.json", meta)
    for frame in info.frames:
        fdir = tmp / "frames" / frame
        fdir.mkdir(parents=True)
        poses = source.poses(frame)
        write_json(fdir / "poses.json", {
            "world_from_camera": {k: v.tolist() for k, v in poses.world_from_camera.items()},
            "objects": {str(k): {"world_from_object": o.world_from_object.tolist(), "class_id": o.class_id}
                        for k, o in poses.objects.items()},
        })
        for cam_name, cam in info.cameras.items():
            cf = source.camera_frame(frame, cam_name)
            cdir = fdir / cam_name
            (cdir / "objects").mkdir(parents=True)
            K = cam.K
            write_channels(cdir / "depth.exr", {"Z": _as_depth(cf.depth, 0, 0, K, depth)}, compression)
            write_channels(cdir / "background.exr", {"Z": _as_depth(cf.background, 0, 0, K, depth)}, compression)
            write_png(cdir / "instance.png", cf.instance.astype(np.uint16))
            for oid, od in cf.objects.items():
                x0, y0, x1, y1 = od.window
                channels = {"Z": _as_depth(od.depth, x0, y0, K, depth)}
                for which, names in MOTION_CHANNELS.items():
                    points = od.motion(which)
                    if points is not None:
                        channels.update({n: np.ascontiguousarray(points[..., k]) for k, n in enumerate(names)})
                write_channels(cdir / "objects" / f"{oid}.exr", channels, compression,
                               data_window=(x0, y0, x1 - 1, y1 - 1), display_size=(cam.width, cam.height))
            if cf.semantic is not None:
                write_png(cdir / "semantic.png", cf.semantic.astype(np.uint16))
            if cf.rgb is not None:
                write_png(cdir / "rgb.png", cf.rgb)


__all__ = ["write_capture"]
