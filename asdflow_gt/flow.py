"""Layered modal and amodal flow of one camera and frame pair: unproject -> move -> reproject.

Each surface S (an object, or the static world for the background) has one folded transform
``cam1_from_cam0 = camera1_from_world @ world_from_S(t1) @ S_from_world(t0) @ world_from_camera0``
computed once; flow at a pixel p with depth d is ``pi(K1 cam1_from_cam0 d K0^-1 p~) - p``, valid
where the moved point has z > 0. Work is done only on each object's crop (its amodal bounding
box), never on a full-frame array per object; the only full-frame arrays are the output layers.

``full.noc``: the moved point lands inside the image (pixel centres at 0 .. W-1, the image
extends half a pixel further) and is not behind the surface rendered at t+1 there: with D the
largest of the four depths around the landing point (no surface = infinitely far), the point is
occluded when ``z1 > D * (1 + noc_rel_tol) + noc_abs_tol``. On a plane, D bounds the exact depth
from above, so visible points are never marked occluded by interpolation.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from . import GENERATOR, __version__
from .capture.records import CameraFrame, CaptureSource, FramePoses, to_dict
from .geometry import invert_pose, project, transform_points, unproject
from .sample import Sample
from .schema import LEVEL_FIELDS, NUM_LEVELS, SAMPLE_FORMAT, check_overflow
from .errors import LevelOverflowError
from .stratify import Footprint, stratify
from .io import short_hash


@dataclass(frozen=True)
class FlowOptions:
    """Tuning of the flow stage (keyword-only in every API that takes it)."""
    levels: int = NUM_LEVELS           # M0 .. M{levels-1}
    overflow: str = "drop"             # 'drop' (record) or 'error'
    min_visible_pixels: int = 1
    noc_rel_tol: float = 1e-3
    noc_abs_tol: float = 1e-3          # metres

    def __post_init__(self):
        if not 2 <= self.levels <= NUM_LEVELS:
            raise ValueError(f"levels must be 2..{NUM_LEVELS}, got {self.levels}")
        check_overflow(self.overflow)
        if self.min_visible_pixels < 0:
            raise ValueError("min_visible_pixels must be >= 0")


def folded_transform(world_from_cam0, world_from_cam1, world_from_s0=None, world_from_s1=None) -> np.ndarray:
    """``cam1_from_cam0`` of a surface: static world when the surface poses are None."""
    cam1_from_world = invert_pose(world_from_cam1)
    if world_from_s0 is None:
        return cam1_from_world @ world_from_cam0
    return cam1_from_world @ world_from_s1 @ invert_pose(world_from_s0) @ world_from_cam0


def rigid_flow(us, vs, depth, K0, K1, cam1_from_cam0):
    """Flow of pixels (us, vs) (1-D float64) with z-``depth`` under one rigid transform, through
    the three pure functions unproject -> transform_points -> project.

    Returns ``du, dv, ok, u1, v1, z1`` (float64 1-D); ``ok`` = moved point has z > 0; du, dv are 0
    where not ok.
    """
    points_cam0 = unproject(us, vs, depth, K0)
    points_cam1 = transform_points(cam1_from_cam0, points_cam0)
    u1, v1, z1 = project(points_cam1, K1)
    ok = z1 > 0
    du = np.where(ok, u1 - us, 0.0)
    dv = np.where(ok, v1 - vs, 0.0)
    return du, dv, ok, u1, v1, z1


@dataclass(frozen=True)
class WindowFlow:
    """Flow of one surface over a window (h, w) at (x0, y0): du, dv float32 px (0 where not ok),
    ok bool (a surface and z > 0 at t+1), z1 float32 metres (depth at t+1, 0 where not ok)."""
    x0: int
    y0: int
    du: np.ndarray
    dv: np.ndarray
    ok: np.ndarray
    z1: np.ndarray


BLOCK_PIXELS = 1 << 15


class SampleBuffers:
    """Full-frame output and scratch arrays of :func:`compute_sample`, kept from one sample to the
    next so that a stream of samples needs no new memory.

    Without buffers every sample's ~60 full-frame arrays are new memory, which the operating
    system must supply and clear page by page (for a 1080p sample that costs more than the rest
    of the stage). With buffers, arrays are reused per (name, shape, dtype), and a level array is
    cleared only in the boxes the previous sample wrote. The arrays of a sample computed with
    buffers are therefore valid only until the next :func:`compute_sample` call with the same
    buffers: write or copy a sample before computing the next. The pipeline does exactly that.
    """

    def __init__(self):
        self._arrays: dict = {}         # (name, shape, dtype) -> array
        self._dirty: dict = {}          # id of a zeros() array -> boxes (y0, y1, x0, x1) to clear

    def empty(self, name: str, shape, dtype) -> np.ndarray:
        """An array the caller overwrites whole (contents undefined)."""
        key = (name, tuple(shape), np.dtype(dtype))
        a = self._arrays.get(key)
        if a is None:
            a = self._arrays[key] = np.empty(shape, dtype)
        return a

    def zeros(self, name: str, shape, dtype) -> np.ndarray:
        """An array of zeros; the caller reports the boxes it writes with :meth:`written`."""
        key = (name, tuple(shape), np.dtype(dtype))
        a = self._arrays.get(key)
        if a is None:
            a = self._arrays[key] = np.zeros(shape, dtype)
        for y0, y1, x0, x1 in self._dirty.pop(id(a), ()):
            a[y0:y1, x0:x1] = 0
        return a

    def written(self, a: np.ndarray, box) -> None:
        """Record that box (y0, y1, x0, x1) of the :meth:`zeros` array ``a`` was written (the
        buffers keep ``a``, so its id stays its own)."""
        self._dirty.setdefault(id(a), []).append(box)


def window_flow(depth: np.ndarray, x0: int, y0: int, K0, K1, cam1_from_cam0, out=None) -> WindowFlow:
    """:func:`rigid_flow` of every pixel of a depth window, folded into one 3x3 map per surface.

    With p = [u, v, 1], ``K1 (R d K0^-1 p + t) = d (A p) + b`` where ``A = K1 R K0^-1`` and
    ``b = K1 t`` are computed once; A p is affine in (u, v), so a pixel costs a few multiply-adds
    (float64) and no gather or scatter. Pixels with depth 0 have ok = False. ``out``: optional
    arrays (du, dv, ok, z1) of the window's shape to write into.
    """
    h, w = depth.shape
    R, t = cam1_from_cam0[:3, :3], cam1_from_cam0[:3, 3]
    A = K1 @ R @ np.linalg.inv(K0)
    b = K1 @ t
    us = np.arange(x0, x0 + w, dtype=np.float64)
    vs = np.arange(y0, y0 + h, dtype=np.float64)
    row = [A[i, 0] * us + A[i, 2] for i in range(3)]     # the u part of (A p)_i, per column
    if out is None:
        out = (np.empty((h, w), np.float32), np.empty((h, w), np.float32), np.empty((h, w), bool),
               np.empty((h, w), np.float32))
    du, dv, ok, z1 = out
    step = max(1, BLOCK_PIXELS // max(w, 1))            # row blocks whose scratch stays in cache
    q = np.empty((3, step, w))
    for r0 in range(0, h, step):
        r1 = min(r0 + step, h)
        n = r1 - r0
        qq, d = q[:, :n], depth[r0:r1]
        for i in range(3):                               # q_i = (A p)_i d + b_i, in place
            np.add(row[i][None, :], (A[i, 1] * vs[r0:r1])[:, None], out=qq[i])
            qq[i] *= d
            qq[i] += b[i]
        o = ok[r0:r1]
        np.greater(qq[2], 0, out=o)
        o &= d > 0
        np.copyto(z1[r0:r1], qq[2])
        np.divide(1.0, qq[2], out=qq[2], where=o)       # qq[2] now holds 1 / z1 where ok
        qq[0] *= qq[2]
        qq[1] *= qq[2]
        qq[0] -= us[None, :]
        qq[1] -= vs[r0:r1, None]
        np.copyto(du[r0:r1], qq[0], casting="same_kind")
        np.copyto(dv[r0:r1], qq[1], casting="same_kind")
        bad = ~o
        du[r0:r1][bad] = 0
        dv[r0:r1][bad] = 0
        z1[r0:r1][bad] = 0
    return WindowFlow(x0, y0, du, dv, ok, z1)


def _where(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of a 2-D mask, skipping the scan when nothing is set (the usual case)."""
    if not mask.any():
        return np.empty(0, np.intp), np.empty(0, np.intp)
    return np.nonzero(mask)


