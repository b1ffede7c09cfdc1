"""``FlowPairs``: a map-style training data set over the samples of one direction, with frames t
and t+1 beside each sample (what torchvision's optical-flow data sets give).

``FlowPairs(DATA, direction="forward")[i]`` is a dict of numpy arrays (no torch needed). Torch's
``DataLoader`` with worker processes takes it: with ``collate_fn=collate_pairs`` (also
``FlowPairs.collate``) at any batch size of same-sized samples, with torch's default collate at
batch size 1 or, with ``levels="fixed"``, more:

* ``key``: the sample's key ``{sequence}/{camera}/{frame}``; ``direction``;
* ``img1``, ``img2``: (H, W, 3) uint8 RGB of the sample's frame and of the frame its pixels move to
  (forward: t and t+1; backward: t+1 and t);
* ``flow``: (H, W, 2) float32 standard flow in pixels; ``valid``, ``noc``: (H, W) bool;
  ``depth``, ``depth1``: (H, W) float32 metres, the visible surface's z at t (camera t) and the z
  of its moved point (camera t+1), 0 = no surface / not valid;
* ``layers`` (``levels="list"``, the default): one dict per present level, M0 first, with
  ``level`` (int), ``flow`` (H, W, 2) float32, ``mask``, ``valid``, ``visible`` (H, W) bool,
  ``instance``, ``class`` (H, W) int64 (M0 has no visible/instance/class: visible = mask, ids 0)
  and ``depth``, ``depth1`` (H, W) float32 metres, the level's own surface;
* ``levels="fixed"`` instead gives the paper's fixed-layer layout: ``layer_flow`` (8, H, W, 2)
  float32, ``layer_mask``, ``layer_valid``, ``layer_visible`` (8, H, W) bool, ``layer_instance``,
  ``layer_class`` (8, H, W) int64, ``layer_depth``, ``layer_depth1`` (8, H, W) float32, absent
  levels all zero.

The depth keys are there when the data has them: samples written before the format carried depth
have none (every other key is as before), so a batch must not mix the two.

Frame t+1's image is the next key's ``rgb.png`` or, at a sequence end, this key's ``rgb1.png``;
``images=False`` leaves img1/img2 out (for data without RGB). A sample whose frames are missing
is an :class:`~asdflow_gt.errors.InputError` naming the key.

``collate_pairs(items)`` batches items as torch's default collate does (arrays stacked into tensors
with a batch dimension first, ``key`` and ``direction`` lists), except ``layers``: their number
differs from sample to sample, so the batch's ``layers`` is one list per item, each as the item
had it with its arrays as tensors. Samples of different sizes in one batch are an
:class:`~asdflow_gt.errors.InputError` naming two of them.
"""
from __future__ import annotations


import bisect

import numpy as np

from ..errors import InputError
from ..io.files import read_png
from ..sample import Sample, member_extensions, member_path
from ..schema import DEPTH_FIELDS, NUM_LEVELS, check_direction
from .reader import DataSet

LEVEL_MODES = ("list", "fixed")


