"""The obvious dense version of the flow stage, kept to check the fast path and to benchmark it.

Every object is handled on full-frame arrays (its depth pasted into an H x W frame, every pixel
unprojected, moved and projected with the three pure functions of :mod:`geometry`). It is slow by
design and shares no code with :mod:`flow` beyond those functions and the stratification, so the
tests that hold the two equal check the crop, window and composition logic of the fast path.
"""
from __future__ import annotations

import numpy as np

from .capture.records import CaptureSource
from .flow import folded_transform
from .geometry import pixel_grid, project, transform_points, unproject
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


def dense_layers(source: CaptureSource, frame0: str, frame1: str, camera: str, *, levels: int = 8,
                 noc_rel_tol: float = 1e-3, noc_abs_tol: float = 1e-3) -> dict:
    """Channels of the sample of (frame0 -> frame1, camera), computed densely (no meta)."""
    cf0, cf1 = source.camera_frame(frame0, camera), source.camera_frame(frame1, camera)
    p0, p1 = source.poses(frame0), source.poses(frame1)
    K0, K1 = cf0.intrinsics.K, cf1.intrinsics.K
    wc0, wc1 = p0.world_from_camera[camera], p1.world_from_camera[camera]
    H, W = cf0.intrinsics.shape
    out = {}
    du, dv, ok, _, _, _ = _dense_flow(cf0.background, K0, K1, folded_transform(wc0, wc1))
    out.update({"M0.u": du, "M0.v": dv, "M0.mask": cf0.background > 0, "M0.valid": ok})

    transforms = {0: folded_transform(wc0, wc1)}
    frames = {}
    for oid, od in cf0.objects.items():
        full = np.zeros((H, W), np.float32)
        x0, y0, x1, y1 = od.window
        full[y0:y1, x0:x1] = od.depth
        if oid in p1.objects:
            transforms[oid] = folded_transform(wc0, wc1, p0.objects[oid].world_from_object,
                                               p1.objects[oid].world_from_object)
            frames[oid] = (full,) + _dense_flow(full, K0, K1, transforms[oid])[:3]
        else:
            frames[oid] = (full, np.zeros((H, W)), np.zeros((H, W)), np.zeros((H, W), bool))

    # full layer: every pixel from the full-scene depth with the motion of its visible surface
    fu, fv = np.zeros((H, W)), np.zeros((H, W))
    fok, fnoc = np.zeros((H, W), bool), np.zeros((H, W), bool)
    far = np.where(cf1.depth > 0, cf1.depth, np.inf).astype(np.float64)
    for sid in np.unique(cf0.instance):
        sel = (cf0.instance == sid) & (cf0.depth > 0)
        if int(sid) not in transforms:
            continue
        du, dv, ok, z1, u1, v1 = _dense_flow(np.where(sel, cf0.depth, 0), K0, K1, transforms[int(sid)])
        fu[sel], fv[sel], fok[sel] = du[sel], dv[sel], ok[sel]
        inside = sel & ok & (u1 >= -0.5) & (u1 < W - 0.5) & (v1 >= -0.5) & (v1 < H - 0.5)
        xa = np.clip(np.floor(np.where(inside, u1, 0)).astype(int), 0, W - 1)
        ya = np.clip(np.floor(np.where(inside, v1, 0)).astype(int), 0, H - 1)
        xb, yb = np.minimum(xa + 1, W - 1), np.minimum(ya + 1, H - 1)
        d = np.maximum.reduce([far[ya, xa], far[ya, xb], far[yb, xa], far[yb, xb]])
        fnoc[inside] = (z1 <= d * (1 + noc_rel_tol) + noc_abs_tol)[inside]
    out.update({"full.u": fu, "full.v": fv, "full.valid": fok, "full.noc": fnoc, "full.instance": cf0.instance})

    take = [oid for oid in frames if np.count_nonzero((cf0.instance == oid) & (frames[oid][0] > 0)) >= 1]
    strat = stratify([Footprint(oid, cf0.objects[oid].x0, cf0.objects[oid].y0, cf0.objects[oid].depth)
                      for oid in take], max_level=levels - 1)
    for n in sorted(set(strat.levels.values())):
        layer = {f: np.zeros((H, W)) for f in ("u", "v", "mask", "valid", "visible", "instance", "class")}
        for oid, lv in strat.levels.items():
            if lv != n:
                continue
            full, du, dv, ok = frames[oid]
            m = full > 0
            layer["u"][m], layer["v"][m], layer["valid"][m] = du[m], dv[m], ok[m]
            layer["mask"][m] = 1
            layer["visible"][m] = cf0.instance[m] == oid
            layer["instance"][m] = oid
            layer["class"][m] = p0.objects[oid].class_id
        out.update({f"M{n}.{f}": a for f, a in layer.items()})
    return out


__all__ = ["dense_layers"]
