"""The obvious dense version of the flow stage, kept to check the fast path and to benchmark it.

Every object is handled on full-frame arrays (its depth pasted into an H x W frame, every pixel
unprojected, moved and projected with the three pure functions of :mod:`geometry`). It is slow by
design and shares no code with :mod:`flow` beyond those functions and the stratification, so the
tests that hold the two equal check the crop, window and composition logic of the fast path.

A non-rigid object (per-pixel ``next.*`` / ``prev.*`` in its capture file) is moved the obvious
way too: its points pasted into H x W x 3 arrays, every pixel moved by
``camera1_from_world @ world_from_object(t1)`` and projected; where its visible pixels' full-scene
depth disagrees with its own depth, or a visible pixel lies outside its mask, the standard flow is
invalid (no motion is known there).

Depth: ``depth`` is the capture's depth of each layer's surface (full-scene, empty-scene, the
object's own), ``depth1`` the z of the moved point in camera t+1, 0 where the flow is not valid.
"""
from __future__ import annotations

import numpy as np

from .capture.records import CaptureSource
from .flow import folded_transform
from .capture.rules import depth_agrees
from .geometry import invert_pose, pixel_grid, project, transform_points, unproject
from .stratify import Footprint, stratify


def _dense_flow(depth, K0, K1, T):
    H, W = depth.shape
    us, vs = pixel_grid(0, 0, W, H)
    p1 = transform_points(T, unproject(us.ravel(), vs.ravel(), depth.ravel(), K0))
    u1, v1, z1 = project(p1, K1)
    ok = (z1 > 0) & (depth.ravel() > 0)
    du = np.where(ok, u1 - us.ravel(), 0).reshape(H, W)
    dv = np.where(ok, v1 - vs.ravel(), 0).reshape(H, W)
    return du, dv, ok.reshape(H, W), np.where(ok, z1, 0).reshape(H, W), u1.reshape(H, W), v1.reshape(H, W)


def _dense_points_flow(points, mask, K1, cam1_from_object1):
    """Flow of every pixel of a full-frame (H, W, 3) array of object points at t+1 (mask: (H, W))."""
    H, W = mask.shape
    us, vs = pixel_grid(0, 0, W, H)
    p1 = transform_points(cam1_from_object1, np.where(mask[..., None], points, 0).reshape(-1, 3).astype(np.float64))
    u1, v1, z1 = project(p1, K1)
    ok = (z1 > 0) & mask.ravel()
    du = np.where(ok, u1 - us.ravel(), 0).reshape(H, W)
    dv = np.where(ok, v1 - vs.ravel(), 0).reshape(H, W)
    return du, dv, ok.reshape(H, W), np.where(ok, z1, 0).reshape(H, W), u1.reshape(H, W), v1.reshape(H, W)


