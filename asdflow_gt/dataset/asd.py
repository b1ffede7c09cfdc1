"""The AmodalSynthDrive layout read by the paper authors' loader (``core/datasets.py``, ``AmSynthDrive``
in robot-learning-freiburg/amodal-optical-flow, with ``core/utils/frame_utils.py``).

Per forward sample (camera c, sequence s, 4-digit frame f; frame t+1 = f + 1)::

    full/images/c/s/c_full_f_rgb.jpg                              frame t (and f+1 for frame t+1), JPEG
    full/flow/c/s/c_full_f_flow.png                               standard flow, B = full.valid
    empty/flow/c/s/c_empty_f_flow.png                             background M0, B = M0.valid
    full/amodal_optical_flow/c/s/f/c_full_f_amflow.json           {"flow": {"1": {"file_name": ...}, ...}}
    full/amodal_optical_flow/c/s/f/c_full_f_amflow_{n}.png        level n = 1..7, B = M{n}.mask (amodal mask)
    full/semantic_seg/c/s/c_full_f_seg.png                        uint8 Cityscapes ids of the visible surface
    empty/semantic_seg/c/s/c_empty_f_seg.png                      uint8 ids of the empty scene
    full/amodal_semantic_seg_for_flow/c/s/f/c_full_f_amsemseg.json   {"seg": {"1": {"file_name": ...}}}
    full/amodal_semantic_seg_for_flow/c/s/f/c_full_f_amsemseg_{n}.png uint8 ids of level n, 0 off the mask
    amsynthdrive.json                                             split file {"train": [...], "val": [...], "test": [...]}

Flow PNG encoding (the loader's ``readFlowKITTI``): 16-bit RGB, R = u, G = v,
``flow = raw / 65535 * (695 - (-1687)) + (-1687)`` (step 0.03635 px). The loader then treats a
pixel as valid where |u| < 1000 and |v| < 1000, so invalid pixels (and pixels outside a level's
mask) are written raw 0 = -1687 px. Valid values outside -1687 .. 695 px are clamped and counted;
valid values in -1687 .. -1000 encode exactly but the loader will call them invalid: counted too.

Semantic ids: the Cityscapes-style table of the authors' ``core/utils/labels.py`` (0..36). Object
classes map by ``class_name`` (``CLASS_IDS``); background surfaces have no class in a sample and
get 0 (unlabeled), pixels with no surface (no background depth, no object) 23 (sky). Unknown class
names become 0 and are counted.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError, Suggestion
from ..sample import Sample
from ..io import read_png, write_image, write_json, write_png

MIN_FLOW = -1687.0
MAX_FLOW = 695.0
LOADER_LIMIT = 1000.0
SKY, UNLABELED = 23, 0
CLASS_IDS = {"person": 24, "pedestrian": 24, "walker": 24, "rider": 25, "car": 26, "truck": 27, "bus": 28,
             "caravan": 29, "trailer": 30, "train": 31, "motorcycle": 32, "motorbike": 32, "motor": 32,
             "bicycle": 33, "bike": 33}
SPLITS = ("train", "val", "test")
PATHS = {
    "img": "full/images/{camera}/{sequence}/{camera}_full_{frame}_rgb.jpg",
    "flow_full": "full/flow/{camera}/{sequence}/{camera}_full_{frame}_flow.png",
    "flow_empty": "empty/flow/{camera}/{sequence}/{camera}_empty_{frame}_flow.png",
    "amflow": "full/amodal_optical_flow/{camera}/{sequence}/{frame}/{camera}_full_{frame}_amflow.json",
    "sseg_full": "full/semantic_seg/{camera}/{sequence}/{camera}_full_{frame}_seg.png",
    "sseg_empty": "empty/semantic_seg/{camera}/{sequence}/{camera}_empty_{frame}_seg.png",
    "amsseg": "full/amodal_semantic_seg_for_flow/{camera}/{sequence}/{frame}/{camera}_full_{frame}_amsemseg.json",
}
SPLIT_FILE = "amsynthdrive.json"


def encode(flow: np.ndarray, valid: np.ndarray, b: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """(H, W, 3) uint16 RGB of (H, W, 2) float flow px; ``b`` (default ``valid``) goes to the B channel.

    Returns the image and counts ``{"clamped": valid pixels beyond -1687 .. 695 px,
    "loader_invalid": valid pixels with |u| or |v| >= 1000 after encoding}``."""
    valid = np.asarray(valid).astype(bool)
    f = np.asarray(flow, np.float64)
    clamped = int(np.count_nonzero(valid & ((f < MIN_FLOW) | (f > MAX_FLOW)).any(axis=-1)))
    raw = np.clip(np.round((f - MIN_FLOW) / (MAX_FLOW - MIN_FLOW) * 65535.0), 0, 65535).astype(np.uint16)
    raw[~valid] = 0
    out = np.zeros(f.shape[:2] + (3,), np.uint16)
    out[..., :2] = raw
    out[..., 2] = (valid if b is None else np.asarray(b).astype(bool))
    back, _ = decode(out)
    limit = (np.abs(back) >= LOADER_LIMIT).any(axis=-1)
    return out, {"clamped": clamped, "loader_invalid": int(np.count_nonzero(valid & limit))}


def decode(rgb16: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(flow (H, W, 2) float32 px, B channel (H, W) float32) exactly as the loader computes them."""
    f = rgb16.astype(np.float32)
    flow = (f[..., :2] / np.iinfo(np.uint16).max) * (MAX_FLOW - MIN_FLOW) + MIN_FLOW
    return flow, f[..., 2]


