"""Detections per frame: ground-truth masks, optionally degraded to stand in for a segmentation network.

A :class:`Detection` is one object of one frame with its visible (modal) mask and its amodal mask
(visible is a subset of amodal). :func:`gt_detections` reads them from a sample:

* visible mask: ``full.instance == id``;
* amodal mask: ``M{n}.mask & (M{n}.instance == id)`` in the object's level n (from meta.json);
  an object visible but without a level (excluded or dropped by the stratification) gets its
  visible mask as amodal mask. Objects with a level but no visible pixel (samples made with
  ``FlowOptions(min_visible_pixels=0)``) have an empty visible mask.

:func:`degrade` is seeded per frame: the generator is ``default_rng([seed, crc32(sample key)])``,
so a frame's degradation does not depend on which other frames are processed. Per detection, in
instance-id order, it draws (always both, so the stream of draws is fixed): dropped with
probability ``p_drop``; a radius r uniform in -max_radius .. max_radius applied to both masks
(r > 0: dilation by r pixels, r < 0: erosion by |r|, 3 x 3 square steps; both keep
visible within amodal). Then Poisson(``spurious_rate``) spurious detections: axis-aligned filled
ellipses (half-axes uniform in ``spurious_size`` x min(H, W), at least 1 px) centred uniformly in
the image, visible = amodal = the ellipse, class drawn from the classes of the frame's objects.
A detection whose amodal mask erodes away is lost.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..errors import InputError
from ..sample import Sample
from .propagate import SQUARE, BoxMask, box_mask

__all__ = ["DegradeOptions", "Detection", "degrade", "gt_detections", "morph", "object_classes"]


@dataclass(frozen=True)
class Detection:
    """One object in one frame: ``instance_id`` (the ground-truth id it comes from, 0 = spurious),
    ``class_id``, ``visible`` and ``amodal`` :class:`BoxMask` of the frame's image."""
    instance_id: int
    class_id: int
    visible: BoxMask
    amodal: BoxMask


@dataclass(frozen=True)
class DegradeOptions:
    """How :func:`degrade` spoils ground-truth detections (see the module docstring)."""
    p_drop: float = 0.1
    spurious_rate: float = 0.25
    max_radius: int = 1
    spurious_size: tuple = (0.03, 0.12)

    def __post_init__(self):
        if not 0.0 <= self.p_drop <= 1.0:
            raise ValueError(f"p_drop must be in [0, 1], got {self.p_drop}")
        if self.spurious_rate < 0:
            raise ValueError(f"spurious_rate must be >= 0, got {self.spurious_rate}")
        if self.max_radius < 0:
            raise ValueError(f"max_radius must be >= 0, got {self.max_radius}")
        lo, hi = self.spurious_size
        if not 0 < lo <= hi <= 0.5:
            raise ValueError(f"spurious_size must satisfy 0 < lo <= hi <= 0.5, got {self.spurious_size}")


def object_classes(sample: Sample) -> dict[int, int]:
    """instance id -> class id of every object in meta.json."""
    return {int(o["instance_id"]): int(o["class_id"]) for o in sample.meta.get("objects", [])}


def gt_detections(sample: Sample) -> list[Detection]:
    """The ground-truth detections of a sample's frame t, sorted by instance id (per object on the
    bounding box that meta.json records)."""
    inst = sample.channels["full.instance"]
    shape = inst.shape
    ids, counts = np.unique(inst[inst > 0], return_counts=True)
    visible_count = dict(zip(ids.tolist(), counts.tolist()))
    where = f"{sample.key} (meta.json objects)"
    objects = {int(o["instance_id"]): o for o in sample.meta.get("objects", [])}
    missing = sorted(set(visible_count) - set(objects))
    if missing:
        raise InputError(f"instance ids {missing} of full.instance have no entry in meta.json objects", where)
    out = []
    for oid in sorted(objects):
        o = objects[oid]
        level = o.get("level")
        if oid not in visible_count and level is None:
            continue
        x0, y0, x1, y1 = (int(v) for v in o["bbox"])
        win = (slice(y0, y1), slice(x0, x1))
        vis = inst[win] == oid
        visible = box_mask(vis, y0, x0, shape)
        if visible.area != visible_count.get(oid, 0):
            raise InputError(f"object {oid}: visible pixels lie outside its bbox {o['bbox']}", where)
        if level is None:
            amodal = visible
        else:
            name = f"M{int(level)}"
            if f"{name}.mask" not in sample.channels:
                raise InputError(f"object {oid}: level {level} is not in the sample's layers", where)
            am = (sample.channels[f"{name}.mask"][win] != 0) & (sample.channels[f"{name}.instance"][win] == oid)
            amodal = box_mask(am | vis, y0, x0, shape)
        out.append(Detection(oid, int(o["class_id"]), visible, amodal))
    return out


