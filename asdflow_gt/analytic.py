"""Exact ray-cast scenes: a capture source whose depth is the closed-form ray intersection.

Shapes (planes, spheres, boxes) live in their own frame; objects move by ``world_from_object``
per frame, and a non-rigid object's points also move within its frame (``AnalyticObject.motion``,
e.g. :class:`TwistUpperHalf`): its capture then carries exact ``next.*`` / ``prev.*`` channels. Pixel rays are ``world_from_camera @ K^-1 [u, v, 1]`` (z = 1 in the camera), so the
ray parameter of a hit is its z-depth. :func:`closed_form_flow` gives the flow of any pixel from
the exact hit point (float64, not the float32 depth files), to check the pipeline against.

World frame of the default scene: x forward (along the road), y left, z up (right-handed).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .capture.records import (CameraFrame, CaptureInfo, FramePoses, InMemoryCapture, Intrinsics,
                              ObjectDepth, ObjectPose)
from .geometry import (CAMERA_AXES_FORWARD, invert_pose, pixel_grid, project, ray_directions, rot_z,
                       transform_points)


def pose(R=None, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    m = np.eye(4)
    if R is not None:
        m[:3, :3] = R
    m[:3, 3] = t
    return m


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def camera_pose(position, yaw: float = 0.0) -> np.ndarray:
    """``world_from_camera`` of a camera at ``position`` looking along world +x turned by ``yaw``."""
    return pose(rot_z(yaw) @ CAMERA_AXES_FORWARD, position)


@dataclass(frozen=True)
class Plane:
    """Points x with normal . x = offset (shape frame)."""
    normal: tuple
    offset: float

    def intersect(self, o, d):
        n = np.asarray(self.normal, float)
        den = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.offset - o @ n) / den
        return np.where((np.abs(den) > 1e-12) & (t > 0), t, np.inf)


@dataclass(frozen=True)
class Sphere:
    radius: float

    def intersect(self, o, d):
        a = np.einsum("ij,ij->i", d, d)
        b = 2 * np.einsum("ij,ij->i", o, d)
        c = np.einsum("ij,ij->i", o, o) - self.radius ** 2
        disc = b * b - 4 * a * c
        sq = np.sqrt(np.maximum(disc, 0))
        t = (-b - sq) / (2 * a)
        return np.where((disc >= 0) & (t > 0), t, np.inf)


@dataclass(frozen=True)
class Box:
    half: tuple

    def intersect(self, o, d):
        h = np.asarray(self.half, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-h - o) / d, (h - o) / d
        tmin = np.nanmax(np.minimum(t1, t2), axis=1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=1)
        return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)


@dataclass(frozen=True)
class TwistUpperHalf:
    """Non-rigid motion in the object's frame: the half above ``z = 0`` turns about the object's z
    axis by ``rate`` radians per frame, the lower half moves rigidly with the object. On a shape
    symmetric about that axis (a sphere centred on it) the surface stays where it is, only its
    points move: depth is the rigid shape's, the flow is not."""
    rate: float

    def move(self, points_obj: np.ndarray, frame0: int, frame1: int) -> np.ndarray:
        """Points (N, 3) of the surface in the object's frame at ``frame0`` -> where the same
        material points are, in the object's frame at ``frame1``."""
        turned = points_obj @ rot_z(self.rate * (frame1 - frame0)).T
        return np.where(points_obj[:, 2:3] > 0, turned, points_obj)


@dataclass(frozen=True)
class AnalyticObject:
    instance_id: int
    class_id: int
    shape: object
    poses: tuple          # world_from_object per frame; None = the object does not exist then
    motion: object = None  # None = rigid; else non-rigid: ``motion.move(points_obj, frame0, frame1)``


@dataclass(frozen=True)
class AnalyticScene:
    cameras: dict                         # name -> Intrinsics
    camera_poses: dict                    # name -> tuple of world_from_camera per frame
    background: tuple                     # shapes in world coordinates
    objects: tuple = ()
    n_frames: int = 2
    max_range: float = 200.0
    sequence: str = "analytic_0000"
    depth: str = "z"
    classes: dict = field(default_factory=lambda: {1: "person", 2: "rider", 3: "car", 4: "truck", 5: "bus"})

    def frame_name(self, i: int) -> str:
        return f"{i:06d}"


