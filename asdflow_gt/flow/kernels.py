"""The flow kernels: one folded rigid transform per surface, applied to a window of pixels
(unproject -> move -> reproject); the per-pixel motion of a non-rigid surface (its points at t+1,
reprojected); the 2x2 depth bound at t+1 and the occlusion test (``noc``).

Pixels are integer pixel centres (OpenCV); depth is planar z, float32 metres, 0 = no surface.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import invert_pose, project, transform_points, unproject
from .buffers import BLOCK_PIXELS, SampleBuffers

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


def points_flow(points: np.ndarray, mask: np.ndarray, x0: int, y0: int, K1, cam1_from_object1) -> WindowFlow:
    """Flow of a non-rigid surface over a window (h, w) at (x0, y0): ``points`` (h, w, 3) float32
    metres are the surface points rendered at each pixel, in the object's frame at t+1 (the
    capture's ``next.*`` or ``prev.*``); ``cam1_from_object1`` = ``camera1_from_world @
    world_from_object(t1)``. The moved point is ``cam1_from_object1 . points(p)``, its flow
    ``pi(K1 X) - p``, ok where ``mask`` and z > 0 (du, dv, z1 are 0 elsewhere). ``K1 R`` and
    ``K1 t`` are folded once, so a pixel costs nine multiply-adds and a division (float64), in
    row blocks whose scratch stays in cache."""
    h, w = mask.shape
    R, t = cam1_from_object1[:3, :3], cam1_from_object1[:3, 3]
    A, b = K1 @ R, K1 @ t
    du, dv, z1 = (np.empty((h, w), np.float32) for _ in range(3))
    ok = np.empty((h, w), bool)
    us = np.arange(x0, x0 + w, dtype=np.float64)
    step = max(1, BLOCK_PIXELS // max(w, 1))
    for r0 in range(0, h, step):
        r1 = min(r0 + step, h)
        P = points[r0:r1].astype(np.float64)
        q = [P[..., 0] * A[i, 0] + P[..., 1] * A[i, 1] + P[..., 2] * A[i, 2] + b[i] for i in range(3)]
        o = ok[r0:r1]
        np.greater(q[2], 0, out=o)
        o &= mask[r0:r1]
        inv = np.divide(1.0, q[2], out=np.zeros_like(q[2]), where=o)
        q[0] *= inv
        q[0] -= us[None, :]
        q[1] *= inv
        q[1] -= np.arange(y0 + r0, y0 + r1, dtype=np.float64)[:, None]
        bad = ~o
        for src, dst in ((q[0], du), (q[1], dv), (q[2], z1)):
            src[bad] = 0
            np.copyto(dst[r0:r1], src, casting="same_kind")
    return WindowFlow(x0, y0, du, dv, ok, z1)


def nonzero(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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



__all__ = ["WindowFlow", "folded_transform", "max_depth_2x2", "noc_map", "nonzero", "points_flow", "rigid_flow",
           "window_flow"]
