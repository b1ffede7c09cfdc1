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

import hashlib
import json
from dataclasses import asdict, dataclass

import numpy as np

from . import GENERATOR, __version__
from .capture.records import CameraFrame, CaptureSource, FramePoses, to_dict
from .geometry import invert_pose, pixel_grid, project, transform_points, unproject
from .sample import NUM_LEVELS, SAMPLE_FORMAT, Sample
from .stratify import Footprint, stratify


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
        if self.overflow not in ("drop", "error"):
            raise ValueError(f"overflow must be 'drop' or 'error', got {self.overflow!r}")
        if self.min_visible_pixels < 0:
            raise ValueError("min_visible_pixels must be >= 0")


def folded_transform(world_from_cam0, world_from_cam1, world_from_s0=None, world_from_s1=None) -> np.ndarray:
    """``cam1_from_cam0`` of a surface: static world when the surface poses are None."""
    cam1_from_world = invert_pose(world_from_cam1)
    if world_from_s0 is None:
        return cam1_from_world @ world_from_cam0
    return cam1_from_world @ world_from_s1 @ invert_pose(world_from_s0) @ world_from_cam0


def rigid_flow(us, vs, depth, K0, K1, cam1_from_cam0):
    """Flow of pixels (us, vs) (1-D float64) with z-``depth`` under one rigid transform.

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


def not_occluded(u1, v1, z1, depth1: np.ndarray, rel_tol: float, abs_tol: float) -> np.ndarray:
    """Inside the image at t+1 and not behind the surface rendered there (see module doc)."""
    h, w = depth1.shape
    inside = (u1 >= -0.5) & (u1 < w - 0.5) & (v1 >= -0.5) & (v1 < h - 0.5)
    out = np.zeros(u1.shape, bool)
    if not inside.any():
        return out
    uu, vv, zz = u1[inside], v1[inside], z1[inside]
    x0 = np.clip(np.floor(uu).astype(np.int64), 0, w - 1)
    y0 = np.clip(np.floor(vv).astype(np.int64), 0, h - 1)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    far = np.where(depth1 > 0, depth1, np.inf).astype(np.float64)
    d = np.maximum(np.maximum(far[y0, x0], far[y0, x1]), np.maximum(far[y1, x0], far[y1, x1]))
    out[inside] = zz <= d * (1.0 + rel_tol) + abs_tol
    return out


@dataclass
class _ObjectFlow:
    """Per-object results on its crop (internal)."""
    instance_id: int
    class_id: int
    x0: int
    y0: int
    mask: np.ndarray
    visible: np.ndarray
    valid: np.ndarray
    u: np.ndarray
    v: np.ndarray
    depth: np.ndarray
    has_pose_t1: bool


def _object_flow(cf0: CameraFrame, poses0: FramePoses, poses1: FramePoses, world_from_cam1, K1):
    out = []
    wc0 = poses0.world_from_camera[cf0.camera]
    for oid, od in cf0.objects.items():
        pose0, pose1 = poses0.objects[oid], poses1.objects.get(oid)
        mask = od.mask
        h, w = mask.shape
        x0, y0 = od.x0, od.y0
        visible = (cf0.instance[y0:y0 + h, x0:x0 + w] == oid) & mask
        u = np.zeros((h, w), np.float32)
        v = np.zeros((h, w), np.float32)
        valid = np.zeros((h, w), bool)
        if pose1 is not None:
            us, vs = pixel_grid(x0, y0, w, h)
            T = folded_transform(wc0, world_from_cam1, pose0.world_from_object, pose1.world_from_object)
            du, dv, ok, *_ = rigid_flow(us[mask], vs[mask], od.depth[mask], cf0.intrinsics.K, K1, T)
            u[mask], v[mask], valid[mask] = du, dv, ok
        out.append(_ObjectFlow(oid, pose0.class_id, x0, y0, mask, visible, valid, u, v, od.depth, pose1 is not None))
    return out


def _full_layer(cf0: CameraFrame, cf1_depth, poses0, poses1, world_from_cam1, K1, opts: FlowOptions):
    """Standard flow of the visible surface: background pixels static, object pixels per object."""
    H, W = cf0.intrinsics.shape
    K0 = cf0.intrinsics.K
    wc0 = poses0.world_from_camera[cf0.camera]
    u = np.zeros((H, W), np.float32)
    v = np.zeros((H, W), np.float32)
    valid = np.zeros((H, W), np.uint32)
    noc = np.zeros((H, W), np.uint32)
    surface = cf0.depth > 0
    groups = [(None, surface & (cf0.instance == 0), 0, 0)]   # (object id, mask, x0, y0)
    for oid, od in cf0.objects.items():
        x0, y0, x1, y1 = od.window
        m = (cf0.instance[y0:y1, x0:x1] == oid) & surface[y0:y1, x0:x1]
        groups.append((oid, m, x0, y0))
    for oid, m, x0, y0 in groups:
        if not m.any():
            continue
        rows, cols = np.nonzero(m)
        rows, cols = rows + y0, cols + x0
        if oid is None:
            T = folded_transform(wc0, world_from_cam1)
        elif oid in poses1.objects:
            T = folded_transform(wc0, world_from_cam1, poses0.objects[oid].world_from_object,
                                 poses1.objects[oid].world_from_object)
        else:
            continue   # no pose at t+1: flow undefined, valid stays 0
        du, dv, ok, u1, v1, z1 = rigid_flow(cols.astype(np.float64), rows.astype(np.float64),
                                            cf0.depth[rows, cols], K0, K1, T)
        u[rows, cols], v[rows, cols] = du, dv
        valid[rows, cols] = ok
        noc[rows, cols] = ok & not_occluded(u1, v1, z1, cf1_depth, opts.noc_rel_tol, opts.noc_abs_tol)
    return {"full.u": u, "full.v": v, "full.valid": valid, "full.noc": noc,
            "full.instance": cf0.instance.astype(np.uint32)}


def _background_layer(cf0: CameraFrame, poses0, world_from_cam1, K1):
    H, W = cf0.intrinsics.shape
    mask = cf0.background > 0
    u = np.zeros((H, W), np.float32)
    v = np.zeros((H, W), np.float32)
    valid = np.zeros((H, W), np.uint32)
    rows, cols = np.nonzero(mask)
    T = folded_transform(poses0.world_from_camera[cf0.camera], world_from_cam1)
    du, dv, ok, *_ = rigid_flow(cols.astype(np.float64), rows.astype(np.float64),
                                cf0.background[rows, cols], cf0.intrinsics.K, K1, T)
    u[rows, cols], v[rows, cols], valid[rows, cols] = du, dv, ok
    return {"M0.u": u, "M0.v": v, "M0.mask": mask.astype(np.uint32), "M0.valid": valid}


def config_hash(config: dict) -> str:
    """sha256 (first 16 hex digits) of a config's canonical JSON."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