def max_depth_2x2(depth1: np.ndarray, buffers: SampleBuffers | None = None) -> np.ndarray:
    """D[y, x] = largest of the depths at (x, y), (x+1, y), (x, y+1), (x+1, y+1) (clamped at the
    border; no surface = +inf): the bound used by the occlusion test, computed once per frame."""
    buffers = buffers or SampleBuffers()
    far = buffers.empty("_far", depth1.shape, np.float32)
    np.copyto(far, depth1)
    far[depth1 <= 0] = np.inf
    out = buffers.empty("_dmax", depth1.shape, np.float32)
    np.maximum(far[:, :-1], far[:, 1:], out=out[:, :-1])      # horizontal pairs
    out[:, -1] = far[:, -1]
    np.maximum(out[:-1], out[1:], out=out[:-1])                # then vertical pairs (row r with r+1)
    return out


def noc_map(du: np.ndarray, dv: np.ndarray, z1: np.ndarray, ok: np.ndarray, dmax: np.ndarray,
            rel_tol: float, abs_tol: float, out: np.ndarray | None = None) -> np.ndarray:
    """Inside the image at t+1 and not behind the surface rendered there (see module doc), for
    every pixel of a frame's flow (du, dv px, z1 metres, ok: (H, W)); ``dmax`` is
    :func:`max_depth_2x2` of the depth at t+1. Row blocks keep the scratch in cache."""
    h, w = du.shape
    out = np.empty((h, w), bool) if out is None else out
    flat = dmax.ravel()
    us = np.arange(w, dtype=np.float32)[None, :]
    step = max(1, BLOCK_PIXELS // max(w, 1))
    for r0 in range(0, h, step):
        r1 = min(r0 + step, h)
        u1 = du[r0:r1] + us
        v1 = dv[r0:r1] + np.arange(r0, r1, dtype=np.float32)[:, None]
        o = out[r0:r1]
        np.greater_equal(u1, -0.5, out=o)
        o &= u1 < w - 0.5
        o &= v1 >= -0.5
        o &= v1 < h - 0.5
        o &= ok[r0:r1]
        xi = np.floor(u1, out=u1).astype(np.int32)
        yi = np.floor(v1, out=v1).astype(np.int32)
        np.clip(xi, 0, w - 1, out=xi)
        np.clip(yi, 0, h - 1, out=yi)
        yi *= w
        yi += xi
        o &= z1[r0:r1] <= flat[yi] * np.float32(1.0 + rel_tol) + np.float32(abs_tol)
    return out


@dataclass
class _ObjectFlow:
    """Per-object results on its crop (internal)."""
    instance_id: int
    class_id: int
    mask: np.ndarray
    visible: np.ndarray
    flow: WindowFlow
    depth: np.ndarray
    has_pose_t1: bool

    @property
    def x0(self):
        return self.flow.x0

    @property
    def y0(self):
        return self.flow.y0


def _object_flows(cf0: CameraFrame, poses0: FramePoses, poses1: FramePoses, world_from_cam1, K1):
    """Amodal flow of every object, on its crop only, one folded transform per object."""
    out = []
    wc0 = poses0.world_from_camera[cf0.camera]
    for oid, od in cf0.objects.items():
        pose0, pose1 = poses0.objects[oid], poses1.objects.get(oid)
        h, w = od.depth.shape
        x0, y0 = od.x0, od.y0
        mask = od.mask
        visible = (cf0.instance[y0:y0 + h, x0:x0 + w] == oid) & mask
        if pose1 is not None:
            T = folded_transform(wc0, world_from_cam1, pose0.world_from_object, pose1.world_from_object)
            wf = window_flow(od.depth, x0, y0, cf0.intrinsics.K, K1, T)
        else:
            z = np.zeros((h, w), np.float32)
            wf = WindowFlow(x0, y0, z, z, np.zeros((h, w), bool), z)
        out.append(_ObjectFlow(oid, pose0.class_id, mask, visible, wf, od.depth, pose1 is not None))
    return out


def _background_layer(cf0: CameraFrame, poses0, world_from_cam1, K1, buffers: SampleBuffers):
    T = folded_transform(poses0.world_from_camera[cf0.camera], world_from_cam1)
    shape = cf0.background.shape
    wf = window_flow(cf0.background, 0, 0, cf0.intrinsics.K, K1, T,
                     out=(buffers.empty("M0.u", shape, np.float32), buffers.empty("M0.v", shape, np.float32),
                          buffers.empty("_bg.ok", shape, bool), buffers.empty("_bg.z1", shape, np.float32)))
    mask = buffers.empty("M0.mask", shape, np.uint32)
    np.greater(cf0.background, 0, out=mask, casting="unsafe")
    valid = buffers.empty("M0.valid", shape, np.uint32)
    np.copyto(valid, wf.ok)
    layer = {"M0.u": wf.du, "M0.v": wf.dv, "M0.mask": mask, "M0.valid": valid}
    return layer, wf


def _full_layer(cf0: CameraFrame, background: WindowFlow, objects, dmax1, poses0, poses1,
                world_from_cam1, K1, opts: FlowOptions, buffers: SampleBuffers):
    """Standard flow of the visible surface, composed from the surfaces' flows: a visible
    background pixel takes the background flow, a visible object pixel its object's flow. Where
    the full-scene depth disagrees with that surface's depth (beyond the capture tolerance), the
    pixel is recomputed from the full-scene depth, so ``full`` always follows the visible surface."""
    from .capture.reader import depth_agrees
    depth, inst = cf0.depth, cf0.instance
    H, W = depth.shape
    u, v, z1 = (buffers.empty(n, (H, W), np.float32) for n in ("full.u", "full.v", "_full.z1"))
    ok, surface, bad = (buffers.empty(n, (H, W), bool) for n in ("_full.ok", "_surface", "_bad"))
    step = max(1, BLOCK_PIXELS // max(W, 1))
    for r0 in range(0, H, step):                      # row blocks: every temporary stays in cache
        rows = slice(r0, r0 + step)
        d = depth[rows]
        s = np.greater(d, 0, out=surface[rows])
        bg = np.equal(inst[rows], 0)
        bg &= s                                       # visible background
        np.multiply(background.du[rows], bg, out=u[rows])
        np.multiply(background.dv[rows], bg, out=v[rows])
        np.multiply(background.z1[rows], bg, out=z1[rows])
        np.logical_and(bg, background.ok[rows], out=ok[rows])
        diff = np.subtract(d, cf0.background[rows])   # the capture rule |d - d_bg| <= 1e-4 d + 1e-4
        np.abs(diff, out=diff)
        tol = d * np.float32(1e-4)
        tol += np.float32(1e-4)
        np.greater(diff, tol, out=bad[rows])
        bad[rows] &= bg
    redo = [(None, _where(bad))]
    covered = buffers.zeros("_covered", (H, W), bool)
    for o in objects:
        h, w = o.mask.shape
        win = (slice(o.y0, o.y0 + h), slice(o.x0, o.x0 + w))
        m = o.visible & surface[win]
        for dst, src in ((u, o.flow.du), (v, o.flow.dv), (ok, o.flow.ok), (z1, o.flow.z1)):
            np.copyto(dst[win], src, where=m)
        covered[win] |= m
        buffers.written(covered, (o.y0, o.y0 + h, o.x0, o.x0 + w))
        # recompute from the full-scene depth: visible pixels whose depth disagrees with the object's
        rows, cols = _where(m & ~depth_agrees(depth[win], o.depth))
        redo.append((o, (rows + o.y0, cols + o.x0)))
    # visible pixels of an object outside its amodal mask (the capture check tolerates a few, in
    # or out of the object's crop): the object's motion applied to the full-scene depth there
    stray = np.not_equal(inst, 0, out=buffers.empty("_stray", (H, W), bool))
    stray &= surface
    np.greater(stray, covered, out=stray)
    if stray.any():
        rows, cols = _where(stray)
        ids = inst[rows, cols]
        for o in objects:
            pick = ids == o.instance_id
            if pick.any():
                redo.append((o, (rows[pick], cols[pick])))
    wc0 = poses0.world_from_camera[cf0.camera]
    for o, (rows, cols) in redo:
        if rows.size == 0:
            continue
        if o is None:
            T = folded_transform(wc0, world_from_cam1)
        elif o.has_pose_t1:
            T = folded_transform(wc0, world_from_cam1, poses0.objects[o.instance_id].world_from_object,
                                 poses1.objects[o.instance_id].world_from_object)
        else:
            ok[rows, cols] = False
            u[rows, cols] = v[rows, cols] = 0
            continue
        du, dv, okk, _, _, zz = rigid_flow(cols.astype(np.float64), rows.astype(np.float64),
                                           depth[rows, cols], cf0.intrinsics.K, K1, T)
        u[rows, cols], v[rows, cols], ok[rows, cols], z1[rows, cols] = du, dv, okk, np.where(okk, zz, 0)
    noc = noc_map(u, v, z1, ok, dmax1, opts.noc_rel_tol, opts.noc_abs_tol,
                  out=buffers.empty("_noc", (H, W), bool))
    valid, noc32 = buffers.empty("full.valid", (H, W), np.uint32), buffers.empty("full.noc", (H, W), np.uint32)
    np.copyto(valid, ok)
    np.copyto(noc32, noc)
    if inst.dtype != np.uint32:
        inst32 = buffers.empty("full.instance", (H, W), np.uint32)
        np.copyto(inst32, inst, casting="unsafe")
        inst = inst32
    return {"full.u": u, "full.v": v, "full.valid": valid, "full.noc": noc32, "full.instance": inst}


def _level_layer(objects: list, H: int, W: int, level: int, buffers: SampleBuffers) -> dict:
    """The seven (H, W) channels of one occlusion level from its objects' crops. Objects of a level
    never overlap, so a crop whose box meets no other box of the level is copied as a block (its
    arrays are 0 outside the mask); otherwise only its mask pixels are copied."""
    layer = {f: buffers.zeros(f"M{level}.{f}", (H, W), np.float32 if f in ("u", "v") else np.uint32)
             for f in LEVEL_FIELDS}
    boxes = [(o.x0, o.y0, o.x0 + o.mask.shape[1], o.y0 + o.mask.shape[0]) for o in objects]
    for i, o in enumerate(objects):
        x0, y0, x1, y1 = boxes[i]
        for a in layer.values():
            buffers.written(a, (y0, y1, x0, x1))
        win = (slice(y0, y1), slice(x0, x1))
        m = o.mask
        alone = not any(j != i and x0 < b[2] and b[0] < x1 and y0 < b[3] and b[1] < y1 for j, b in enumerate(boxes))
        if alone:
            layer["u"][win] = o.flow.du
            layer["v"][win] = o.flow.dv
            layer["mask"][win] = m
            layer["valid"][win] = o.flow.ok
            layer["visible"][win] = o.visible
            np.multiply(m, o.instance_id, out=layer["instance"][win], casting="unsafe")
            np.multiply(m, o.class_id, out=layer["class"][win], casting="unsafe")
        else:
            for f, src in (("u", o.flow.du), ("v", o.flow.dv), ("mask", m), ("valid", o.flow.ok),
                           ("visible", o.visible), ("instance", o.instance_id), ("class", o.class_id)):
                np.copyto(layer[f][win], src, where=m, casting="unsafe")
    return layer


def config_hash(config: dict) -> str:
    """sha256 (first 16 hex digits) of a config's canonical JSON."""
    return short_hash(config)


def compute_sample(source: CaptureSource, frame0: str, frame1: str, camera: str, *,
                   options: FlowOptions = FlowOptions(), direction: str = "forward",
                   cf0: CameraFrame | None = None, cf1: CameraFrame | None = None,
                   buffers: SampleBuffers | None = None) -> Sample:
    """The ground-truth sample of ``camera`` for the pair frame0 -> frame1 (backward: pass the later
    frame as frame0 and ``direction='backward'``). ``cf0``/``cf1`` may be passed when already read.
    ``buffers``: reuse the arrays of the previous sample computed with them (see
    :class:`SampleBuffers`: that sample's arrays are overwritten); by default all are new."""
    buffers = buffers or SampleBuffers()
    cf0 = cf0 or source.camera_frame(frame0, camera)
    cf1 = cf1 or source.camera_frame(frame1, camera)
    poses0, poses1 = source.poses(frame0), source.poses(frame1)
    if camera not in poses1.world_from_camera:
        from .errors import InputError
        raise InputError(f"no world_from_camera for camera {camera!r} at frame {frame1}")
    wc1 = poses1.world_from_camera[camera]
    K1 = cf1.intrinsics.K
    channels, background = _background_layer(cf0, poses0, wc1, K1, buffers)
    objects = _object_flows(cf0, poses0, poses1, wc1, K1)
    channels.update(_full_layer(cf0, background, objects, max_depth_2x2(cf1.depth, buffers), poses0, poses1,
                                wc1, K1, options, buffers))
    take = [o for o in objects if int(o.visible.sum()) >= max(options.min_visible_pixels, 0)]
    try:
        strat = stratify([Footprint(o.instance_id, o.x0, o.y0, o.depth) for o in take],
                         max_level=options.levels - 1, overflow=options.overflow)
    except LevelOverflowError as exc:
        raise LevelOverflowError(f"sequence {source.info.sequence}, camera {camera}, frame {frame0} -> "
                                 f"{frame1} ({direction}): {exc}") from None
    H, W = cf0.intrinsics.shape
    present = sorted(set(strat.levels.values()))
    for n in present:
        channels.update({f"M{n}.{f}": a for f, a in
                         _level_layer([o for o in take if strat.levels.get(o.instance_id) == n], H, W, n,
                                      buffers).items()})

    meta = _meta(source, cf0, cf1, frame0, frame1, camera, poses0, poses1, objects, take, strat,
                 present, options, direction)
    rgb1 = None
    return Sample(sequence=source.info.sequence, camera=camera, frame=frame0, channels=channels,
                  meta=meta, direction=direction, rgb=cf0.rgb if direction == "forward" else None,
                  rgb1=rgb1)


def _meta(source, cf0, cf1, frame0, frame1, camera, poses0, poses1, objects, take, strat, present,
          options, direction) -> dict:
    info = source.info
    taken = {o.instance_id for o in take}
    dropped = dict(strat.dropped)
    obj_meta = []
    for o in objects:
        ys, xs = np.flatnonzero(o.mask.any(axis=1)), np.flatnonzero(o.mask.any(axis=0))
        amodal = int(o.mask.sum())
        visible = int(o.visible.sum())
        entry = {"instance_id": o.instance_id, "class_id": o.class_id,
                 "class_name": info.classes.get(o.class_id, ""),
                 "level": strat.levels.get(o.instance_id),
                 "amodal_pixels": amodal, "visible_pixels": visible, "occluded_pixels": amodal - visible,
                 "valid_pixels": int(o.flow.ok[o.mask].sum()), "has_pose_t1": o.has_pose_t1,
                 "bbox": [int(o.x0 + xs.min()), int(o.y0 + ys.min()), int(o.x0 + xs.max()) + 1,
                          int(o.y0 + ys.max()) + 1]}
        if o.instance_id not in taken:
            entry["excluded"] = f"fewer than min_visible_pixels={options.min_visible_pixels} visible pixels"
        elif o.instance_id in dropped:
            entry["dropped_level"] = dropped[o.instance_id]
        obj_meta.append(entry)
    opts = asdict(options)
    gen_cfg = {"flow_options": opts, "capture": info.extra.get("config_hash"), "direction": direction}
    K0 = cf0.intrinsics
    return {
        "format": SAMPLE_FORMAT,
        "sequence": info.sequence, "camera": camera, "frame": frame0, "frame_target": frame1,
        "direction": direction,
        "image_size": [K0.width, K0.height],
        "intrinsics": {"K": K0.K.tolist(), "K_target": cf1.intrinsics.K.tolist()},
        "world_from_camera": {"t": poses0.world_from_camera[camera].tolist(),
                              "t_target": poses1.world_from_camera[camera].tolist()},
        "levels": [0] + present,
        "objects": obj_meta,
        "occlusion_edges": [to_dict(e) for e in strat.edges],
        "broken_cycle_edges": [to_dict(e) for e in strat.broken],
        "dropped_objects": [{"instance_id": i, "level": lv} for i, lv in strat.dropped],
        "noc_tolerance": {"relative": options.noc_rel_tol, "absolute_m": options.noc_abs_tol},
        "generator": {"name": GENERATOR, "version": __version__, "seed": info.extra.get("seed"),
                      "config_hash": config_hash(gen_cfg), "options": opts},
    }
