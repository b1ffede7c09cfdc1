"""``meta.json`` of a sample: what it is made of, and the hash of the options that made it."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .. import GENERATOR, __version__
from ..io import short_hash, to_dict
from ..schema import SAMPLE_FORMAT

def config_hash(config: dict) -> str:
    """sha256 (first 16 hex digits) of a config's canonical JSON."""
    return short_hash(config)


@dataclass(frozen=True)
class SampleParts:
    """What a sample's meta.json is made of (the inputs and intermediate results of
    :func:`asdflow_gt.flow.compute_sample`)."""
    source: object                 # CaptureSource
    cf0: object                    # CameraFrame at frame0 (the sample's pixels)
    cf1: object                    # CameraFrame at frame1 (the target)
    frame0: str
    frame1: str
    camera: str
    poses0: object                 # FramePoses
    poses1: object
    objects: list                  # every object in view at frame0 (flow.layers.ObjectFlow)
    participants: list             # those with enough visible pixels to be stratified
    stratification: object         # stratify.Stratification
    levels_present: list           # object levels with at least one object
    options: object                # FlowOptions
    direction: str


def sample_meta(parts: SampleParts) -> dict:
    """The meta.json dict of a sample (see the sample format)."""
    p = parts
    source, cf0, cf1, camera, options = p.source, p.cf0, p.cf1, p.camera, p.options
    info = source.info
    taken = {o.instance_id for o in p.participants}
    dropped = dict(p.stratification.dropped)
    obj_meta = []
    for o in p.objects:
        ys, xs = np.flatnonzero(o.mask.any(axis=1)), np.flatnonzero(o.mask.any(axis=0))
        amodal = int(o.mask.sum())
        visible = int(o.visible.sum())
        entry = {"instance_id": o.instance_id, "class_id": o.class_id,
                 "class_name": info.classes.get(o.class_id, ""),
                 "level": p.stratification.levels.get(o.instance_id),
                 "amodal_pixels": amodal, "visible_pixels": visible, "occluded_pixels": amodal - visible,
                 "valid_pixels": int(o.flow.ok[o.mask].sum()), "has_pose_t1": o.has_pose_t1,
                 "bbox": [int(o.x0 + xs.min()), int(o.y0 + ys.min()), int(o.x0 + xs.max()) + 1,
                          int(o.y0 + ys.max()) + 1]}
        if o.per_pixel:
            entry["motion"] = "per-pixel"        # rigid objects' entries are as before (no key)
        if o.instance_id not in taken:
            entry["excluded"] = f"fewer than min_visible_pixels={options.min_visible_pixels} visible pixels"
        elif o.instance_id in dropped:
            entry["dropped_level"] = dropped[o.instance_id]
        obj_meta.append(entry)
    opts = asdict(options)
    gen_cfg = {"flow_options": opts, "capture": info.extra.get("config_hash"), "direction": p.direction}
    K0 = cf0.intrinsics
    return {
        "format": SAMPLE_FORMAT,
        "sequence": info.sequence, "camera": camera, "frame": p.frame0, "frame_target": p.frame1,
        "direction": p.direction,
        "image_size": [K0.width, K0.height],
        "intrinsics": {"K": K0.K.tolist(), "K_target": cf1.intrinsics.K.tolist()},
        "world_from_camera": {"t": p.poses0.world_from_camera[camera].tolist(),
                              "t_target": p.poses1.world_from_camera[camera].tolist()},
        "levels": [0] + p.levels_present,
        "objects": obj_meta,
        "occlusion_edges": [to_dict(e) for e in p.stratification.edges],
        "broken_cycle_edges": [to_dict(e) for e in p.stratification.broken],
        "dropped_objects": [{"instance_id": i, "level": lv} for i, lv in p.stratification.dropped],
        "noc_tolerance": {"relative": options.noc_rel_tol, "absolute_m": options.noc_abs_tol},
        "generator": {"name": GENERATOR, "version": __version__, "seed": info.extra.get("seed"),
                      "config_hash": config_hash(gen_cfg), "options": opts},
    }


__all__ = ["SampleParts", "config_hash", "sample_meta"]
