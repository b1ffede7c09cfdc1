"""Camera rig presets: the cameras a rig carries, by name (``--rig``, a scene file's ``rig.preset``,
a split file's ``rig:``).

========  ======================================================================================
preset    cameras (positions in the ego frame: x forward, y left, z up above the road, metres)
========  ======================================================================================
paper     the paper's four cameras ``front``, ``back``, ``left``, ``right`` at 1.6 m, 90 deg
          horizontal field of view, 480x270 unless resized (the default)
kitti     KITTI's left colour camera (``image_2``) as one camera named ``front``: 1242x375,
          fx = fy = 721.5 px, principal point (609.6, 172.9) (OpenCV convention: the centre of
          pixel (u, v) is at (u, v)), 1.65 m above the road, looking straight ahead; the scene's
          frame rate is KITTI's 10 Hz (:data:`KITTI_FRAME_RATE_HZ`)
kitti-    ``kitti``'s ``front`` and KITTI's right colour camera (``image_3``) as ``front_right``: the
stereo    same intrinsics and rotation (a rectified pair), :data:`KITTI_BASELINE_M` (0.54 m) along
          ``front``'s +x axis (to its right); exactly ``kitti`` with a baseline of 0.54 m
========  ======================================================================================

A stereo rig (:func:`stereo_cameras`, a scene's ``rig.baseline``, a split's ``baseline``) adds to
every camera ``{name}`` a camera ``{name}_right``: the same camera moved ``baseline`` metres along
its own +x axis (OpenCV: x right, y down, z forward), so that ``ego_from_right = ego_from_left @
translation(baseline, 0, 0)``; same intrinsics, image size, rotation and camera model. A point at
depth z in the left camera then lies ``fx * baseline / z`` pixels further left in the right image
(the disparity, on the same row).

A preset resized to another image size (``--resolution``) keeps its field of view
(:meth:`.records.CameraSpec.resized`).
"""
from __future__ import annotations

import dataclasses
import math

from .records import CameraSpec

__all__ = ["DEFAULT_RIG", "KITTI_BASELINE_M", "KITTI_FRAME_RATE_HZ", "KITTI_INTRINSICS", "KITTI_SIZE", "RIG_PRESETS",
           "RIGHT_SUFFIX", "kitti_cameras", "kitti_stereo_cameras", "paper_cameras", "preset_cameras",
           "stereo_cameras"]

DEFAULT_RIG = "paper"
#: (fx, fy, cx, cy) of KITTI's left colour camera, pixels
KITTI_INTRINSICS = (721.5, 721.5, 609.6, 172.9)
KITTI_SIZE = (1242, 375)
KITTI_HEIGHT_M = 1.65
KITTI_FRAME_RATE_HZ = 10.0
#: metres from KITTI's left colour camera (``image_2``) to its right one (``image_3``), along +x
KITTI_BASELINE_M = 0.54
#: the name of a stereo rig's right camera is its left camera's name and this
RIGHT_SUFFIX = "_right"


def paper_cameras(width: int = 480, height: int = 270, hfov_deg: float = 90.0) -> tuple:
    """Front, back, left and right cameras at 1.6 m on the ego car (positions in its frame)."""
    return (CameraSpec("front", (1.9, 0.0, 1.6), 0.0, -2.0, hfov_deg, width, height),
            CameraSpec("back", (-0.9, 0.0, 1.6), 180.0, -2.0, hfov_deg, width, height),
            CameraSpec("left", (0.6, 0.95, 1.6), 90.0, -4.0, hfov_deg, width, height),
            CameraSpec("right", (0.6, -0.95, 1.6), -90.0, -4.0, hfov_deg, width, height))


def kitti_cameras() -> tuple:
    """KITTI's left colour camera, named ``front`` (see the module doc)."""
    fx, fy, cx, cy = KITTI_INTRINSICS
    w, h = KITTI_SIZE
    return (CameraSpec("front", (0.3, 0.0, KITTI_HEIGHT_M), 0.0, 0.0, 81.4, w, h, fx=fx, fy=fy, cx=cx, cy=cy),)


def stereo_cameras(cameras, baseline: float) -> tuple:
    """``cameras`` followed by a right camera ``{name}_right`` for each, ``baseline`` metres along
    that camera's own +x axis (see the module doc). Raises ``ValueError`` naming ``baseline`` where
    it is not a positive finite number or where a right camera's name is already a camera's."""
    if isinstance(baseline, bool) or not isinstance(baseline, (int, float)) \
            or not (math.isfinite(baseline) and baseline > 0):
        raise ValueError(f"baseline must be a positive finite number of metres, got {baseline!r}")
    cameras = tuple(cameras)
    names = {c.name for c in cameras}
    right = []
    for c in cameras:
        name = c.name + RIGHT_SUFFIX
        if name in names:
            raise ValueError(f"baseline: the right camera of {c.name!r} would be named {name!r}, "
                             f"which the rig already has")
        x_axis = c.ego_from_camera[:3, 0]         # the camera's +x (right) in the ego frame
        xyz = tuple(float(p + baseline * a) for p, a in zip(c.xyz, x_axis))
        right.append(dataclasses.replace(c, name=name, xyz=xyz))
    return cameras + tuple(right)


def kitti_stereo_cameras() -> tuple:
    """KITTI's left and right colour cameras, ``front`` and ``front_right`` (see the module doc)."""
    return stereo_cameras(kitti_cameras(), KITTI_BASELINE_M)


#: preset name -> function returning its cameras at their own size
RIG_PRESETS = {"paper": paper_cameras, "kitti": kitti_cameras, "kitti-stereo": kitti_stereo_cameras}


def preset_cameras(name: str, size: tuple[int, int] | None = None) -> tuple:
    """The cameras of preset ``name``, resized to ``size`` (width, height) if given.
    Raises ``ValueError`` naming the known presets for an unknown name."""
    if name not in RIG_PRESETS:
        raise ValueError(f"rig preset {name!r} is unknown; known: {', '.join(RIG_PRESETS)}")
    cams = RIG_PRESETS[name]()
    if size is not None and tuple(size) != (cams[0].width, cams[0].height):
        cams = tuple(c.resized(*size) for c in cams)
    return cams
