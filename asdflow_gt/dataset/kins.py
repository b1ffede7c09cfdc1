"""The ``kins`` export: amodal instance segmentation annotations in COCO's instance format, with
the keys of KINS and of aistron, from the samples' exact masks and occlusion graph.

Layout (``DIR`` = ``--out``)::

    training/image_2/{n:06d}.png     frame t of forward sample n (n from 0 in key order), 8-bit RGB
    annotations/{split}.json         COCO instance format: images, annotations, categories
    index.json                       {"{n:06d}": "{sequence}/{camera}/{frame}", ...}

A data set is one split, named by its manifest (``config.name`` of a split's data set); a sample
directory, a lone shard or a packed data set without a name is the split ``samples``.

Every annotation is one object of one sample (an object in the levels; objects with no visible
pixel only with ``include_invisible``), and carries, for that object:

* COCO's keys on the amodal mask: ``segmentation`` (compressed RLE as pycocotools encodes it,
  ``counts`` a string; polygons with ``polygons``), ``bbox`` [x, y, w, h], ``area``, ``iscrowd``
  0, ``category_id``, ``image_id``, ``id`` (from 1);
* KINS's keys: ``a_segm``, ``a_bbox``, ``a_area`` (amodal), ``i_segm``, ``i_bbox``, ``i_area``
  (visible), ``oco_id`` (the occlusion cluster: objects joined by the occlusion graph's kept
  edges, numbered from 1 per image; an object without an edge is a cluster of its own) and
  ``ico_id`` (its rank in the cluster: 0 for an object with no edge, else 1 + the longest chain
  of occluders in front of it, the sample's level);
* aistron's keys: ``amodal_segm``, ``amodal_bbox``, ``visible_segm``, ``visible_bbox``,
  ``occluder_segm`` (the union of the visible masks of the objects that occlude this one) and
  ``occluded_segm`` (amodal minus visible);
* ours: ``instance_id``, ``level``, ``sequence``, ``camera``, ``frame``, ``occlusion_rate``
  (1 - visible / amodal pixels), ``occluders`` ([{instance_id, pixels, broken}], the graph's edges
  into this object; ``broken`` marks an edge the cycle rule left out), ``class_name``.

Pixel convention: COCO's, pixel (x, y) covers [x, x+1) x [y, y+1) (its centre at x + 0.5, our
integer pixel centre x); masks are the same pixel arrays, RLE in column order; a bbox is
[x0, y0, width, height] in those coordinates, the amodal box [x0, x1) of meta.json as it is.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..extras import require
from ..io import write_json

#: KINS's categories (ids and names as in its 2020 annotation files)
KINS_CATEGORIES = ({"id": 1, "name": "cyclist"}, {"id": 2, "name": "pedestrian"}, {"id": 3, "name": "rider"},
                   {"id": 4, "name": "car"}, {"id": 5, "name": "tram"}, {"id": 6, "name": "truck"},
                   {"id": 7, "name": "van"}, {"id": 8, "name": "misc"})
#: the project's participant classes -> KINS category id (a class not listed becomes misc, 8)
CLASS_TO_KINS = {"person": 2, "rider": 3, "car": 4, "truck": 6, "bus": 8, "caravan": 7, "trailer": 8,
                 "train": 5, "motorcycle": 1, "bicycle": 1}
MISC = 8
SPLIT = "samples"


def kins_category(class_name: str) -> int:
    """The KINS category id of one of our class names (misc for a name without a counterpart)."""
    return CLASS_TO_KINS.get(class_name, MISC)


def _rle(mask_utils, mask: np.ndarray) -> dict:
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    rle["counts"] = rle["counts"].decode("ascii")
    return rle


def _bbox(mask: np.ndarray) -> list:
    """[x, y, w, h] of a mask's pixels (zeros when it is empty)."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return [0.0, 0.0, 0.0, 0.0]
    return [float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1), float(ys.max() - ys.min() + 1)]


