"""The layers of a sample from its surfaces' flows: background (M0), standard (``full``, the
visible surface) and one occlusion level (M1..M7).

A rigid object moves with one folded transform (:func:`.kernels.window_flow`); a non-rigid one
(its capture file carries ``next.*`` / ``prev.*``) with its own point per pixel
(:func:`.kernels.points_flow`), over its whole amodal mask, for the level layers and for its
visible pixels in ``full``. A visible pixel of a non-rigid object whose full-scene depth disagrees
with the object's (or that lies outside its amodal mask) has no known motion: it is invalid in
``full`` (a rigid object's is recomputed from the full-scene depth).

Every layer carries its depth channels: ``depth``, the z at t of the layer's surface (the
capture's full-scene depth for ``full``, the empty scene's for M0, the object's own amodal depth
for a level), and ``depth1``, the z in camera t+1 of the moved point, which the flow kernels
compute anyway (their ``z1``): no pass of its own. ``full.depth`` and ``M0.depth`` are the camera
frame's own depth arrays, not copies (as ``full.instance`` is its instance array).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..capture.records import CameraFrame, FramePoses
from ..capture.rules import DEPTH_ABS_TOL, DEPTH_REL_TOL, depth_agrees
from ..schema import DEPTH_FIELDS, LEVEL_FIELDS, channel_dtype
from .buffers import BLOCK_PIXELS, SampleBuffers
from ..errors import InputError
from ..geometry import invert_pose
from .kernels import WindowFlow, folded_transform, noc_map, nonzero, points_flow, rigid_flow, window_flow

if TYPE_CHECKING:
    from . import FlowOptions

@dataclass
class ObjectFlow:
    """One object's amodal flow on its crop: masks (h, w) bool, depth (h, w) float32 metres."""
    instance_id: int
    class_id: int
    mask: np.ndarray
    visible: np.ndarray
    flow: WindowFlow
    depth: np.ndarray
    has_pose_t1: bool
    per_pixel: bool = False       # moved by its per-pixel points (non-rigid), not the folded transform

    @property
    def x0(self):
        return self.flow.x0

    @property
    def y0(self):
        return self.flow.y0


def object_flows(cf0: CameraFrame, poses0: FramePoses, poses1: FramePoses, world_from_cam1, K1,
                 motion: str | None = None, where: str = ""):
    """Amodal flow of every object, on its crop only: one folded transform per rigid object, the
    per-pixel points ``motion`` (``'next'`` for the next listed frame, ``'prev'`` for the previous
    one, None for any other pair) of a non-rigid one. A non-rigid object with a pose at t+1 but
    without those points is an :class:`InputError` (its flow is undefined); ``where`` names the
    sample in that message."""
    out = []
    wc0 = poses0.world_from_camera[cf0.camera]
    cam1_from_world = None
    for oid, od in cf0.objects.items():
        pose0, pose1 = poses0.objects[oid], poses1.objects.get(oid)
        h, w = od.depth.shape
        x0, y0 = od.x0, od.y0
        mask = od.mask
        visible = (cf0.instance[y0:y0 + h, x0:x0 + w] == oid) & mask
        per_pixel = not od.rigid
        if pose1 is not None and per_pixel:
            points = od.motion(motion) if motion is not None else None
            if points is None:
                have = [k for k in ("next", "prev") if od.motion(k) is not None]
                need = f"{motion}.X/Y/Z" if motion else "the motion between adjacent frames only"
                raise InputError(f"{where}: object {oid} moves per pixel (its file at frame {cf0.frame} has "
                                 f"{' and '.join(f'{k}.X/Y/Z' for k in have)}) but this pair needs {need}; write "
                                 f"next.* wherever the next listed frame has its pose and prev.* wherever the previous "
                                 f"one has (or neither: the object then moves rigidly)")
            if cam1_from_world is None:
                cam1_from_world = invert_pose(world_from_cam1)
            wf = points_flow(points, mask, x0, y0, K1, cam1_from_world @ pose1.world_from_object)
        elif pose1 is not None:
            T = folded_transform(wc0, world_from_cam1, pose0.world_from_object, pose1.world_from_object)
            wf = window_flow(od.depth, x0, y0, cf0.intrinsics.K, K1, T)
        else:
            z = np.zeros((h, w), np.float32)
            wf = WindowFlow(x0, y0, z, z, np.zeros((h, w), bool), z)
        out.append(ObjectFlow(oid, pose0.class_id, mask, visible, wf, od.depth, pose1 is not None, per_pixel))
    return out