def _rays(scene: AnalyticScene, camera: str, frame: int):
    cam = scene.cameras[camera]
    us, vs = pixel_grid(0, 0, cam.width, cam.height)
    d_cam = ray_directions(us.ravel(), vs.ravel(), cam.K)
    wc = scene.camera_poses[camera][frame]
    return wc[:3, 3][None, :].repeat(d_cam.shape[0], 0), d_cam @ wc[:3, :3].T, cam


def _hit(shape, world_from_shape, o, d):
    if world_from_shape is None:
        return shape.intersect(o, d)
    s_from_w = invert_pose(world_from_shape)
    return shape.intersect(transform_points(s_from_w, o), d @ s_from_w[:3, :3].T)


def surface_points(scene: AnalyticScene, camera: str, frame: int, ob: AnalyticObject):
    """Exact hit points (H, W, 3) float64 of ``ob`` at ``frame`` in its own frame (NaN = no hit)."""
    o, d, cam = _rays(scene, camera, frame)
    s_from_w = invert_pose(ob.poses[frame])
    o_s, d_s = transform_points(s_from_w, o), d @ s_from_w[:3, :3].T
    t = ob.shape.intersect(o_s, d_s)
    pts = np.where(np.isfinite(t)[:, None], o_s + np.where(np.isfinite(t), t, 0)[:, None] * d_s, np.nan)
    return pts.reshape(cam.shape + (3,))


def motion_channels(scene: AnalyticScene, camera: str, frame: int, ob: AnalyticObject) -> dict:
    """The capture's per-pixel motion of a non-rigid ``ob`` at ``frame``: ``{'next': (H, W, 3)
    float32, 'prev': ...}`` for the neighbouring frames where the object exists (0 = no hit)."""
    pts = surface_points(scene, camera, frame, ob)
    hit = np.isfinite(pts[..., 0])
    out = {}
    for which, other in (("next", frame + 1), ("prev", frame - 1)):
        if 0 <= other < scene.n_frames and ob.poses[other] is not None:
            moved = np.zeros(pts.shape)
            moved[hit] = ob.motion.move(pts[hit], frame, other)
            out[which] = moved.astype(np.float32)
    return out


def cast(scene: AnalyticScene, camera: str, frame: int):
    """Ray-cast every surface: (background_t, {id: t}) each (H, W) float64 (inf = no hit)."""
    o, d, cam = _rays(scene, camera, frame)
    bg = np.full(o.shape[0], np.inf)
    for shape in scene.background:
        bg = np.minimum(bg, shape.intersect(o, d))
    bg[bg > scene.max_range] = np.inf
    objs = {}
    for ob in scene.objects:
        p = ob.poses[frame]
        if p is not None:
            objs[ob.instance_id] = _hit(ob.shape, p, o, d).reshape(cam.shape)
    return bg.reshape(cam.shape), objs


class AnalyticCapture(InMemoryCapture):
    """A capture source that ray-casts on demand (depth ``z`` or ``range`` per the scene)."""

    def __init__(self, scene: AnalyticScene, seed: int | None = None):
        info = CaptureInfo(sequence=scene.sequence, cameras=scene.cameras,
                           frames=[scene.frame_name(i) for i in range(scene.n_frames)],
                           classes=scene.classes, depth="z",
                           extra={"generator": "asdflow-gt analytic", "seed": seed})
        super().__init__(info=info)
        self.scene = scene

    def poses(self, frame: str) -> FramePoses:
        i = self.info.frames.index(frame)
        return FramePoses({c: p[i] for c, p in self.scene.camera_poses.items()},
                          {ob.instance_id: ObjectPose(ob.poses[i], ob.class_id)
                           for ob in self.scene.objects if ob.poses[i] is not None})

    def camera_frame(self, frame: str, camera: str) -> CameraFrame:
        if (frame, camera) not in self.frames_by_camera:
            self.frame_poses[frame] = self.poses(frame)
            i = self.info.frames.index(frame)
            bg, objs = cast(self.scene, camera, i)
            full = bg.copy()
            inst = np.zeros(bg.shape, np.uint32)
            for oid, t in sorted(objs.items()):
                front = t < full
                full[front] = t[front]
                inst[front] = oid
            z = lambda a: np.where(np.isfinite(a), a, 0).astype(np.float32)
            objects = {}
            by_id = {ob.instance_id: ob for ob in self.scene.objects}
            for oid, t in objs.items():
                motion = {} if by_id[oid].motion is None else motion_channels(self.scene, camera, i, by_id[oid])
                od = ObjectDepth(oid, 0, 0, z(t), motion.get("next"), motion.get("prev")).tight()
                if od is not None:
                    objects[oid] = od
            self.frames_by_camera[(frame, camera)] = CameraFrame(
                camera, frame, self.scene.cameras[camera], z(full), inst, z(bg), objects)
        return super().camera_frame(frame, camera)