def dense_layers(source: CaptureSource, frame0: str, frame1: str, camera: str, *, levels: int = 8,
                 noc_rel_tol: float = 1e-3, noc_abs_tol: float = 1e-3) -> dict:
    """Channels of the sample of (frame0 -> frame1, camera), computed densely (no meta)."""
    cf0, cf1 = source.camera_frame(frame0, camera), source.camera_frame(frame1, camera)
    p0, p1 = source.poses(frame0), source.poses(frame1)
    K0, K1 = cf0.intrinsics.K, cf1.intrinsics.K
    wc0, wc1 = p0.world_from_camera[camera], p1.world_from_camera[camera]
    H, W = cf0.intrinsics.shape
    out = {}
    du, dv, ok, z1, _, _ = _dense_flow(cf0.background, K0, K1, folded_transform(wc0, wc1))
    out.update({"M0.u": du, "M0.v": dv, "M0.mask": cf0.background > 0, "M0.valid": ok,
                "M0.depth": cf0.background, "M0.depth1": z1})

    transforms = {0: folded_transform(wc0, wc1)}
    frames, moved = {}, {}
    order = list(source.info.frames)
    step = order.index(frame1) - order.index(frame0)
    for oid, od in cf0.objects.items():
        full = np.zeros((H, W), np.float32)
        x0, y0, x1, y1 = od.window
        full[y0:y1, x0:x1] = od.depth
        points = od.next_points if step == 1 else od.prev_points if step == -1 else None
        if oid in p1.objects and points is not None:
            pts = np.zeros((H, W, 3), np.float32)
            pts[y0:y1, x0:x1] = points
            moved[oid] = _dense_points_flow(pts, full > 0, K1, invert_pose(wc1) @ p1.objects[oid].world_from_object)
            frames[oid] = (full,) + moved[oid][:4]
        elif oid in p1.objects:
            transforms[oid] = folded_transform(wc0, wc1, p0.objects[oid].world_from_object,
                                               p1.objects[oid].world_from_object)
            frames[oid] = (full,) + _dense_flow(full, K0, K1, transforms[oid])[:4]
        else:
            frames[oid] = (full, np.zeros((H, W)), np.zeros((H, W)), np.zeros((H, W), bool), np.zeros((H, W)))

    # full layer: every pixel from the full-scene depth with the motion of its visible surface
    fu, fv = np.zeros((H, W)), np.zeros((H, W))
    fok, fnoc, fz1 = np.zeros((H, W), bool), np.zeros((H, W), bool), np.zeros((H, W))
    far = np.where(cf1.depth > 0, cf1.depth, np.inf).astype(np.float64)
    for sid in np.unique(cf0.instance):
        sel = (cf0.instance == sid) & (cf0.depth > 0)
        if int(sid) in moved:         # non-rigid: its own points, where the visible surface is the object's
            obj = frames[int(sid)][0]
            known = sel & (obj > 0) & depth_agrees(cf0.depth, obj)
            du, dv, ok, z1, u1, v1 = moved[int(sid)]
            ok = ok & known
            du, dv, z1 = np.where(ok, du, 0), np.where(ok, dv, 0), np.where(ok, z1, 0)
        elif int(sid) not in transforms:
            continue
        else:
            du, dv, ok, z1, u1, v1 = _dense_flow(np.where(sel, cf0.depth, 0), K0, K1, transforms[int(sid)])
        fu[sel], fv[sel], fok[sel], fz1[sel] = du[sel], dv[sel], ok[sel], z1[sel]
        inside = sel & ok & (u1 >= -0.5) & (u1 < W - 0.5) & (v1 >= -0.5) & (v1 < H - 0.5)
        xa = np.clip(np.floor(np.where(inside, u1, 0)).astype(int), 0, W - 1)
        ya = np.clip(np.floor(np.where(inside, v1, 0)).astype(int), 0, H - 1)
        xb, yb = np.minimum(xa + 1, W - 1), np.minimum(ya + 1, H - 1)
        d = np.maximum.reduce([far[ya, xa], far[ya, xb], far[yb, xa], far[yb, xb]])
        fnoc[inside] = (z1 <= d * (1 + noc_rel_tol) + noc_abs_tol)[inside]
    out.update({"full.u": fu, "full.v": fv, "full.valid": fok, "full.noc": fnoc, "full.instance": cf0.instance,
                "full.depth": cf0.depth, "full.depth1": fz1})

    take = [oid for oid in frames if np.count_nonzero((cf0.instance == oid) & (frames[oid][0] > 0)) >= 1]
    strat = stratify([Footprint(oid, cf0.objects[oid].x0, cf0.objects[oid].y0, cf0.objects[oid].depth)
                      for oid in take], max_level=levels - 1)
    for n in sorted(set(strat.levels.values())):
        layer = {f: np.zeros((H, W)) for f in ("u", "v", "mask", "valid", "visible", "instance", "class",
                                                "depth", "depth1")}
        for oid, lv in strat.levels.items():
            if lv != n:
                continue
            full, du, dv, ok, z1 = frames[oid]
            m = full > 0
            layer["u"][m], layer["v"][m], layer["valid"][m] = du[m], dv[m], ok[m]
            layer["depth"][m], layer["depth1"][m] = full[m], z1[m]
            layer["mask"][m] = 1
            layer["visible"][m] = cf0.instance[m] == oid
            layer["instance"][m] = oid
            layer["class"][m] = p0.objects[oid].class_id
        out.update({f"M{n}.{f}": a for f, a in layer.items()})
    return out


__all__ = ["dense_layers"]
