"""Amodal point tracks of one camera of a capture: query points on the visible surface, carried
through every frame by the poses (the static world stays put, an object's point moves with it).

Pixels here are the project's (the centre of pixel (u, v) at (u, v)); the record stores Kubric's
and TAP-Vid's raster convention instead (the centre of the top-left pixel at (0.5, 0.5)):
``target_points = (u, v) + RASTER_OFFSET``. See docs/point-tracks.md for every key.

Occlusion at frame t follows ``full.noc`` of the samples (:mod:`asdflow_gt.flow`): with D the
largest of the four full-scene depths around the projected point (no surface = infinitely far),
the point is occluded when ``z > D * (1 + noc_rel_tol) + noc_abs_tol`` (1e-3 and 1e-3 m, the
defaults of :class:`asdflow_gt.flow.FlowOptions`); it is also occluded out of frame, behind the
camera, and where its object has no pose. Non-rigid objects are carried rigidly by their pose and
their tracks are flagged ``approximate``: exact non-rigid tracks are not built yet.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..capture.records import CaptureSource
from ..errors import InputError
from ..flow import FlowOptions
from ..flow.kernels import max_depth_2x2
from ..geometry import invert_pose, project, transform_points, unproject

#: ``raster = ours + RASTER_OFFSET``: Kubric/TAP-Vid put the centre of the top-left pixel at 0.5
RASTER_OFFSET = 0.5
#: where the queries are: all at the first frame, or at frames 0, stride, 2 * stride, ...
QUERY_MODES = ("first", "strided")
#: every visible participant gets at least this many queries (all its pixels when it has fewer)
MIN_PER_OBJECT = 8


@dataclass(frozen=True)
class PointTracks:
    """Point tracks of one camera of a sequence (N tracks, T frames); pixel coordinates in the
    raster convention (our ``(u, v) + 0.5``).

    query_points (N, 3) float32 ``(t, y, x)``; target_points (N, T, 2) float32 ``(x, y)``, NaN
    behind the camera or where the object has no pose; occluded, out_of_frame, behind_camera
    (N, T) bool; points_3d (N, T, 3) float32 camera coordinates in metres (NaN where the object
    has no pose); instance_id (N,) int32 (0 = static world); occluder (N, T) int32 (the instance
    id in front, 0 = static world, -1 = none); approximate (N,) bool (a non-rigid object's track,
    carried rigidly); frames (T,) names; camera, sequence; image_size (height, width) of the
    camera's images (None where a file written without it was read)."""
    query_points: np.ndarray
    target_points: np.ndarray
    occluded: np.ndarray
    out_of_frame: np.ndarray
    behind_camera: np.ndarray
    points_3d: np.ndarray
    instance_id: np.ndarray
    occluder: np.ndarray
    approximate: np.ndarray
    frames: tuple
    camera: str
    sequence: str
    image_size: tuple | None = None

    @property
    def n_tracks(self) -> int:
        return int(self.query_points.shape[0])

    @property
    def n_frames(self) -> int:
        return len(self.frames)


def query_frames(n_frames: int, query: str, stride: int) -> list[int]:
    """The frame indices that get queries."""
    if query not in QUERY_MODES:
        raise InputError(f"must be one of {', '.join(QUERY_MODES)}, got {query!r}", param="query")
    if stride < 1:
        raise InputError(f"must be at least 1, got {stride}", param="stride")
    return [0] if query == "first" else list(range(0, n_frames, stride))


