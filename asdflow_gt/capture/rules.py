"""The rules every capture source must pass, whoever made it (a directory on disk, a renderer's
memory): valid depth, and the cross-file rules of one camera frame (visible ids have a pose and
an amodal depth file; visible pixels lie in their object's amodal mask with agreeing depth, up
to a small tolerance; per-pixel motion, where an object has it, is finite inside its amodal
mask). Errors name the file and say what was wrong.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    from .records import CameraFrame, FramePoses

#: visible pixels of an object whose amodal depth disagrees (or is missing) beyond this many
#: (max of an absolute count and a fraction of the visible pixels) make the capture invalid.
MISMATCH_ABS = 3
MISMATCH_FRAC = 0.002


#: two depths of one surface agree when |d_full - d_obj| <= DEPTH_REL_TOL * d_full + DEPTH_ABS_TOL
DEPTH_REL_TOL = 1e-4
DEPTH_ABS_TOL = 1e-4     # metres


def depth_agrees(d_full: np.ndarray, d_obj: np.ndarray) -> np.ndarray:
    """The capture format's agreement test (elementwise): |d_full - d_obj| <= 1e-4 d_full + 1e-4 m."""
    return np.abs(d_full - d_obj) <= DEPTH_REL_TOL * d_full + DEPTH_ABS_TOL


def check_depth(depth: np.ndarray, path) -> np.ndarray:
    """Reject NaN, negative and -inf depth (with pixel counts); map +inf to 0. Returns float32."""
    d = np.asarray(depth)
    if d.dtype != np.float32:
        raise InputError(f"depth channel Z must be float32, got {d.dtype}", path)
    nan = int(np.count_nonzero(np.isnan(d)))
    neg = int(np.count_nonzero(d < 0))
    if nan or neg:
        parts = [f"{nan} NaN pixel(s)" if nan else "", f"{neg} negative or -inf pixel(s)" if neg else ""]
        raise InputError("invalid depth: " + ", ".join(p for p in parts if p), path)
    return np.where(np.isinf(d), np.float32(0), d).astype(np.float32, copy=False)


def check_motion(od, path) -> None:
    """Per-pixel motion (``next.*`` / ``prev.*``) of an :class:`~.records.ObjectDepth` must be
    finite wherever its amodal mask is set (outside, values are ignored)."""
    for which in ("next", "prev"):
        points = od.motion(which)
        if points is None:
            continue
        bad = int(np.count_nonzero(od.mask & ~np.isfinite(points).all(axis=-1)))
        if bad:
            raise InputError(f"object {od.instance_id}: {which}.X/Y/Z is NaN or infinite at {bad} pixel(s) "
                             f"of its amodal mask", path)


def check_parts(od, n_parts: int, path) -> None:
    """The ``part`` channel of an :class:`~.records.ObjectDepth`, where it has one, names a piece
    its pose lists (0 = the body, 1..``n_parts``) at every pixel of its amodal mask."""
    if od.part is None:
        return
    bad = int(np.count_nonzero(od.mask & (od.part > n_parts)))
    if bad:
        raise InputError(f"object {od.instance_id}: the part channel names a piece beyond the {n_parts} its pose "
                         f"lists (key 'parts' of poses.json) at {bad} pixel(s) of its amodal mask", path)


def check_camera_frame(cf: "CameraFrame", poses: "FramePoses", where) -> None:
    """Cross-file rules of one camera frame. ``where(part)`` names the file of part
    ('instance', 'poses', or an object id) for the message."""
    if cf.camera not in poses.world_from_camera:
        raise InputError(f"no world_from_camera for camera {cf.camera!r}", where("poses"))
    for oid, od in cf.objects.items():
        if oid not in poses.objects:
            raise InputError(f"object {oid} has a depth file but is not listed in poses.json", where(oid))
        check_motion(od, where(oid))
        check_parts(od, len(poses.objects[oid].parts), where(oid))
    ids, counts = np.unique(cf.instance, return_counts=True)
    for oid, count in zip(ids.tolist(), counts.tolist()):
        if oid == 0:
            continue
        if oid not in poses.objects:
            raise InputError(f"instance id {oid} is visible ({count} px) but not listed in poses.json",
                             where("instance"))
        od = cf.objects.get(oid)
        if od is None:
            raise InputError(f"instance id {oid} is visible ({count} px) but has no objects/{oid}.exr",
                             where("instance"))
        x0, y0, x1, y1 = od.window
        vis_full = cf.instance == oid
        inside = vis_full[y0:y1, x0:x1]
        outside = count - int(np.count_nonzero(inside))
        vis = inside & od.mask
        missing = int(np.count_nonzero(inside & ~od.mask)) + outside
        disagree = int(np.count_nonzero(~depth_agrees(cf.depth[y0:y1, x0:x1][vis], od.depth[vis])))
        allowed = max(MISMATCH_ABS, int(MISMATCH_FRAC * count))
        if missing > allowed:
            raise InputError(f"object {oid}: {missing} of its {count} visible pixels lie outside its amodal "
                             f"mask (allowed {allowed})", where(oid))
        if disagree > allowed:
            raise InputError(f"object {oid}: {disagree} of its {count} visible pixels have a depth that "
                             f"disagrees with the full-scene depth (allowed {allowed})", where(oid))


__all__ = ["DEPTH_ABS_TOL", "DEPTH_REL_TOL", "MISMATCH_ABS", "MISMATCH_FRAC", "check_camera_frame", "check_depth",
           "check_motion", "check_parts",
           "depth_agrees"]