def closed_form_flow(scene: AnalyticScene, camera: str, frame0: int, frame1: int, surface):
    """Exact flow (H, W, 2) float64 of ``surface`` (an instance id, or None for the background),
    with a (H, W) bool ``hit`` and ``ok`` (moved point in front of camera 1). NaN where no hit."""
    o, d, cam = _rays(scene, camera, frame0)
    if surface is None:
        t = np.full(o.shape[0], np.inf)
        for shape in scene.background:
            t = np.minimum(t, shape.intersect(o, d))
        t[t > scene.max_range] = np.inf
        move = np.eye(4)
    else:
        ob = next(x for x in scene.objects if x.instance_id == surface)
        t = _hit(ob.shape, ob.poses[frame0], o, d)
        move = ob.poses[frame1] @ invert_pose(ob.poses[frame0]) if ob.poses[frame1] is not None else None
    hit = np.isfinite(t)
    flow = np.full((o.shape[0], 2), np.nan)
    ok = np.zeros(o.shape[0], bool)
    if move is not None and hit.any():
        x_world = o[hit] + t[hit, None] * d[hit]
        if surface is not None and ob.motion is not None:     # non-rigid: each point's own motion
            x_obj = transform_points(invert_pose(ob.poses[frame0]), x_world)
            moved_world = transform_points(ob.poses[frame1], ob.motion.move(x_obj, frame0, frame1))
        else:
            moved_world = transform_points(move, x_world)
        x_cam1 = transform_points(invert_pose(scene.camera_poses[camera][frame1]), moved_world)
        u1, v1, z1 = project(x_cam1, scene.cameras[camera].K)
        us, vs = pixel_grid(0, 0, cam.width, cam.height)
        flow[hit, 0] = u1 - us.ravel()[hit]
        flow[hit, 1] = v1 - vs.ravel()[hit]
        ok[hit] = z1 > 0
    return flow.reshape(cam.shape + (2,)), hit.reshape(cam.shape), ok.reshape(cam.shape)


def default_scene(width: int = 320, height: int = 240, n_frames: int = 3) -> AnalyticScene:
    """The embedded example: a street with a wall, two cameras on a moving, turning ego car, a
    4-deep occlusion chain of spheres, a crossing and turning box, a sphere spinning in place and
    a sphere that no longer exists at the last frame."""
    f = 0.8 * width
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    cams = {"front": Intrinsics(width, height, K), "back": Intrinsics(width, height, K)}
    cam_poses = {"front": [], "back": []}
    for i in range(n_frames):
        yaw = 0.02 * i
        pos = (1.2 * i, 0.05 * i, 1.5)
        cam_poses["front"].append(camera_pose(pos, yaw))
        cam_poses["back"].append(camera_pose(pos, yaw + np.pi))
    background = (Plane((0, 0, 1), 0.0), Plane((1, 0, 0), 60.0), Plane((-1, 0, 0), 60.0),
                  Plane((0, -1, 0), 9.0))
    objects = []
    # chain of four spheres, each partly hiding the next (levels 1..4), drifting left
    for k, (x, y, r) in enumerate([(9.0, 0.0, 0.7), (13.0, 0.9, 1.0), (17.0, 1.9, 1.3), (21.0, 3.0, 1.6)]):
        objects.append(AnalyticObject(10 + k, 1 if k == 0 else 3, Sphere(r),
                                      tuple(pose(None, (x + 0.3 * i, y + 0.1 * i, r + 0.1)) for i in range(n_frames))))
    # a box crossing the road while turning
    objects.append(AnalyticObject(20, 3, Box((2.2, 0.9, 0.75)),
                                  tuple(pose(rot_z(0.3 + 0.05 * i), (14.0 - 0.2 * i, -4.0 + 0.8 * i, 0.76))
                                        for i in range(n_frames))))
    # a sphere spinning about its own centre (depth never changes, flow does)
    objects.append(AnalyticObject(30, 1, Sphere(1.0),
                                  tuple(pose(rot_x(0.15 * i) @ rot_z(0.1 * i), (25.0, -3.0, 1.1))
                                        for i in range(n_frames))))
    # a sphere behind the ego car, gone at the last frame (no pose: mask 1, valid 0)
    objects.append(AnalyticObject(40, 4, Sphere(1.2),
                                  tuple(None if i == n_frames - 1 else pose(None, (-12.0 + 0.5 * i, 0.5, 1.3))
                                        for i in range(n_frames))))
    return AnalyticScene(cameras=cams, camera_poses={k: tuple(v) for k, v in cam_poses.items()},
                         background=background, objects=tuple(objects), n_frames=n_frames)


