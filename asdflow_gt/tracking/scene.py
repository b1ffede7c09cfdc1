"""An analytic scene for tracking: a car passes fully behind a parked truck and re-emerges.

World frame as in :mod:`asdflow_gt.analytic` (x forward, y left, z up). One static camera
``front`` at (0, 0, 1.5) looks along +x over a ground plane with a wall at x = 60:

* instance 1, class 4 (truck): a static box 1 x 3 x 3 m centred at (8, 0, 1.5);
* instance 2, class 3 (car): a sphere of radius 0.8 at x = 14, z = 0.9, crossing from y = +3.8 to
  y = -3.8 at constant speed; it is fully hidden behind the truck while |y| < ~1.8 m (with 7
  frames: frames 2-4) and less than half visible at |y| = 2.53 m (frames 1 and 5, on opposite
  sides of the truck);
* instance 3, class 1 (person): a sphere of radius 0.5 walking towards the camera at y = -3.5,
  never occluded.

The car is the case amodal mask propagation is for: its visible mask shrinks to nothing and
reappears on the far side of the truck, while its amodal mask keeps its shape.
"""
from __future__ import annotations

import numpy as np

from ..analytic import AnalyticCapture, AnalyticObject, AnalyticScene, Box, Plane, Sphere, camera_pose, pose
from ..capture.records import Intrinsics

__all__ = ["occlusion_capture", "occlusion_scene"]


def occlusion_scene(width: int = 96, height: int = 72, n_frames: int = 7) -> AnalyticScene:
    """The scene above with ``n_frames`` frames (>= 2) of a ``width`` x ``height`` camera."""
    if n_frames < 2:
        raise ValueError(f"n_frames must be >= 2, got {n_frames}")
    f = 0.8 * width
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    cam = camera_pose((0.0, 0.0, 1.5))
    ys = np.linspace(3.8, -3.8, n_frames)
    objects = (
        AnalyticObject(1, 4, Box((0.5, 1.5, 1.5)), tuple(pose(None, (8.0, 0.0, 1.5)) for _ in range(n_frames))),
        AnalyticObject(2, 3, Sphere(0.8), tuple(pose(None, (14.0, float(y), 0.9)) for y in ys)),
        AnalyticObject(3, 1, Sphere(0.5), tuple(pose(None, (11.0 - 0.3 * i, -3.5, 0.6)) for i in range(n_frames))),
    )
    return AnalyticScene(cameras={"front": Intrinsics(width, height, K)},
                         camera_poses={"front": tuple(cam for _ in range(n_frames))},
                         background=(Plane((0, 0, 1), 0.0), Plane((1, 0, 0), 60.0)),
                         objects=objects, n_frames=n_frames, sequence="occlusion_0000")


def occlusion_capture(width: int = 96, height: int = 72, n_frames: int = 7) -> AnalyticCapture:
    return AnalyticCapture(occlusion_scene(width, height, n_frames), seed=0)