def compute_sample(source: CaptureSource, frame0: str, frame1: str, camera: str, *,
                   options: FlowOptions = FlowOptions(), direction: str = "forward",
                   cf0: CameraFrame | None = None, cf1: CameraFrame | None = None) -> Sample:
    """The ground-truth sample of ``camera`` for the pair frame0 -> frame1 (backward: pass the later
    frame as frame0 and ``direction='backward'``). ``cf0``/``cf1`` may be passed when already read."""
    cf0 = cf0 or source.camera_frame(frame0, camera)
    cf1 = cf1 or source.camera_frame(frame1, camera)
    poses0, poses1 = source.poses(frame0), source.poses(frame1)
    if camera not in poses1.world_from_camera:
        from .errors import InputError
        raise InputError(f"no world_from_camera for camera {camera!r} at frame {frame1}")
    wc1 = poses1.world_from_camera[camera]
    K1 = cf1.intrinsics.K
    channels = _full_layer(cf0, cf1.depth, poses0, poses1, wc1, K1, options)
    channels.update(_background_layer(cf0, poses0, wc1, K1))

    objects = _object_flow(cf0, poses0, poses1, wc1, K1)
    take = [o for o in objects if int(o.visible.sum()) >= max(options.min_visible_pixels, 0)]
    strat = stratify([Footprint(o.instance_id, o.x0, o.y0, o.depth) for o in take],
                     max_level=options.levels - 1, overflow=options.overflow)
    H, W = cf0.intrinsics.shape
    present = sorted(set(strat.levels.values()))
    for n in present:
        layer = {f: np.zeros((H, W), np.float32 if f in ("u", "v") else np.uint32)
                 for f in ("u", "v", "mask", "valid", "visible", "instance", "class")}
        for o in take:
            if strat.levels.get(o.instance_id) != n:
                continue
            h, w = o.mask.shape
            win = (slice(o.y0, o.y0 + h), slice(o.x0, o.x0 + w))
            m = o.mask
            layer["u"][win][m] = o.u[m]
            layer["v"][win][m] = o.v[m]
            layer["mask"][win][m] = 1
            layer["valid"][win][m] = o.valid[m]
            layer["visible"][win][m] = o.visible[m]
            layer["instance"][win][m] = o.instance_id
            layer["class"][win][m] = o.class_id
        channels.update({f"M{n}.{f}": a for f, a in layer.items()})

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
        ys, xs = np.nonzero(o.mask)
        amodal = int(o.mask.sum())
        visible = int(o.visible.sum())
        entry = {"instance_id": o.instance_id, "class_id": o.class_id,
                 "class_name": info.classes.get(o.class_id, ""),
                 "level": strat.levels.get(o.instance_id),
                 "amodal_pixels": amodal, "visible_pixels": visible, "occluded_pixels": amodal - visible,
                 "valid_pixels": int(o.valid.sum()), "has_pose_t1": o.has_pose_t1,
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
        "implied_edges": [to_dict(e) for e in strat.implied],
        "dropped_objects": [{"instance_id": i, "level": lv} for i, lv in strat.dropped],
        "noc_tolerance": {"relative": options.noc_rel_tol, "absolute_m": options.noc_abs_tol},
        "generator": {"name": GENERATOR, "version": __version__, "seed": info.extra.get("seed"),
                      "config_hash": config_hash(gen_cfg), "options": opts},
    }