def loader_valid(flow: np.ndarray) -> np.ndarray:
    """The loader's validity of a decoded flow: |u| < 1000 and |v| < 1000."""
    return (np.abs(flow[..., 0]) < LOADER_LIMIT) & (np.abs(flow[..., 1]) < LOADER_LIMIT)


def read_flow_png(path) -> tuple[np.ndarray, np.ndarray]:
    """Read one of the layout's flow PNGs: (flow (H, W, 2) float32 px, B channel (H, W) float32)."""
    img = read_png(path, flags="unchanged")        # header checked before decoding; one line if bad
    if img.dtype != np.uint16 or img.ndim != 3 or img.shape[2] != 3:
        raise InputError("not a 16-bit flow PNG", path)
    return decode(img[..., ::-1])


def asd_frame(sample: Sample) -> str:
    """The 4-digit frame name of a forward sample; its target must be the next integer."""
    f, t = str(sample.frame), str(sample.meta.get("frame_target", ""))
    if not (f.isdigit() and t.isdigit() and int(t) == int(f) + 1):
        raise InputError(f"{sample.key}: the AmodalSynthDrive layout needs integer frames with t+1 = t + 1, "
                         f"got {f!r} -> {t!r}")
    return str(int(f)).zfill(4)


class AsdExporter:
    """Write forward samples in the AmodalSynthDrive layout under ``out``; collects counts.

    ``missing_rgb``: 'error' (default: the loader needs both frames as JPEG) or 'grey' (write
    mid-grey placeholders, counted in the report)."""

    def __init__(self, out, *, split: str = "train", missing_rgb: str = "error", jpeg_quality: int = 95):
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        if missing_rgb not in ("error", "grey"):
            raise ValueError(f"missing_rgb must be 'error' or 'grey', got {missing_rgb!r}")
        self.out, self.split, self.missing_rgb, self.quality = Path(out), split, missing_rgb, jpeg_quality
        self.counts = {"samples": 0, "layers": 0, "images": 0, "placeholder_images": 0, "unmapped_class_pixels": 0}
        for layer in ("full", "M0", "amodal"):
            self.counts[f"{layer}_clamped"] = 0
            self.counts[f"{layer}_loader_invalid"] = 0
        self.unmapped: set = set()
        self.sequences: set = set()
        self.needed_images: dict[Path, tuple] = {}    # t+1 image path -> (shape, sample key)

    def _path(self, what: str, sample: Sample, frame: str) -> Path:
        return self.out / PATHS[what].format(camera=sample.camera, sequence=sample.sequence, frame=frame)

    def _flow(self, path, flow, valid, b, layer):
        img, c = encode(flow, valid, b)
        self.counts[f"{layer}_clamped"] += c["clamped"]
        self.counts[f"{layer}_loader_invalid"] += c["loader_invalid"]
        write_png(path, img)

    def _class_ids(self, sample: Sample) -> dict[int, int]:
        ids = {}
        for o in sample.meta.get("objects", []):
            name = str(o.get("class_name", "")).lower()
            if name not in CLASS_IDS:
                self.unmapped.add(name or f"class_id {o.get('class_id')}")
            ids[int(o["instance_id"])] = CLASS_IDS.get(name, UNLABELED)
        return ids

    def _semantic(self, inst: np.ndarray, ids: dict, base: np.ndarray) -> np.ndarray:
        out = base.copy()
        objs = inst > 0
        if objs.any():
            u, inv = np.unique(inst[objs], return_inverse=True)
            lut = np.array([ids.get(int(i), -1) for i in u])
            vals = lut[inv]
            self.counts["unmapped_class_pixels"] += int(np.count_nonzero(vals <= 0))
            out[objs] = np.maximum(vals, 0).astype(np.uint8)
        return out

    def _image(self, path: Path, rgb: np.ndarray | None, shape, key: str) -> None:
        if rgb is None:
            if self.missing_rgb == "error":
                raise InputError(f"{key}: no RGB frame; the AmodalSynthDrive layout needs both frames as JPEG",
                                 suggestion=Suggestion("missing_rgb", "grey", "writes mid-grey placeholders"))
            rgb = np.full(shape + (3,), 128, np.uint8)
            self.counts["placeholder_images"] += 1
        else:
            self.counts["images"] += 1
        write_image(path, np.ascontiguousarray(rgb[..., ::-1]), (cv2.IMWRITE_JPEG_QUALITY, self.quality))

    def add(self, sample: Sample) -> None:
        if sample.direction != "forward":
            return
        f = asd_frame(sample)
        f1 = str(int(f) + 1).zfill(4)
        ch = sample.channels
        H, W = sample.shape
        self.sequences.add(sample.sequence)
        img0 = self._path("img", sample, f)
        self.needed_images.pop(img0, None)
        self._image(img0, sample.rgb, (H, W), sample.key)
        img1 = self._path("img", sample, f1)
        if sample.rgb1 is not None:
            self._image(img1, sample.rgb1, (H, W), sample.key)
            self.needed_images.pop(img1, None)
        elif not img1.exists():
            self.needed_images[img1] = ((H, W), sample.key)
        self._flow(self._path("flow_full", sample, f), sample.flow("full"), ch["full.valid"] > 0, None, "full")
        self._flow(self._path("flow_empty", sample, f), sample.flow("M0"), ch["M0.valid"] > 0, None, "M0")
        ids = self._class_ids(sample)
        surface = (ch["M0.mask"] > 0) | (ch["full.instance"] > 0)
        base = np.where(surface, UNLABELED, SKY).astype(np.uint8)
        write_png(self._path("sseg_full", sample, f), self._semantic(ch["full.instance"], ids, base))
        write_png(self._path("sseg_empty", sample, f),
                  np.where(ch["M0.mask"] > 0, UNLABELED, SKY).astype(np.uint8))
        amflow, amseg = {}, {}
        am_json = self._path("amflow", sample, f)
        seg_json = self._path("amsseg", sample, f)
        for n in sample.levels[1:]:
            lay = sample.layer(f"M{n}")
            name = f"{sample.camera}_full_{f}_amflow_{n}.png"
            self._flow(am_json.parent / name, sample.flow(f"M{n}"), lay["valid"] > 0, lay["mask"] > 0, "amodal")
            amflow[str(n)] = {"file_name": name, "level": n}
            sname = f"{sample.camera}_full_{f}_amsemseg_{n}.png"
            write_png(seg_json.parent / sname,
                      self._semantic(lay["instance"], ids, np.zeros(lay["mask"].shape, np.uint8)))
            amseg[str(n)] = {"file_name": sname, "level": n}
            self.counts["layers"] += 1
        write_json(am_json, {"flow": amflow, "key": sample.key})
        write_json(seg_json, {"seg": amseg, "key": sample.key})
        self.counts["samples"] += 1

    def close(self) -> dict:
        """Write frame t+1 images still missing (placeholders or error) and the split file; returns counts."""
        for path, (shape, key) in sorted(self.needed_images.items()):
            if not path.exists():
                self._image(path, None, shape, f"{key} (frame t+1)")
        self.needed_images.clear()
        split = {s: (sorted(self.sequences) if s == self.split else []) for s in SPLITS}
        write_json(self.out / SPLIT_FILE, split)
        counts = dict(self.counts)
        counts["unmapped_classes"] = sorted(self.unmapped)
        return counts


__all__ = ["CLASS_IDS", "LOADER_LIMIT", "MAX_FLOW", "MIN_FLOW", "PATHS", "SPLITS", "SPLIT_FILE",
           "AsdExporter", "asd_frame", "decode", "encode", "loader_valid", "read_flow_png"]
