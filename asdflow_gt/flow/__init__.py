"""Layered modal and amodal flow of one camera and frame pair: unproject -> move -> reproject.

Each surface S (an object, or the static world for the background) has one folded transform
``cam1_from_cam0 = camera1_from_world @ world_from_S(t1) @ S_from_world(t0) @ world_from_camera0``
computed once; flow at a pixel p with depth d is ``pi(K1 cam1_from_cam0 d K0^-1 p~) - p``, valid
where the moved point has z > 0. A non-rigid object (its capture carries ``next.*`` / ``prev.*``)
moves each pixel's own point instead: ``X1 = camera1_from_world @ world_from_S(t1) @ next(p)``
(``prev`` when frame1 is the previous listed frame); any other pair of frames is undefined for it. Work is done only on each object's crop (its amodal bounding
box), never on a full-frame array per object; the only full-frame arrays are the output layers.

``full.noc``: the moved point lands inside the image (pixel centres at 0 .. W-1, the image
extends half a pixel further) and is not behind the surface rendered at t+1 there: with D the
largest of the four depths around the landing point (no surface = infinitely far), the point is
occluded when ``z1 > D * (1 + noc_rel_tol) + noc_abs_tol``. On a plane, D bounds the exact depth
from above, so visible points are never marked occluded by interpolation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..capture.records import CameraFrame, CaptureSource
from ..errors import InputError, LevelOverflowError
from ..sample import Sample
from ..schema import NUM_LEVELS, check_overflow
from ..stratify import Footprint, stratify
from .buffers import SampleBuffers
from .kernels import folded_transform, max_depth_2x2, rigid_flow
from .layers import background_layer, full_layer, level_layer, object_flows
from .meta import SampleParts, config_hash, sample_meta


@dataclass(frozen=True)
class FlowOptions:
    """Tuning of the flow stage (keyword-only in every API that takes it)."""
    levels: int = NUM_LEVELS           # M0 .. M{levels-1}
    overflow: str = "drop"             # 'drop' (record) or 'error'
    min_visible_pixels: int = 1
    noc_rel_tol: float = 1e-3
    noc_abs_tol: float = 1e-3          # metres

    def __post_init__(self):
        for name in ("levels", "min_visible_pixels"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ValueError(f"{name} must be an integer, got {v!r}")
        for name in ("noc_rel_tol", "noc_abs_tol"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not v >= 0:
                raise ValueError(f"{name} must be a number >= 0, got {v!r}")
        if not 2 <= self.levels <= NUM_LEVELS:
            raise ValueError(f"levels must be 2..{NUM_LEVELS}, got {self.levels}")
        check_overflow(self.overflow)
        if self.min_visible_pixels < 0:
            raise ValueError("min_visible_pixels must be >= 0")


def pair_motion(source: CaptureSource, frame0: str, frame1: str) -> str | None:
    """Which per-pixel motion of a non-rigid object moves frame0's pixels to frame1: 'next' when
    frame1 is the next listed frame, 'prev' when it is the previous one, else None (undefined)."""
    frames = source.info.frames
    if frame0 not in frames or frame1 not in frames:
        return None
    return {1: "next", -1: "prev"}.get(frames.index(frame1) - frames.index(frame0))


def compute_sample(source: CaptureSource, frame0: str, frame1: str, camera: str, *,
                   options: FlowOptions = FlowOptions(), direction: str = "forward",
                   cf0: CameraFrame | None = None, cf1: CameraFrame | None = None,
                   buffers: SampleBuffers | None = None) -> Sample:
    """The ground-truth sample of one camera and frame pair.

    Parameters
    ----------
    source : CaptureSource
        A capture (:class:`asdflow_gt.capture.DirectoryCapture`, an in-memory capture, ...).
    frame0, frame1 : str
        The frame whose pixels the sample describes, and the frame they move to (backward: pass
        the later frame as ``frame0`` and ``direction='backward'``).
    camera : str
        A camera of the capture.
    options : FlowOptions
        Levels, overflow policy, visibility threshold, occlusion tolerances.
    direction : str
        'forward' or 'backward': recorded in the sample and its meta.json.
    cf0, cf1 : CameraFrame, optional
        The camera frames, when already read.
    buffers : SampleBuffers, optional
        Reuse the arrays of the previous sample computed with them (that sample's arrays are
        overwritten); by default all arrays are new.

    Returns
    -------
    Sample
        Channels ``full.*``, ``M0.*`` and ``M{n}.*`` of every level present, each (H, W): flow
        float32 pixels, depth (``*.depth`` at t, ``*.depth1`` of the moved point at frame1)
        float32 metres, masks and ids uint32; ``meta`` the meta.json dict; ``rgb`` frame t
        (forward samples, when the capture has RGB).
    """
    buffers = buffers or SampleBuffers()
    cf0 = cf0 or source.camera_frame(frame0, camera)
    cf1 = cf1 or source.camera_frame(frame1, camera)
    poses0, poses1 = source.poses(frame0), source.poses(frame1)
    if camera not in poses1.world_from_camera:
        raise InputError(f"no world_from_camera for camera {camera!r} at frame {frame1}")
    wc1 = poses1.world_from_camera[camera]
    K1 = cf1.intrinsics.K
    channels, background = background_layer(cf0, poses0, wc1, K1, buffers)
    objects = object_flows(cf0, poses0, poses1, wc1, K1, pair_motion(source, frame0, frame1),
                           f"sequence {source.info.sequence}, camera {camera}, frame {frame0} -> {frame1}")
    channels.update(full_layer(cf0, background, objects, max_depth_2x2(cf1.depth, buffers), poses0, poses1,
                                wc1, K1, options, buffers))
    participants = [o for o in objects if int(o.visible.sum()) >= max(options.min_visible_pixels, 0)]
    try:
        stratification = stratify([Footprint(o.instance_id, o.x0, o.y0, o.depth) for o in participants],
                                  max_level=options.levels - 1, overflow=options.overflow)
    except LevelOverflowError as exc:
        raise LevelOverflowError(f"sequence {source.info.sequence}, camera {camera}, frame {frame0} -> "
                                 f"{frame1} ({direction}): {exc.message}", suggestion=exc.suggestion) from None
    H, W = cf0.intrinsics.shape
    levels_present = sorted(set(stratification.levels.values()))
    for n in levels_present:
        members = [o for o in participants if stratification.levels.get(o.instance_id) == n]
        channels.update({f"M{n}.{f}": a for f, a in level_layer(members, H, W, n, buffers).items()})
    meta = sample_meta(SampleParts(source=source, cf0=cf0, cf1=cf1, frame0=frame0, frame1=frame1,
                                   camera=camera, poses0=poses0, poses1=poses1, objects=objects,
                                   participants=participants, stratification=stratification,
                                   levels_present=levels_present, options=options, direction=direction))
    return Sample(sequence=source.info.sequence, camera=camera, frame=frame0, channels=channels,
                  meta=meta, direction=direction, rgb=cf0.rgb if direction == "forward" else None)


__all__ = ["FlowOptions", "SampleBuffers", "compute_sample", "config_hash", "folded_transform", "pair_motion", "rigid_flow"]