class FlowPairs:
    """Every sample of one direction of ``data`` (any layout), in key order; see the module doc."""

    def __init__(self, data, direction: str = "forward", *, levels: str = "list", images: bool = True):
        self.direction = check_direction(direction)
        if levels not in LEVEL_MODES:
            raise ValueError(f"levels must be one of {', '.join(LEVEL_MODES)}, got {levels!r}")
        self.levels, self.images = levels, images
        self.data = DataSet(data)
        flow_ext, meta_ext = member_extensions(self.direction)
        self.keys = []
        for k in self.data.keys:
            has = self.data.extensions(k)
            if (flow_ext in has) != (meta_ext in has):      # half a sample: an error, as iter_samples
                missing = flow_ext if meta_ext in has else meta_ext
                where = member_path(self.data.data, k, missing) if self.data.layout.kind == "samples" \
                    else f"{self.data.data}:{k}.{missing}"
                raise InputError("member is missing", where)
            if flow_ext in has:
                self.keys.append(k)
        if not self.keys:
            other = "backward" if self.direction == "forward" else "forward"
            have = sum(member_extensions(other)[0] in self.data.extensions(k) for k in self.data.keys)
            hint = f"; it holds {have} {other} sample(s)" if have else ""
            raise InputError(f"no {self.direction} samples{hint}", self.data.data)
        self._frames = {}
        for k in self.data.keys:
            seq, cam, frame = k.split("/")
            self._frames.setdefault((seq, cam), []).append(frame)

    @staticmethod
    def collate(items: list[dict]) -> dict:
        """:func:`collate_pairs`: a ``collate_fn`` for torch's ``DataLoader`` at any batch size."""
        return collate_pairs(items)

    def __len__(self) -> int:
        return len(self.keys)

    def __getitem__(self, i: int) -> dict:
        if not -len(self.keys) <= i < len(self.keys):
            raise IndexError(f"index {i} out of range for {len(self.keys)} {self.direction} samples")
        key = self.keys[i]
        sample = self.data.get(key, self.direction)[0]
        item = {"key": key, "direction": self.direction, "flow": sample.flow("full"),
                "valid": sample.channels["full.valid"] > 0, "noc": sample.channels["full.noc"] > 0}
        if sample.has_depth:
            item.update({f: sample.channels[f"full.{f}"] for f in DEPTH_FIELDS})
        if self.images:
            item["img1"] = self._image(sample.sequence, sample.camera, sample.frame, key)
            item["img2"] = self._image(sample.sequence, sample.camera, sample.meta["frame_target"], key)
        item.update(_fixed_layers(sample) if self.levels == "fixed" else {"layers": _layer_list(sample)})
        return item

    def _image(self, sequence: str, camera: str, frame: str, key: str) -> np.ndarray:
        """RGB of ``frame``: its key's rgb.png, else the rgb1.png of the key before it."""
        own = f"{sequence}/{camera}/{frame}"
        if "rgb.png" in self.data.extensions(own):
            return read_png(*self._member(own, "rgb.png"))
        frames = self._frames.get((sequence, camera), [])
        i = bisect.bisect_left(frames, frame)              # frames are sorted (the keys are)
        if i > 0:
            prev = f"{sequence}/{camera}/{frames[i - 1]}"
            if "rgb1.png" in self.data.extensions(prev):
                return read_png(*self._member(prev, "rgb1.png"))
        raise InputError(f"{key}: no RGB image of frame {frame} (rgb.png of {own}, or rgb1.png of the key "
                         f"before it); images=False reads the flow alone", self.data.data)

    def _member(self, key: str, ext: str) -> tuple[bytes, str]:
        where, data = self.data.member(key, ext)
        return data, f"{where}:{key}.{ext}"


def collate_pairs(items: list[dict]) -> dict:
    """A batch of :class:`FlowPairs` items for torch's ``DataLoader`` (``collate_fn=collate_pairs``):
    torch's default collate of every field but ``layers``, which stays one list per item (its arrays
    as tensors); needs torch. Items of different image sizes are an InputError naming two keys."""
    from ..extras import require
    require("torch")
    from torch.utils.data import default_collate, default_convert
    if not items:
        raise ValueError("collate_pairs needs at least one item")
    first = items[0]
    for item in items[1:]:
        if item["flow"].shape != first["flow"].shape:
            h0, w0 = first["flow"].shape[:2]
            h1, w1 = item["flow"].shape[:2]
            raise InputError(f"samples of different sizes in one batch: {first['key']} is {w0}x{h0}, "
                             f"{item['key']} is {w1}x{h1}; use batch_size=1 or data of one size")
    batch = default_collate([{k: v for k, v in item.items() if k != "layers"} for item in items])
    if "layers" in first:
        batch["layers"] = [default_convert(item["layers"]) for item in items]
    return batch


def _layer_list(sample: Sample) -> list[dict]:
    out = []
    for n in sample.levels:
        lay = sample.layer(f"M{n}")
        mask = lay["mask"] > 0
        zeros = np.zeros(mask.shape, np.int64)
        rec = {"level": n, "flow": sample.flow(f"M{n}"), "mask": mask, "valid": lay["valid"] > 0,
               "visible": lay["visible"] > 0 if "visible" in lay else mask,
               "instance": lay["instance"].astype(np.int64) if "instance" in lay else zeros,
               "class": lay["class"].astype(np.int64) if "class" in lay else zeros}
        if sample.has_depth:
            rec.update({f: lay[f] for f in DEPTH_FIELDS})
        out.append(rec)
    return out


def _fixed_layers(sample: Sample) -> dict:
    H, W = sample.shape
    out = {"layer_flow": np.zeros((NUM_LEVELS, H, W, 2), np.float32)}
    for f in ("mask", "valid", "visible"):
        out[f"layer_{f}"] = np.zeros((NUM_LEVELS, H, W), bool)
    for f in ("instance", "class"):
        out[f"layer_{f}"] = np.zeros((NUM_LEVELS, H, W), np.int64)
    fields = ("mask", "valid", "visible", "instance", "class")
    if sample.has_depth:
        fields += DEPTH_FIELDS
        for f in DEPTH_FIELDS:
            out[f"layer_{f}"] = np.zeros((NUM_LEVELS, H, W), np.float32)
    for lay in _layer_list(sample):
        n = lay["level"]
        out["layer_flow"][n] = lay["flow"]
        for f in fields:
            out[f"layer_{f}"][n] = lay[f]
    return out


__all__ = ["FlowPairs", "LEVEL_MODES", "collate_pairs"]
