"""Writer of ``asdflow-capture/1`` directories (object depth as crops with EXR data windows; an
object's per-pixel motion, where it has any, as the ``next.X/Y/Z`` / ``prev.X/Y/Z`` channels of
its file, in the same data window).

The whole capture is written into a temporary sibling directory and renamed into place at the end,
so an interrupted write leaves no half capture; an existing capture is replaced only then.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.exr import write_channels
from ..io import MARKER, staged_replacement, write_json, write_png
from ..geometry import pixel_grid, ray_directions
from .records import MOTION_CHANNELS, CaptureSource


def _as_depth(z: np.ndarray, x0: int, y0: int, K: np.ndarray, depth: str) -> np.ndarray:
    if depth == "z":
        return z
    us, vs = pixel_grid(x0, y0, z.shape[1], z.shape[0])
    norm = np.linalg.norm(ray_directions(us.ravel(), vs.ravel(), K), axis=1).reshape(z.shape)
    return (z * norm).astype(np.float32)


#: what a capture folder holds: the files of a camera frame (a frame folder's own: poses.json)
FRAME_FILES = {"depth.exr", "background.exr", "instance.png", "semantic.png", "rgb.png"}


#: the files and folders a capture writer makes, relative to the capture folder
_OURS_FILE = re.compile(r"capture\.json|%s|frames/[^/]+/poses\.json|frames/[^/]+/[^/]+/(%s|objects/\d+\.exr)"
                        % (re.escape(MARKER), "|".join(re.escape(n) for n in sorted(FRAME_FILES))))
_OURS_DIR = re.compile(r"frames(/[^/]+(/[^/]+(/objects)?)?)?")


def foreign_entries(root: Path, also_names=()) -> list[Path]:
    """The files and folders under ``root`` that no capture writer made (what replacing the
    folder would delete): anything but ``capture.json``, ``frames/{frame}/poses.json``,
    ``frames/{frame}/{camera}/`` with :data:`FRAME_FILES` and ``objects/{id}.exr``, and the
    top-level files of ``also_names`` (a writer's extra files, e.g. Blender's passes). A symbolic
    link is never ours."""
    out = []
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_symlink():
            ours = False
        elif p.is_dir():
            ours = _OURS_DIR.fullmatch(rel) is not None
        else:
            ours = _OURS_FILE.fullmatch(rel) is not None or rel in also_names
        if not ours and not any(q in out for q in p.parents):     # a foreign folder, not each file in it
            out.append(p)
    return out


def check_capture_target(root, also_names=()) -> None:
    """``root`` may be replaced by a capture: absent, empty, or a capture folder holding nothing
    but a capture's files; else :class:`InputError` naming the first file we did not write (a
    capture folder is replaced as a whole, and must never take a user's files with it)."""
    root = Path(root)
    if not root.is_dir():
        return
    if not any(root.iterdir()):
        return
    if not (root / "capture.json").is_file():
        first = sorted(root.iterdir())[0]
        raise InputError(f"the capture folder is not empty and holds no capture (capture.json; it holds "
                         f"{first.name!r}): give a new or empty folder", root)
    foreign = foreign_entries(root, also_names)
    if foreign:
        raise InputError(f"the capture folder holds {len(foreign)} file(s) no capture writer made (first: "
                         f"{foreign[0].relative_to(root)}), which replacing it would delete: move them, or "
                         f"give another folder", root)


def write_capture(source: CaptureSource, root, compression: str = "zip", depth: str = "z", *,
                  also=None, also_names=()) -> Path:
    """Write every frame and camera of ``source`` to ``root``; returns ``root``.

    ``depth='range'`` stores Euclidean range along each pixel's ray instead of z-depth.
    ``also(folder)``, when given, runs on the staged capture folder before it is moved into place
    (a writer's extra files go there, at the top, named in ``also_names``; an exception leaves
    nothing behind). An earlier capture in ``root`` is replaced whole; a folder holding anything
    else is refused (:func:`check_capture_target`).
    """
    if depth not in ("z", "range"):
        raise ValueError(f"depth must be 'z' or 'range', got {depth!r}")
    root = Path(root)
    check_capture_target(root, also_names)

    def layout(folder: Path) -> list[str]:            # a capture written before the marker existed
        return [p.relative_to(folder).as_posix() for p in foreign_entries(folder, also_names)]
    with staged_replacement(root, "capture folder", kind="capture", layout=layout, whose="a capture") as tmp:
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
                        | ({"parts": [m.tolist() for m in o.parts]} if o.parts else {})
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
                if od.part is not None:
                    channels["part"] = od.part
                write_channels(cdir / "objects" / f"{oid}.exr", channels, compression,
                               data_window=(x0, y0, x1 - 1, y1 - 1), display_size=(cam.width, cam.height))
            if cf.semantic is not None:
                write_png(cdir / "semantic.png", cf.semantic.astype(np.uint16))
            if cf.rgb is not None:
                write_png(cdir / "rgb.png", cf.rgb)


__all__ = ["FRAME_FILES", "check_capture_target", "foreign_entries", "write_capture"]
