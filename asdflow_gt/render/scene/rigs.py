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
========  ======================================================================================

A preset resized to another image size (``--resolution``) keeps its field of view
(:meth:`.records.CameraSpec.resized`).
"""
from __future__ import annotations

from .records import CameraSpec

__all__ = ["DEFAULT_RIG", "KITTI_FRAME_RATE_HZ", "KITTI_INTRINSICS", "KITTI_SIZE", "RIG_PRESETS", "kitti_cameras",
           "paper_cameras", "preset_cameras"]

DEFAULT_RIG = "paper"
#: (fx, fy, cx, cy) of KITTI's left colour camera, pixels
KITTI_INTRINSICS = (721.5, 721.5, 609.6, 172.9)
KITTI_SIZE = (1242, 375)
KITTI_HEIGHT_M = 1.65
KITTI_FRAME_RATE_HZ = 10.0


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


#: preset name -> function returning its cameras at their own size
RIG_PRESETS = {"paper": paper_cameras, "kitti": kitti_cameras}


def preset_cameras(name: str, size: tuple[int, int] | None = None) -> tuple:
    """The cameras of preset ``name``, resized to ``size`` (width, height) if given.
    Raises ``ValueError`` naming the known presets for an unknown name."""
    if name not in RIG_PRESETS:
        raise ValueError(f"rig preset {name!r} is unknown; known: {', '.join(RIG_PRESETS)}")
    cams = RIG_PRESETS[name]()
    if size is not None and tuple(size) != (cams[0].width, cams[0].height):
        cams = tuple(c.resized(*size) for c in cams)
    return cams