def polygons(mask: np.ndarray) -> list:
    """The outer outlines of a mask's parts as COCO polygons (flat [x, y, ...] in COCO's pixel
    coordinates), traced a quarter pixel inside the pixels' edges (on the mask at twice the
    resolution), so that pycocotools fills exactly the mask's pixels again; holes are not kept
    (pycocotools merges an annotation's polygons)."""
    import cv2
    twice = np.kron(mask.astype(np.uint8), np.ones((2, 2), np.uint8))
    contours, _ = cv2.findContours(twice, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = []
    for c in contours:
        pts = (c.reshape(-1, 2).astype(np.float64) + 0.5) / 2
        if len(pts) < 3:                    # a straight run (one pixel wide at twice the size): its rectangle
            (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
            pts = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        out.append([float(v) for v in pts.reshape(-1)])
    return out


def clusters(ids, edges) -> dict:
    """``{instance id: cluster number}``: the connected parts of the graph ``edges`` (pairs of
    ids) among ``ids``, numbered from 1 in order of their smallest id."""
    parent = {i: i for i in ids}

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i
    for a, b in edges:
        if a in parent and b in parent:
            ra, rb = root(a), root(b)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    roots = sorted({root(i) for i in ids})
    number = {r: k + 1 for k, r in enumerate(roots)}
    return {i: number[root(i)] for i in ids}


class KinsExporter:
    """Collects the annotations of forward samples (:meth:`add`) and writes the layout
    (:meth:`close`) under ``out``; images through ``images`` (the exports' RGB writer)."""

    def __init__(self, out: Path, images, *, split: str = SPLIT, use_polygons: bool = False,
                 include_invisible: bool = False):
        self.mask_utils = require("pycocotools.mask")
        self.out, self.images, self.split = Path(out), images, split
        self.use_polygons, self.include_invisible = use_polygons, include_invisible
        self.coco = {"info": {"description": "amodal instance segmentation from asdflow-gt samples",
                              "split": split},
                     "images": [], "annotations": [], "categories": [dict(c) for c in KINS_CATEGORIES]}
        self.index = {}
        self.counts = {"samples": 0, "annotations": 0, "invisible_left_out": 0, "invisible_exported": 0,
                       "dropped_beyond_last_level": 0, "polygon_pixels_changed": 0, "polygon_mask_pixels": 0,
                       "unmapped_classes": []}
        (self.out / "training" / "image_2").mkdir(parents=True, exist_ok=True)

    def _segm(self, mask: np.ndarray):
        if not self.use_polygons:
            return _rle(self.mask_utils, mask)
        poly = polygons(mask)
        if mask.any():
            h, w = mask.shape
            back = self.mask_utils.decode(self.mask_utils.merge(self.mask_utils.frPyObjects(poly, h, w))) \
                if poly else np.zeros_like(mask, np.uint8)
            self.counts["polygon_pixels_changed"] += int(np.count_nonzero(back.astype(bool) != mask))
            self.counts["polygon_mask_pixels"] += int(mask.sum())
        return poly

    def add(self, sample) -> None:
        n = len(self.coco["images"])
        name = f"{n:06d}"
        self.index[name] = sample.key
        H, W = sample.shape
        self.images.write(self.out / "training" / "image_2" / f"{name}.png", sample.rgb, sample.shape, sample.key)
        self.coco["images"].append({"id": n, "file_name": f"{name}.png", "width": W, "height": H,
                                    "key": sample.key, "sequence": sample.sequence, "camera": sample.camera,
                                    "frame": sample.frame})
        meta = sample.meta
        self.counts["dropped_beyond_last_level"] += len(meta.get("dropped_objects", []))
        objects = [o for o in meta["objects"] if o.get("level") is not None and "dropped_level" not in o]
        # occlusion_edges is the whole graph; the cycle rule's broken edges are a part of it
        broken = [(e["occluder"], e["occluded"], e["pixels"]) for e in meta.get("broken_cycle_edges", [])]
        broken_set = set(broken)
        kept = [(e["occluder"], e["occluded"], e["pixels"]) for e in meta.get("occlusion_edges", [])
                if (e["occluder"], e["occluded"], e["pixels"]) not in broken_set]
        ids = [int(o["instance_id"]) for o in objects]
        cluster = clusters(ids, [(a, b) for a, b, _ in kept])
        with_edge = {i for a, b, _ in kept for i in (a, b)}
        visible_ids = sample.channels["full.instance"]
        for o in objects:
            i, level = int(o["instance_id"]), int(o["level"])
            if int(o["visible_pixels"]) == 0:           # meta counts them (verify checks it): no mask to look at
                if not self.include_invisible:
                    self.counts["invisible_left_out"] += 1
                    continue
                self.counts["invisible_exported"] += 1
            amodal = (sample.channels[f"M{level}.mask"] > 0) & (sample.channels[f"M{level}.instance"] == i)
            vis = visible_ids == i
            occluders = sorted([{"instance_id": a, "pixels": p, "broken": False} for a, b, p in kept if b == i] +
                               [{"instance_id": a, "pixels": p, "broken": True} for a, b, p in broken if b == i],
                               key=lambda e: (e["instance_id"], e["broken"]))
            occluder = np.isin(visible_ids, [e["instance_id"] for e in occluders if not e["broken"]])
            a_area, v_area = int(amodal.sum()), int(vis.sum())
            a_segm, v_segm = self._segm(amodal), self._segm(vis)
            a_box, v_box = _bbox(amodal), _bbox(vis)
            category = kins_category(o.get("class_name", ""))
            if o.get("class_name", "") not in CLASS_TO_KINS and o.get("class_name", "") not in self.counts["unmapped_classes"]:
                self.counts["unmapped_classes"].append(o.get("class_name", ""))
            self.counts["annotations"] += 1
            self.coco["annotations"].append({
                "id": self.counts["annotations"], "image_id": n, "category_id": category, "iscrowd": 0,
                "segmentation": a_segm, "bbox": a_box, "area": a_area,
                "a_segm": a_segm, "a_bbox": a_box, "a_area": a_area,
                "i_segm": v_segm, "i_bbox": v_box, "i_area": v_area,
                "oco_id": cluster[i], "ico_id": level if i in with_edge else 0,
                "amodal_segm": a_segm, "amodal_bbox": a_box, "visible_segm": v_segm, "visible_bbox": v_box,
                "occluder_segm": self._segm(occluder), "occluded_segm": self._segm(amodal & ~vis),
                "instance_id": i, "level": level, "class_name": o.get("class_name", ""),
                "sequence": sample.sequence, "camera": sample.camera, "frame": sample.frame,
                "occlusion_rate": round(1.0 - v_area / a_area, 6) if a_area else 0.0,
                "occluders": occluders})
        self.counts["samples"] += 1

    def close(self) -> dict:
        """Write the annotations and index.json; returns the counts."""
        write_json(self.out / "annotations" / f"{self.split}.json", self.coco)
        write_json(self.out / "index.json", self.index)
        self.counts["unmapped_classes"] = sorted(self.counts["unmapped_classes"])
        self.counts["images"] = len(self.coco["images"])
        return self.counts


__all__ = ["CLASS_TO_KINS", "KINS_CATEGORIES", "KinsExporter", "MISC", "SPLIT", "clusters", "kins_category", "polygons"]
