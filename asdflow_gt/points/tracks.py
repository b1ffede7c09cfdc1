"""Amodal point tracks of one camera of a capture: query points on the visible surface, carried
through every frame by the poses (the static world stays put, an object's point moves with it).

Pixels here are the project's (the centre of pixel (u, v) at (u, v)); the record stores Kubric's
and TAP-Vid's raster convention instead (the centre of the top-left pixel at (0.5, 0.5)):
``target_points = (u, v) + RASTER_OFFSET``. See docs/point-tracks.md for every key.

How a point moves (``method`` of each track, :data:`METHODS`):

- ``rigid``: a point of the static world stays put; a point of a rigid object moves with its pose.
- ``piece``: a point on a rigid piece of a non-rigid object (a limb, a wheel: the object file's
  ``part`` channel and the pose's ``parts``) moves with that piece, exactly, at every frame:
  ``X_object(t) = object_from_part(t) . object_from_part(q)^-1 . X_object(q)``.
- ``stepped``: a point of a non-rigid object known only by its ``next.*``/``prev.*`` channels is
  followed frame by frame: at each frame the displacement ``next - X_object`` of the object's own
  amodal pass is interpolated bilinearly at the point's position, over those of the four pixels
  around it whose surface point is near the point's (within :data:`STEP_RADIUS` pixel footprints); where none is (out of
  frame, hidden behind the object's own surface, no ``next.*``), the step is rigid. These tracks are
  flagged ``approximate``; docs/point-tracks.md gives the error measured against exact tracks.

Occlusion at frame t follows ``full.noc`` of the samples (:mod:`asdflow_gt.flow`): with D the
largest of the four full-scene depths around the projected point (no surface = infinitely far),
the point is occluded when ``z > D * (1 + noc_rel_tol) + noc_abs_tol`` (1e-3 and 1e-3 m, the
defaults of :class:`asdflow_gt.flow.FlowOptions`); it is also occluded out of frame, behind the
camera, and where its object has no pose.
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
#: how each track moves (``PointTracks.method`` indexes this; see the module doc)
METHODS = ("rigid", "piece", "stepped")
#: a stepped track's neighbour pixel carries its motion when its surface point is within this many
#: pixel footprints (z / fx) of the track's point
STEP_RADIUS = 3.0
#: the indices in :data:`METHODS`
RIGID, PIECE, STEPPED = range(len(METHODS))


@dataclass(frozen=True)
class PointTracks:
    """Point tracks of one camera of a sequence (N tracks, T frames); pixel coordinates in the
    raster convention (our ``(u, v) + 0.5``).

    query_points (N, 3) float32 ``(t, y, x)``; target_points (N, T, 2) float32 ``(x, y)``, NaN
    behind the camera or where the object has no pose; occluded, out_of_frame, behind_camera
    (N, T) bool; points_3d (N, T, 3) float32 camera coordinates in metres (NaN where the object
    has no pose); instance_id (N,) int32 (0 = static world); occluder (N, T) int32 (the instance
    id in front, 0 = static world, -1 = none); approximate (N,) bool (a track followed frame by
    frame: ``method == STEPPED``, always derived from it); frames (T,) names; camera, sequence;
    image_size (height, width) of the camera's images (None where a file written without it was
    read); method (N,) uint8, the index in :data:`METHODS` (None where a file written without it
    was read)."""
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
    method: np.ndarray | None = None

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


def _bilinear_step(x_obj: np.ndarray, od, cam_from_object: np.ndarray, K: np.ndarray, which: str) -> np.ndarray:
    """Points (N, 3) of one object in its frame at t -> at the neighbouring frame, by the
    displacement ``{which} - X_object`` of its amodal pass ``od`` at t, interpolated bilinearly
    over the pixels around each point whose surface point is near it; rigid (unchanged) where none is."""
    out = x_obj.copy()
    motion = None if od is None else od.motion(which)
    if motion is None or x_obj.shape[0] == 0:
        return out
    x_cam = transform_points(cam_from_object, x_obj)
    u, v, z = project(x_cam, K)
    h, w = od.depth.shape
    fu, fv = u - od.x0, v - od.y0
    c0, r0 = np.floor(fu), np.floor(fv)
    object_from_cam = invert_pose(cam_from_object)
    n = x_obj.shape[0]
    wgts, disps, gaps, dists = [], [], [], []
    for dc, dr in ((0, 0), (1, 0), (0, 1), (1, 1)):
        c, r = c0 + dc, r0 + dr
        ok = (z > 0) & (c >= 0) & (c < w) & (r >= 0) & (r < h)
        ci, ri = np.where(ok, c, 0).astype(np.int64), np.where(ok, r, 0).astype(np.int64)
        d = od.depth[ri, ci].astype(np.float64)
        ok &= d > 0
        at = transform_points(object_from_cam, unproject(c + od.x0, r + od.y0, np.where(ok, d, 1.0), K))
        gap = np.linalg.norm(at - x_obj, axis=1)
        ok &= gap <= STEP_RADIUS * z / K[0, 0]
        wgts.append(np.where(ok, (1.0 - np.abs(fu - c)) * (1.0 - np.abs(fv - r)), 0.0))
        disps.append(motion[ri, ci].astype(np.float64) - at)
        gaps.append(np.where(ok, gap, np.inf))
        dists.append(at)
    wgts, disps, gaps, dists = np.stack(wgts, 1), np.stack(disps, 1), np.stack(gaps, 1), np.stack(dists, 1)
    # the nearest neighbour's motion, averaged with those that move with it (a neighbour on another
    # piece moves differently: by more than twice its distance from the nearest one, which no rotation does)
    near = np.argmin(gaps, axis=1)
    rows = np.arange(n)
    d_near, at_near = disps[rows, near], dists[rows, near]
    same = (np.linalg.norm(disps - d_near[:, None], axis=2) <= 2.0 * np.linalg.norm(dists - at_near[:, None], axis=2) + 1e-9)
    wgts = np.where(same, wgts, 0.0)
    wgts[rows, near] = np.maximum(wgts[rows, near], 1e-6)
    moved = np.isfinite(gaps[rows, near])
    total = wgts.sum(axis=1)
    out[moved] += (wgts[moved, :, None] * disps[moved]).sum(axis=1) / total[moved, None]
    return out


def point_tracks(capture: CaptureSource, camera: str, n: int = 1024, seed: int = 0, query: str = "first",
                 stride: int = 5, options: FlowOptions | None = None) -> PointTracks:
    """Amodal point tracks of ``camera`` of ``capture`` (see the module doc).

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
    poses_at = [capture.poses(f) for f in frames]

    # queries: their frame, pixel, point (world, object or piece coordinates), instance, piece, method
    q_t, q_uv, q_local, q_id, q_piece, q_method = [], [], [], [], [], []
    for qi, share in zip(qframes, _shares(n, len(qframes))):
        cf = capture.camera_frame(frames[qi], camera)
        poses = poses_at[qi]
        flat = pick_pixels(cf.depth, cf.instance, share, rng)
        vs, us = np.divmod(flat, width)
        us, vs = us.astype(np.float64), vs.astype(np.float64)
        x_world = transform_points(poses.world_from_camera[camera],
                                   unproject(us, vs, cf.depth.ravel()[flat], K))
        ids = cf.instance.ravel()[flat].astype(np.int64)
        local = x_world.copy()
        piece = np.zeros(flat.size, np.int64)
        method = np.full(flat.size, RIGID, np.uint8)
        for oid in np.unique(ids[ids > 0]).tolist():
            if oid not in poses.objects:
                raise InputError(f"object {oid} is visible in camera {camera!r} but has no pose",
                                 f"{info.sequence}/frames/{frames[qi]}")
            m = np.flatnonzero(ids == oid)
            local[m] = transform_points(invert_pose(poses.objects[oid].world_from_object), x_world[m])
            od = cf.objects.get(oid)
            if od is None or od.rigid:
                continue
            if od.part is None:
                method[m] = STEPPED
                continue
            k = od.part[vs[m].astype(np.int64) - od.y0, us[m].astype(np.int64) - od.x0].astype(np.int64)
            piece[m] = k
            for kk in np.unique(k[k > 0]).tolist():
                sel = m[k == kk]
                object_from_part = _object_from_part(poses.objects[oid], oid, kk, f"{info.sequence}/frames/{frames[qi]}")
                local[sel] = transform_points(invert_pose(object_from_part), local[sel])
            method[m] = np.where(k > 0, PIECE, RIGID)
        q_t.append(np.full(flat.size, qi))
        q_uv.append(np.stack([us, vs], axis=1))
        q_local.append(local)
        q_id.append(ids)
        q_piece.append(piece)
        q_method.append(method)
    q_t, q_uv, q_local = np.concatenate(q_t), np.concatenate(q_uv), np.concatenate(q_local)
    q_id, q_piece, q_method = np.concatenate(q_id), np.concatenate(q_piece), np.concatenate(q_method)
    N = q_t.size
    is_stepped = q_method == STEPPED
    stepped = _stepped_start(capture, camera, frames, poses_at, q_t, q_local, q_id, is_stepped, K)

    pts = np.full((N, T, 3), np.nan)
    uv = np.full((N, T, 2), np.nan)
    occluded = np.ones((N, T), bool)
    out_of_frame = np.zeros((N, T), bool)
    behind = np.zeros((N, T), bool)
    occluder = np.full((N, T), -1, np.int64)
    for t in range(T):
        poses = poses_at[t]
        x_world = np.full((N, 3), np.nan)
        static = q_id == 0
        x_world[static] = q_local[static]
        for oid in np.unique(q_id[q_id > 0]).tolist():
            if oid not in poses.objects:
                continue
            pose = poses.objects[oid]
            m = q_id == oid
            x_obj = q_local[m].copy()
            pieces, meth = q_piece[m], q_method[m]
            for kk in np.unique(pieces[meth == PIECE]).tolist():
                sel = (meth == PIECE) & (pieces == kk)
                x_obj[sel] = transform_points(_object_from_part(pose, oid, kk, f"{info.sequence}/frames/{frames[t]}"),
                                              x_obj[sel])
            if (meth == STEPPED).any():
                x_obj[meth == STEPPED] = stepped[np.flatnonzero(m)[meth == STEPPED], t]
            x_world[m] = transform_points(pose.world_from_object, x_obj)
        x_cam = transform_points(invert_pose(poses.world_from_camera[camera]), x_world)
        pts[:, t] = x_cam
        exists = np.isfinite(x_cam[:, 2])
        u, v, z = project(x_cam, K)
        behind[:, t] = exists & (z <= 0)
        front = exists & (z > 0)
        uv[front, t, 0], uv[front, t, 1] = u[front], v[front]
        inside = front & (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
        out_of_frame[:, t] = front & ~inside
        forward = stepped is not None and t < T - 1 and (is_stepped & (q_t <= t)).any()
        if not (inside.any() or forward):
            continue
        cf = capture.camera_frame(frames[t], camera)   # read once: the occlusion at t, the steps to t + 1
        if forward:
            _step(stepped, is_stepped & (q_t <= t), q_id, t, 1, cf, poses_at, camera, K)
        if not inside.any():
            continue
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
                       occluder=occluder.astype(np.int32), approximate=q_method == STEPPED,
                       frames=tuple(frames), camera=camera, sequence=info.sequence,
                       image_size=(int(height), int(width)), method=q_method)


