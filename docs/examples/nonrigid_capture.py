"""A minimal capture with a non-rigid object: per-pixel motion (``next.*`` / ``prev.*``).

    python docs/examples/nonrigid_capture.py OUT_DIR
    asdflow-gt check-capture OUT_DIR
    asdflow-gt from-capture OUT_DIR --out SAMPLES --direction both

The scene of ``minimal_capture.py`` (one camera at the world origin, world = camera frame; a wall
10 m away), with one participant: a person 3 m away who stands still (its pose never changes)
while its lower half, the "legs" (a 0.8 m x 1 m rectangle), steps 0.2 m to the right per frame;
the upper half stays. No single pose describes that, so the person's file carries, at every pixel
of its amodal mask, where that surface point is at the next (and previous) frame, in the
person's coordinates at that frame. The legs' flow is f * 0.2 m / 3 m = 3.33 px (forward; -3.33
px backward), the upper half's 0.
"""
import sys

import numpy as np

from asdflow_gt.capture import (CameraFrame, CaptureInfo, FramePoses, InMemoryCapture, Intrinsics,
                                ObjectDepth, ObjectPose, write_capture)

W, H, F = 64, 48, 50.0
K = np.array([[F, 0.0, (W - 1) / 2], [0.0, F, (H - 1) / 2], [0.0, 0.0, 1.0]])
CAMERA = Intrinsics(W, H, K)
PERSON, Z = 1, 3.0                    # instance id; the person's distance (m)
FRAMES = ["000000", "000001", "000002"]
STEP = 0.2                            # metres the legs move right per frame, in the person's frame
WORLD_FROM_PERSON = np.eye(4)
WORLD_FROM_PERSON[:3, 3] = (0.0, 0.0, Z)      # the person's origin: 3 m ahead (it stands still)


def person(i):
    """(H, W) float32 depth of the person at frame i, and its surface points (H, W, 3) in its own
    frame (x right, y down, z away from the camera; origin at its centre)."""
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    x, y = (u - K[0, 2]) / F * Z, (v - K[1, 2]) / F * Z          # points of the plane z = 3 m
    upper = (np.abs(x) <= 0.4) & (y >= -1.0) & (y < 0.0)
    legs = (np.abs(x - STEP * i) <= 0.4) & (y >= 0.0) & (y <= 1.0)
    depth = np.where(upper | legs, Z, 0.0).astype(np.float32)
    points = np.stack([x, y, np.zeros_like(x)], axis=-1)            # object frame = world - (0, 0, 3)
    return depth, points, legs


def motion(points, legs, di):
    """Where each surface point is ``di`` frames later, in the person's frame then: the legs moved
    by STEP * di along x, the upper half where it was. float32, as the capture stores it."""
    moved = points.copy()
    moved[legs, 0] += STEP * di
    return moved.astype(np.float32)


def frame(i, name):
    poses = FramePoses({"front": np.eye(4)}, {PERSON: ObjectPose(WORLD_FROM_PERSON, class_id=24)})
    depth_person, points, legs = person(i)
    background = np.full((H, W), 10.0, np.float32)
    depth = np.where(depth_person > 0, depth_person, background)
    instance = (depth_person > 0).astype(np.uint16) * PERSON
    nxt = motion(points, legs, +1) if i + 1 < len(FRAMES) else None    # the last frame has no next.*
    prev = motion(points, legs, -1) if i > 0 else None                 # the first frame no prev.*
    od = ObjectDepth(PERSON, 0, 0, depth_person, next_points=nxt, prev_points=prev).tight()
    return poses, CameraFrame("front", name, CAMERA, depth=depth, instance=instance, background=background,
                              objects={PERSON: od})


def nonrigid_capture() -> InMemoryCapture:
    info = CaptureInfo(sequence="nonrigid", cameras={"front": CAMERA}, frames=FRAMES, classes={24: "person"})
    capture = InMemoryCapture(info)
    for i, name in enumerate(FRAMES):
        capture.frame_poses[name], capture.frames_by_camera[(name, "front")] = frame(i, name)
    return capture


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(f"usage: python {sys.argv[0]} OUT_DIR")
    print(f"capture written to {write_capture(nonrigid_capture(), sys.argv[1])}")