def background_layer(cf0: CameraFrame, poses0, world_from_cam1, K1, buffers: SampleBuffers):
    T = folded_transform(poses0.world_from_camera[cf0.camera], world_from_cam1)
    shape = cf0.background.shape
    wf = window_flow(cf0.background, 0, 0, cf0.intrinsics.K, K1, T,
                     out=(buffers.empty("M0.u", shape, np.float32), buffers.empty("M0.v", shape, np.float32),
                          buffers.empty("_bg.ok", shape, bool), buffers.empty("M0.depth1", shape, np.float32)))
    mask = buffers.empty("M0.mask", shape, np.uint32)
    np.greater(cf0.background, 0, out=mask, casting="unsafe")
    valid = buffers.empty("M0.valid", shape, np.uint32)
    np.copyto(valid, wf.ok)
    layer = {"M0.u": wf.du, "M0.v": wf.dv, "M0.mask": mask, "M0.valid": valid,
             "M0.depth": cf0.background, "M0.depth1": wf.z1}
    return layer, wf


def full_layer(cf0: CameraFrame, background: WindowFlow, objects, dmax1, poses0, poses1,
                world_from_cam1, K1, opts: FlowOptions, buffers: SampleBuffers):
    """Standard flow of the visible surface, composed from the surfaces' flows: a visible
    background pixel takes the background flow, a visible object pixel its object's flow. Where
    the full-scene depth disagrees with that surface's depth (beyond the capture tolerance), the
    pixel is recomputed from the full-scene depth, so ``full`` always follows the visible surface."""
    depth, inst = cf0.depth, cf0.instance
    H, W = depth.shape
    u, v, z1 = (buffers.empty(n, (H, W), np.float32) for n in ("full.u", "full.v", "full.depth1"))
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
        diff = np.subtract(d, cf0.background[rows])   # the capture rule (capture.rules.depth_agrees)
        np.abs(diff, out=diff)
        tol = d * np.float32(DEPTH_REL_TOL)
        tol += np.float32(DEPTH_ABS_TOL)
        np.greater(diff, tol, out=bad[rows])
        bad[rows] &= bg
    redo = [(None, nonzero(bad))]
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
        rows, cols = nonzero(m & ~depth_agrees(depth[win], o.depth))
        redo.append((o, (rows + o.y0, cols + o.x0)))
    # visible pixels of an object outside its amodal mask (the capture check tolerates a few, in
    # or out of the object's crop): the object's motion applied to the full-scene depth there
    stray = np.not_equal(inst, 0, out=buffers.empty("_stray", (H, W), bool))
    stray &= surface
    np.greater(stray, covered, out=stray)
    if stray.any():
        rows, cols = nonzero(stray)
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
        elif o.has_pose_t1 and not o.per_pixel:
            T = folded_transform(wc0, world_from_cam1, poses0.objects[o.instance_id].world_from_object,
                                 poses1.objects[o.instance_id].world_from_object)
        else:                    # no pose at t+1, or a non-rigid object's point is unknown here
            ok[rows, cols] = False
            u[rows, cols] = v[rows, cols] = z1[rows, cols] = 0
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
    return {"full.u": u, "full.v": v, "full.valid": valid, "full.noc": noc32, "full.instance": inst,
            "full.depth": depth, "full.depth1": z1}


def level_layer(objects: list, H: int, W: int, level: int, buffers: SampleBuffers) -> dict:
    """The nine (H, W) channels of one occlusion level from its objects' crops (the seven of
    :data:`~asdflow_gt.schema.LEVEL_FIELDS`, then depth and depth1). Objects of a level never
    overlap, so a crop whose box meets no other box of the level is copied as a block (its arrays
    are 0 outside the mask); otherwise only its mask pixels are copied."""
    layer = {f: buffers.zeros(f"M{level}.{f}", (H, W), channel_dtype(f"M{level}.{f}"))
             for f in LEVEL_FIELDS + DEPTH_FIELDS}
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
            layer["depth"][win] = o.depth
            layer["depth1"][win] = o.flow.z1
            np.multiply(m, o.instance_id, out=layer["instance"][win], casting="unsafe")
            np.multiply(m, o.class_id, out=layer["class"][win], casting="unsafe")
        else:
            for f, src in (("u", o.flow.du), ("v", o.flow.dv), ("mask", m), ("valid", o.flow.ok),
                           ("visible", o.visible), ("instance", o.instance_id), ("class", o.class_id),
                           ("depth", o.depth), ("depth1", o.flow.z1)):
                np.copyto(layer[f][win], src, where=m, casting="unsafe")
    return layer


__all__ = ["ObjectFlow", "background_layer", "full_layer", "level_layer", "object_flows"]