def _object_from_part(pose, oid: int, k: int, frame_dir: str) -> np.ndarray:
    """``object_from_part`` of piece ``k`` of object ``oid`` in its ``pose``; InputError naming the
    frame's ``poses.json`` where the pose lists fewer pieces."""
    if k > len(pose.parts):
        raise InputError(f"object {oid} has a track on its piece {k}, but its pose lists "
                         f"{len(pose.parts)} piece(s) (key 'parts')", f"{frame_dir}/poses.json")
    return pose.parts[k - 1]


def _stepped_start(capture, camera, frames, poses_at, q_t, q_local, q_id, stepped, K) -> np.ndarray | None:
    """(N, T, 3) object coordinates of the stepped tracks: at their query frame, and at every
    earlier frame, followed backward with ``prev.*`` (see :func:`_step`); NaN elsewhere, and
    beyond a frame where the object has no pose. The frames after the query frame are filled
    forward by the caller, one :func:`_step` with ``next.*`` per frame. None when none is."""
    if not stepped.any():
        return None
    out = np.full((q_t.size, len(frames), 3), np.nan)
    rows = np.flatnonzero(stepped)
    out[rows, q_t[rows]] = q_local[rows]
    for t in range(int(q_t[rows].max()), 0, -1):
        _step(out, stepped & (q_t >= t), q_id, t, -1, capture.camera_frame(frames[t], camera), poses_at,
              camera, K)
    return out


def _step(out, tracks, q_id, t, step, cf, poses_at, camera, K) -> None:
    """Move the ``tracks`` (N,) bool of ``out`` from frame ``t`` to ``t + step`` (1: by the
    ``next.*`` channels of the camera frame ``cf`` at t; -1: by its ``prev.*``)."""
    which = "next" if step == 1 else "prev"
    cam_from_world = invert_pose(poses_at[t].world_from_camera[camera])
    for oid in np.unique(q_id[tracks]).tolist():
        here, there = poses_at[t].objects.get(oid), poses_at[t + step].objects.get(oid)
        if here is None or there is None:
            continue
        sel = np.flatnonzero(tracks & (q_id == oid))
        x = out[sel, t]
        ok = np.isfinite(x[:, 0])
        out[sel[ok], t + step] = _bilinear_step(x[ok], cf.objects.get(oid),
                                                cam_from_world @ here.world_from_object, K, which)


__all__ = ["METHODS", "MIN_PER_OBJECT", "QUERY_MODES", "RASTER_OFFSET", "STEP_RADIUS", "PointTracks",
           "pick_pixels", "point_tracks", "query_frames"]
