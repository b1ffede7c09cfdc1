"""A minimal ``asdflow-capture/1`` capture, built in numpy and written with the capture writer.

    python docs/examples/minimal_capture.py OUT_DIR
    asdflow-gt check-capture OUT_DIR
    asdflow-gt from-capture OUT_DIR --out SAMPLES
    asdflow-gt verify SAMPLES

One OpenCV camera (64 x 48 pixels, f = 50 px) stands at the world origin, so the world frame is the
camera frame here (x right, y down, z forward), and looks at a wall 10 m away. A car (a 2 m square
facing the camera, 5 m away) drives 0.5 m to the right per frame behind a person (0.8 m x 2 m,
3 m away) who stands still. Depth is computed exactly at the integer pixel centres, so the car's
flow is f * 0.5 m / 5 m = 5 px everywhere on it, its hidden part included.
"""
import sys

import numpy as np

from asdflow_gt.capture import (CameraFrame, CaptureInfo, FramePoses, InMemoryCapture, Intrinsics,
                                ObjectDepth, ObjectPose, write_capture)

W, H, F = 64, 48, 50.0
K = np.array([[F, 0.0, (W - 1) / 2], [0.0, F, (H - 1) / 2], [0.0, 0.0, 1.0]])  # centre of the image
CAMERA = Intrinsics(W, H, K)
CAR, PERSON = 1, 2                      # instance ids (positive; 0 is the background)
CLASSES = {26: "car", 24: "person"}     # class id -> name (the project's table, docs/classes.md)
FRAMES = ["000000", "000001", "000002"]


def translation(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def rectangle(world_from_object, half_width, half_height):
    """(H, W) float32 z-depth of a rectangle facing the camera, centred on the object's origin;
    0 (no surface) outside it. Sampled at the pixel centres (u, v) = (column, row)."""
    cx, cy, z = world_from_object[:3, 3]               # world = camera frame in this example
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    x, y = (u - K[0, 2]) / F * z, (v - K[1, 2]) / F * z   # the point of the plane at depth z
    inside = (np.abs(x - cx) <= half_width) & (np.abs(y - cy) <= half_height)
    return np.where(inside, z, 0.0).astype(np.float32)


def frame(i, name):
    """The poses and the camera frame of frame ``i``."""
    objects = {CAR: ObjectPose(translation(-1.0 + 0.5 * i, 0.0, 5.0), class_id=26),
               PERSON: ObjectPose(translation(0.0, 0.0, 3.0), class_id=24)}
    poses = FramePoses(world_from_camera={"front": np.eye(4)}, objects=objects)
    sizes = {CAR: (1.0, 1.0), PERSON: (0.4, 1.0)}
    alone = {oid: rectangle(p.world_from_object, *sizes[oid]) for oid, p in objects.items()}
    background = np.full((H, W), 10.0, np.float32)     # the empty scene: no traffic participant
    depth = background.copy()                          # the full scene: nearest surface wins
    instance = np.zeros((H, W), np.uint16)             # visible instance id, 0 = background
    for oid, d in alone.items():
        nearer = (d > 0) & (d < depth)
        depth[nearer], instance[nearer] = d[nearer], oid
    crops = {oid: ObjectDepth(oid, 0, 0, d).tight() for oid, d in alone.items()}  # crop to the mask
    cf = CameraFrame("front", name, CAMERA, depth=depth, instance=instance, background=background,
                     objects=crops)
    return poses, cf


def minimal_capture() -> InMemoryCapture:
    info = CaptureInfo(sequence="minimal", cameras={"front": CAMERA}, frames=FRAMES, classes=CLASSES,
                       depth="z", frame_rate_hz=10.0)
    capture = InMemoryCapture(info)
    for i, name in enumerate(FRAMES):
        capture.frame_poses[name], capture.frames_by_camera[(name, "front")] = frame(i, name)
    return capture


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(f"usage: python {sys.argv[0]} OUT_DIR")
    print(f"capture written to {write_capture(minimal_capture(), sys.argv[1])}")