def default_capture(width: int = 320, height: int = 240, n_frames: int = 3) -> AnalyticCapture:
    """The exact ray-cast example capture (a street with a car, a person and occlusions, seed 0):
    a capture source of ``n_frames`` frames of two cameras, ``front`` and ``back``, at ``width`` x ``height``."""
    return AnalyticCapture(default_scene(width, height, n_frames), seed=0)


def random_street(seed: int, width: int = 160, height: int = 120, n_frames: int = 3,
                  n_objects: int = 8, sequence: str = "analytic_0000") -> AnalyticScene:
    """A random exact street scene from ``seed``: ground, building walls, a moving front/back rig,
    spheres and boxes parked and moving in both directions (a fast, GL-free capture source)."""
    rng = np.random.default_rng(seed)
    f = 0.8 * width
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    cams = {"front": Intrinsics(width, height, K), "back": Intrinsics(width, height, K)}
    speed, yaw_rate = rng.uniform(0.5, 1.5), rng.uniform(-0.02, 0.02)
    cam_poses = {"front": [], "back": []}
    for i in range(n_frames):
        pos = (speed * i, 0.0, 1.5)
        cam_poses["front"].append(camera_pose(pos, yaw_rate * i))
        cam_poses["back"].append(camera_pose(pos, yaw_rate * i + np.pi))
    background = (Plane((0, 0, 1), 0.0), Plane((0, -1, 0), rng.uniform(7, 11)),
                  Plane((0, 1, 0), rng.uniform(7, 11)), Plane((1, 0, 0), 80.0), Plane((-1, 0, 0), 80.0))
    objects = []
    for k in range(n_objects):
        x0 = rng.uniform(-30, 40)
        lane = rng.choice([-3.5, -1.5, 1.5, 3.5, -5.5, 5.5])
        v = rng.uniform(-1.5, 1.5) * (0 if abs(lane) > 5 else 1)   # sidewalk objects stand still
        box = rng.random() < 0.6
        shape = Box((rng.uniform(1.8, 2.6), rng.uniform(0.8, 1.1), rng.uniform(0.7, 1.0))) if box \
            else Sphere(rng.uniform(0.3, 0.9))
        zc = shape.half[2] if box else shape.radius
        yaw0, dyaw = rng.uniform(-0.2, 0.2), rng.uniform(-0.05, 0.05)
        objects.append(AnalyticObject(k + 1, 3 if box else 1, shape, tuple(
            pose(rot_z(yaw0 + dyaw * i), (x0 + v * i, lane, zc + 0.01)) for i in range(n_frames))))
    return AnalyticScene(cameras=cams, camera_poses={k: tuple(v) for k, v in cam_poses.items()},
                         background=background, objects=tuple(objects), n_frames=n_frames, sequence=sequence)


__all__ = ["AnalyticCapture", "AnalyticObject", "AnalyticScene", "Box", "Plane", "Sphere", "TwistUpperHalf",
           "camera_pose", "cast", "closed_form_flow", "default_capture", "default_scene", "motion_channels", "pose",
           "random_street", "rot_x", "surface_points"]