def morph(mask: BoxMask, radius: int) -> BoxMask:
    """Dilate (radius > 0) or erode (radius < 0) by |radius| 3 x 3 square steps on the padded box,
    clipped to the image. Erosion does not eat into an object from the image border (the mask is
    taken to continue beyond the border, as the object does)."""
    if radius == 0 or mask.is_empty:
        return mask
    k = abs(int(radius))
    H, W = mask.shape
    h, w = mask.bits.shape
    padded = np.pad(mask.bits, k + 1, mode="edge")
    if mask.y0 > 0:
        padded[:k + 1] = False
    if mask.y0 + h < H:
        padded[-(k + 1):] = False
    if mask.x0 > 0:
        padded[:, :k + 1] = False
    if mask.x0 + w < W:
        padded[:, -(k + 1):] = False
    op = ndimage.binary_dilation if radius > 0 else ndimage.binary_erosion
    bits = op(padded, SQUARE, iterations=k, border_value=0 if radius > 0 else 1)
    r, c = np.nonzero(bits)
    r, c = r + mask.y0 - (k + 1), c + mask.x0 - (k + 1)
    keep = (r >= 0) & (r < H) & (c >= 0) & (c < W)
    return BoxMask.from_pixels(r[keep], c[keep], mask.shape)


def _ellipse(cy: float, cx: float, ay: float, ax: float, shape) -> BoxMask:
    """Filled axis-aligned ellipse (pixel centres with ((v-cy)/ay)^2 + ((u-cx)/ax)^2 <= 1), clipped."""
    H, W = shape
    y0, y1 = max(int(np.floor(cy - ay)), 0), min(int(np.ceil(cy + ay)) + 1, H)
    x0, x1 = max(int(np.floor(cx - ax)), 0), min(int(np.ceil(cx + ax)) + 1, W)
    if y0 >= y1 or x0 >= x1:
        return BoxMask.empty(shape)
    vv, uu = np.mgrid[y0:y1, x0:x1]
    inside = ((vv - cy) / ay) ** 2 + ((uu - cx) / ax) ** 2 <= 1.0
    r, c = np.nonzero(inside)
    return BoxMask.from_pixels(r + y0, c + x0, shape)


def _frame_rng(seed: int, key: str) -> np.random.Generator:
    """The generator of one frame: independent of the order frames are processed in."""
    return np.random.default_rng([int(seed), zlib.crc32(key.encode())])


def degrade(detections: list[Detection], shape, *, key: str, seed: int,
            options: DegradeOptions = DegradeOptions()) -> list[Detection]:
    """Degraded copy of one frame's detections (see the module docstring); ``key`` names the frame
    (a sample key), ``shape`` is its (H, W)."""
    rng = _frame_rng(seed, key)
    out = []
    R = options.max_radius
    for d in detections:
        drop = rng.random() < options.p_drop
        radius = int(rng.integers(-R, R + 1))
        if drop:
            continue
        amodal = morph(d.amodal, radius)
        if amodal.is_empty:
            continue
        out.append(Detection(d.instance_id, d.class_id, morph(d.visible, radius), amodal))
    classes = sorted({d.class_id for d in detections})
    n = int(rng.poisson(options.spurious_rate))
    H, W = shape
    lo, hi = options.spurious_size
    for _ in range(n):
        cls = classes[int(rng.integers(len(classes)))] if classes else 0
        cy, cx = rng.uniform(0, H - 1), rng.uniform(0, W - 1)
        ay, ax = (max(1.0, s * min(H, W)) for s in rng.uniform(lo, hi, size=2))
        blob = _ellipse(cy, cx, ay, ax, shape)
        if classes and not blob.is_empty:
            out.append(Detection(0, cls, blob, blob))
    return out