def pick_pixels(depth: np.ndarray, instance: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Flat indices (sorted) of ``n`` visible pixels (depth > 0): first ``MIN_PER_OBJECT`` of each
    visible participant (all of its pixels when fewer), then the rest uniformly over the frame.
    Fewer when the frame has fewer visible pixels; more when the participants need more."""
    visible = np.flatnonzero(depth.ravel() > 0)
    ids = instance.ravel()[visible]
    chosen = []
    for oid in np.unique(ids[ids > 0]).tolist():
        own = visible[ids == oid]
        chosen.append(rng.choice(own, min(MIN_PER_OBJECT, own.size), replace=False))
    taken = np.concatenate(chosen) if chosen else np.zeros(0, np.int64)
    rest = np.setdiff1d(visible, taken)
    more = min(max(n - taken.size, 0), rest.size)
    return np.sort(np.concatenate([taken, rng.choice(rest, more, replace=False)]).astype(np.int64))


def _shares(n: int, k: int) -> list[int]:
    return [n // k + (1 if i < n % k else 0) for i in range(k)]


def point_tracks(capture: CaptureSource, camera: str, n: int = 1024, seed: int = 0, query: str = "first",
                 stride: int = 5, options: FlowOptions | None = None) -> PointTracks:
    """Amodal point tracks of ``camera`` of ``capture`` (rigid motion; see the module doc).

    ``n`` queries (numpy ``default_rng(seed)``) on the visible surface: all at the first frame
    (``query='first'``), or shared out over frames 0, ``stride``, 2 ``stride``, ...
    (``'strided'``). ``options``: the occlusion tolerances (``noc_rel_tol``, ``noc_abs_tol``)."""
    info = capture.info
    if camera not in info.cameras:
        raise InputError(f"no camera {camera!r} in the capture (it has {', '.join(info.cameras)})", param="cameras")
    if n < 1:
        raise InputError(f"must be at least 1, got {n}", param="n")
    opts = options or FlowOptions()
    frames = info.frames
    T = len(frames)
    K = info.cameras[camera].K
    height, width = info.cameras[camera].shape
    rng = np.random.default_rng(seed)
    qframes = query_frames(T, query, stride)

    # queries: their frame, pixel, point (world or object coordinates) and instance
    q_t, q_uv, q_local, q_id, q_approx = [], [], [], [], []
    for qi, share in zip(qframes, _shares(n, len(qframes))):
        cf = capture.camera_frame(frames[qi], camera)
        poses = capture.poses(frames[qi])
        flat = pick_pixels(cf.depth, cf.instance, share, rng)
        vs, us = np.divmod(flat, width)
        us, vs = us.astype(np.float64), vs.astype(np.float64)
        x_world = transform_points(poses.world_from_camera[camera],
                                   unproject(us, vs, cf.depth.ravel()[flat], K))
        ids = cf.instance.ravel()[flat].astype(np.int64)
        local = x_world.copy()
        approx = np.zeros(flat.size, bool)
        for oid in np.unique(ids[ids > 0]).tolist():
            if oid not in poses.objects:
                raise InputError(f"object {oid} is visible in camera {camera!r} but has no pose",
                                 f"{info.sequence}/frames/{frames[qi]}")
            m = ids == oid
            local[m] = transform_points(invert_pose(poses.objects[oid].world_from_object), x_world[m])
            od = cf.objects.get(oid)
            approx[m] = od is not None and not od.rigid
        q_t.append(np.full(flat.size, qi))
        q_uv.append(np.stack([us, vs], axis=1))
        q_local.append(local)
        q_id.append(ids)
        q_approx.append(approx)
    q_t, q_uv, q_local = np.concatenate(q_t), np.concatenate(q_uv), np.concatenate(q_local)
    q_id, q_approx = np.concatenate(q_id), np.concatenate(q_approx)
    N = q_t.size

    pts = np.full((N, T, 3), np.nan)
    uv = np.full((N, T, 2), np.nan)
    occluded = np.ones((N, T), bool)
    out_of_frame = np.zeros((N, T), bool)
    behind = np.zeros((N, T), bool)
    occluder = np.full((N, T), -1, np.int64)
    for t in range(T):
        poses = capture.poses(frames[t])
        x_world = np.full((N, 3), np.nan)
        static = q_id == 0
        x_world[static] = q_local[static]
        for oid in np.unique(q_id[q_id > 0]).tolist():
            if oid in poses.objects:
                m = q_id == oid
                x_world[m] = transform_points(poses.objects[oid].world_from_object, q_local[m])
        x_cam = transform_points(invert_pose(poses.world_from_camera[camera]), x_world)
        pts[:, t] = x_cam
        exists = np.isfinite(x_cam[:, 2])
        u, v, z = project(x_cam, K)
        behind[:, t] = exists & (z <= 0)
        front = exists & (z > 0)
        uv[front, t, 0], uv[front, t, 1] = u[front], v[front]
        inside = front & (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
        out_of_frame[:, t] = front & ~inside
        if not inside.any():
            continue
        cf = capture.camera_frame(frames[t], camera)
        dmax = max_depth_2x2(cf.depth)
        xi = np.clip(np.floor(u[inside]).astype(np.int64), 0, width - 1)
        yi = np.clip(np.floor(v[inside]).astype(np.int64), 0, height - 1)
        hidden = z[inside] > dmax[yi, xi].astype(np.float64) * (1.0 + opts.noc_rel_tol) + opts.noc_abs_tol
        rows = np.flatnonzero(inside)
        occluded[rows, t] = hidden
        ni = np.clip(np.floor(u[inside] + 0.5).astype(np.int64), 0, width - 1)   # the nearest pixel centre
        nj = np.clip(np.floor(v[inside] + 0.5).astype(np.int64), 0, height - 1)
        occluder[rows[hidden], t] = cf.instance[nj[hidden], ni[hidden]].astype(np.int64)

    query_points = np.stack([q_t, q_uv[:, 1] + RASTER_OFFSET, q_uv[:, 0] + RASTER_OFFSET], axis=1)
    return PointTracks(query_points=query_points.astype(np.float32),
                       target_points=(uv + RASTER_OFFSET).astype(np.float32),
                       occluded=occluded, out_of_frame=out_of_frame, behind_camera=behind,
                       points_3d=pts.astype(np.float32), instance_id=q_id.astype(np.int32),
                       occluder=occluder.astype(np.int32), approximate=q_approx,
                       frames=tuple(frames), camera=camera, sequence=info.sequence,
                       image_size=(int(height), int(width)))


__all__ = ["MIN_PER_OBJECT", "QUERY_MODES", "RASTER_OFFSET", "PointTracks", "pick_pixels", "point_tracks",
           "query_frames"]
