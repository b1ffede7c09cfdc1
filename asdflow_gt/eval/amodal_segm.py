"""Amodal instance segmentation: COCO results scored against a ``kins`` export with pycocotools.

The ground truth is ``DIR/annotations/{split}.json`` of ``export --format kins``; the prediction a
COCO results file, a list of detections::

    {"image_id": 0, "category_id": 4, "score": 0.9,
     "amodal_segm": RLE | polygons,      # or "segmentation": the amodal mask
     "visible_segm": RLE | polygons}

(RLE: ``{"size": [height, width], "counts": str}`` as pycocotools encodes it, or uncompressed
with a list of counts; polygons: ``[[x, y, x, y, ...], ...]`` in pixel coordinates of the image.)

:func:`evaluate_amodal_segm` runs pycocotools' ``COCOeval`` (``iouType='segm'``) twice:

* **amodal**: every ground-truth object's ``amodal_segm`` against the detections' amodal masks;
* **visible**: the ground-truth objects that have a visible pixel (an object exported with
  ``--include-invisible`` and an empty ``visible_segm`` is left out) against the detections'
  ``visible_segm`` (a detection with an empty visible mask is left out too: it claims no visible
  object).

Both report AP (IoU 0.50:0.95), AP50, AP75 and AP by occlusion rate (1 - visible / amodal
pixels): ``none`` (0), ``partial`` (0 < rate <= 0.5), ``heavy`` (rate > 0.5). The ranges are
COCOeval's area ranges: every ground-truth object's and every detection's ``area`` is set to its
occlusion rate (a ground-truth object's from ``i_area`` / ``a_area``, a detection's from the
areas of its own two masks), so that ground truth outside a range is ignored there and so are
detections that match nothing and fall outside it, as COCOeval does for object sizes.
``maxDets`` is one number, at least 100 and at least the largest image's count of
ground-truth objects; the figures are read from ``eval['precision']`` for that number and each
range (the mean of the entries > -1, as ``summarize`` does); a figure with no ground truth to
score is ``None``.
"""
from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np

from ..errors import InputError, Suggestion, require_dir
from ..extras import require
from ..io import read_json, write_json

#: the occlusion ranges, as COCOeval's area ranges (labels, [low, high] of the occlusion rate)
OCCLUSION_LABELS = ("all", "none", "partial", "heavy")
#: a step below the smallest gap between two occlusion rates of images below 5e8 pixels
TINY = 1e-9
OCCLUSION_RANGES = ((0.0, 1.0), (0.0, 0.0), (TINY, 0.5), (0.5 + TINY, 1.0))
#: COCOeval's smallest maxDets here
MAX_DETS = 100
#: the figures of each evaluation, in the report's order
FIGURES = ("AP", "AP50", "AP75", "AP_none", "AP_partial", "AP_heavy")


def find_split(gt_dir, split: str | None = None) -> tuple[str, Path]:
    """(split name, annotation file) of a kins export: ``annotations/{split}.json``; without
    ``split``, the one file there is (several: an error listing them)."""
    folder = require_dir(Path(gt_dir) / "annotations", "kins annotations")
    names = sorted(p.stem for p in folder.glob("*.json") if p.is_file())
    if split is not None:
        if split not in names:
            raise InputError(f"has no split {split!r} (splits: {', '.join(names) or 'none'})", folder)
        return split, folder / f"{split}.json"
    if not names:
        raise InputError("no annotations/{split}.json here: not a kins export", folder)
    if len(names) > 1:
        raise InputError(f"holds several splits ({', '.join(names)})", folder,
                         suggestion=Suggestion("split", names[0], "picks one"))
    return names[0], folder / f"{names[0]}.json"


def _counts_sum(counts: str) -> int | None:
    """The sum of a compressed RLE string's counts (pycocotools' ``rleFrString``), or None when it
    is not one: a character outside '0'..'o', a number cut short, a negative count."""
    total, prev = 0, []
    x = k = 0
    more = False
    for ch in counts:
        c = ord(ch) - 48
        if not 0 <= c < 64:
            return None
        x |= (c & 0x1F) << (5 * k)
        more = bool(c & 0x20)
        k += 1
        if more:
            continue
        if c & 0x10:
            x |= -1 << (5 * k)
        if len(prev) > 2:
            x += prev[-2]
        if x < 0:
            return None
        prev.append(x)
        total += x
        x = k = 0
    return None if more else total


def mask_rle(segm, height: int, width: int, mask_utils):
    """The compressed RLE of one mask (RLE, uncompressed RLE or polygons) of an image of
    ``height`` x ``width``; :class:`ValueError` saying what is wrong with it. pycocotools' C code
    trusts its input (counts that overrun the image write past its buffer; a polygon of 4 numbers
    is read as a box), so everything is checked here first."""
    if isinstance(segm, dict):
        size = segm.get("size")
        if (not isinstance(size, list) or len(size) != 2 or not all(type(v) is int for v in size)
                or size != [height, width]):
            raise ValueError(f"RLE size {size!r} is not the image's [height, width] [{height}, {width}]")
        counts = segm.get("counts")
        if isinstance(counts, str):
            if _counts_sum(counts) != height * width:
                raise ValueError(f"RLE counts do not cover the image's {height * width} pixels")
            return {"size": [height, width], "counts": counts}
        if isinstance(counts, list):
            if not all(type(v) is int and v >= 0 for v in counts) or sum(counts) != height * width:
                raise ValueError(f"uncompressed RLE counts are not counts of the image's {height * width} pixels")
            return mask_utils.frPyObjects({"size": [height, width], "counts": counts}, height, width)
        raise ValueError("RLE counts must be a string (compressed) or a list of integers")
    if isinstance(segm, list):
        for poly in segm:
            if (not isinstance(poly, list) or len(poly) < 6 or len(poly) % 2
                    or not all(type(v) in (int, float) and math.isfinite(v) for v in poly)):
                raise ValueError("a polygon must be a list of at least 3 x, y pairs of finite numbers")
            xs, ys = poly[0::2], poly[1::2]
            if min(xs) < 0 or max(xs) > width or min(ys) < 0 or max(ys) > height:
                raise ValueError(f"a polygon point lies outside the {width}x{height} image")
        if not segm:
            return mask_utils.encode(np.zeros((height, width), np.uint8, order="F"))
        return mask_utils.merge(mask_utils.frPyObjects(segm, height, width))
    raise ValueError(f"a mask must be an RLE object or a list of polygons, got {type(segm).__name__}")


def _rate(amodal_area: float, visible_area: float) -> float:
    """1 - visible / amodal, in [0, 1] (0 for an empty amodal mask)."""
    if amodal_area <= 0:
        return 0.0
    return min(1.0, max(0.0, 1.0 - visible_area / amodal_area))


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def read_ground_truth(path, mask_utils) -> dict:
    """A kins annotation file: {"images", "categories", "objects"}, each object with its amodal
    and visible RLE, its occlusion rate and its visible area; bad content names the file."""
    coco = read_json(path)
    if not isinstance(coco, dict) or not all(isinstance(coco.get(k), list) for k in ("images", "annotations", "categories")):
        raise InputError("not a COCO instance file (images, annotations, categories)", path)
    images = {}
    for i, img in enumerate(coco["images"]):
        if not (isinstance(img, dict) and _is_int(img.get("id")) and _is_int(img.get("width")) and _is_int(img.get("height"))
                and img["width"] > 0 and img["height"] > 0):
            raise InputError(f"image {i}: needs an integer id, width and height", path)
        images[int(img["id"])] = {"id": int(img["id"]), "width": int(img["width"]), "height": int(img["height"])}
    categories = [{"id": c["id"], "name": c.get("name", "")} for c in coco["categories"]
                  if isinstance(c, dict) and _is_int(c.get("id"))]
    cat_ids = {c["id"] for c in categories}
    objects = []
    for i, ann in enumerate(coco["annotations"]):
        if (not isinstance(ann, dict) or not _is_int(ann.get("image_id")) or ann["image_id"] not in images
                or not _is_int(ann.get("category_id")) or ann["category_id"] not in cat_ids):
            raise InputError(f"annotation {i}: needs an image_id and a category_id of the file's images and categories", path)
        img = images[ann["image_id"]]
        try:
            amodal = mask_rle(ann.get("amodal_segm", ann.get("segmentation")), img["height"], img["width"], mask_utils)
            visible = mask_rle(ann.get("visible_segm"), img["height"], img["width"], mask_utils)
        except ValueError as exc:
            raise InputError(f"annotation {i}: {exc}", path) from None
        a_area, v_area = float(mask_utils.area(amodal)), float(mask_utils.area(visible))
        if _is_int(ann.get("a_area")) and _is_int(ann.get("i_area")):
            rate = _rate(ann["a_area"], ann["i_area"])          # the exact pixels (polygons are traced)
        else:
            rate = _rate(a_area, v_area)
        objects.append({"image_id": ann["image_id"], "category_id": ann["category_id"], "amodal": amodal,
                        "visible": visible, "visible_area": v_area, "rate": rate})
    return {"images": list(images.values()), "categories": categories, "objects": objects}


def read_detections(pred, gt: dict, mask_utils) -> list[dict]:
    """The detections of a COCO results file (or the list itself), checked against the ground
    truth: each problem is one line naming the file and the detection's index."""
    where = pred if isinstance(pred, (str, Path)) else "predictions"
    dets = read_json(pred) if isinstance(pred, (str, Path)) else pred
    if not isinstance(dets, list):
        raise InputError(f"must be a list of detections (COCO results), got a JSON {type(dets).__name__}", where)
    if not dets:
        raise InputError("holds no detections", where)
    images = {img["id"]: img for img in gt["images"]}
    cat_ids = {c["id"] for c in gt["categories"]}
    out = []
    for i, d in enumerate(dets):
        def bad(text, i=i):
            return InputError(f"detection {i}: {text}", where)
        if not isinstance(d, dict):
            raise bad(f"must be an object, got {type(d).__name__}")
        missing = [k for k in ("image_id", "category_id", "score", "visible_segm") if k not in d]
        if "amodal_segm" not in d and "segmentation" not in d:
            missing.insert(3, "amodal_segm (or segmentation)")
        if missing:
            raise bad(f"lacks {', '.join(missing)}")
        if not _is_int(d["image_id"]) or d["image_id"] not in images:
            raise bad(f"image_id {d['image_id']!r} is not an image of the ground truth")
        if not _is_int(d["category_id"]) or d["category_id"] not in cat_ids:
            raise bad(f"category_id {d['category_id']!r} is not a category of the ground truth "
                      f"({', '.join(map(str, sorted(cat_ids)))})")
        score = d["score"]
        if isinstance(score, bool) or not isinstance(score, (int, float)) or not math.isfinite(score):
            raise bad(f"score {score!r} is not a finite number")
        img = images[d["image_id"]]
        masks = {}
        for name, segm in (("amodal", d.get("amodal_segm", d.get("segmentation"))), ("visible", d["visible_segm"])):
            try:
                masks[name] = mask_rle(segm, img["height"], img["width"], mask_utils)
            except ValueError as exc:
                raise bad(f"{name} mask: {exc}") from None
        a_area, v_area = float(mask_utils.area(masks["amodal"])), float(mask_utils.area(masks["visible"]))
        out.append({"image_id": int(d["image_id"]), "category_id": int(d["category_id"]), "score": float(score),
                    "amodal": masks["amodal"], "visible": masks["visible"], "visible_area": v_area,
                    "rate": _rate(a_area, v_area)})
    return out


def _coco(gt: dict, anns: list[dict]):
    """A pycocotools COCO of the ground truth's images and categories with ``anns``."""
    coco = require("pycocotools.coco").COCO()
    coco.dataset = {"images": [dict(img) for img in gt["images"]], "categories": [dict(c) for c in gt["categories"]],
                    "annotations": anns}
    with contextlib.redirect_stdout(io.StringIO()):          # 'creating index...'
        coco.createIndex()
    return coco


def _annotations(items: list[dict], mask: str, with_score: bool) -> list[dict]:
    """COCO annotations of ``items`` on mask ``amodal`` or ``visible``: ``area`` is the occlusion
    rate, ids from 1 (COCOeval reads id 0 as 'no match')."""
    out = []
    for n, it in enumerate(items, start=1):
        ann = {"id": n, "image_id": it["image_id"], "category_id": it["category_id"], "iscrowd": 0,
               "segmentation": dict(it[mask]), "area": it["rate"]}
        if with_score:
            ann["score"] = it["score"]
        out.append(ann)
    return out


def max_dets(gt: dict) -> int:
    """COCOeval's maxDets: at least 100, at least the largest image's ground-truth count."""
    per_image: dict = {}
    for o in gt["objects"]:
        per_image[o["image_id"]] = per_image.get(o["image_id"], 0) + 1
    return max([MAX_DETS, *per_image.values()])


def average_precision(precision: np.ndarray, iou_thrs: np.ndarray, area: int, iou: float | None = None,
                      m: int = 0) -> float | None:
    """COCOeval's ``summarize`` of ``precision`` [T, R, K, A, M] for area range ``area`` and
    maxDets index ``m``: the mean of the entries > -1 (at IoU ``iou`` only, if given); None
    where there are none."""
    s = precision[..., area, m]
    if iou is not None:
        s = s[np.where(iou == iou_thrs)[0]]
    s = s[s > -1]
    return float(np.mean(s)) if s.size else None


def coco_eval(gt_coco, dt_coco, dets: int):
    """COCOeval (segm) with the occlusion ranges and ``maxDets=[dets]``, evaluated and accumulated."""
    cocoeval = require("pycocotools.cocoeval")
    ev = cocoeval.COCOeval(gt_coco, dt_coco, "segm")
    ev.params.areaRng = [list(r) for r in OCCLUSION_RANGES]
    ev.params.areaRngLbl = list(OCCLUSION_LABELS)
    ev.params.maxDets = [dets]
    with contextlib.redirect_stdout(io.StringIO()):          # its progress lines
        ev.evaluate()
        ev.accumulate()
    return ev


def _score(gt: dict, objects: list[dict], detections: list[dict], mask: str, dets: int) -> dict:
    counts = {"ground_truth": len(objects), "detections": len(detections),
              "ground_truth_by_occlusion": {lbl: sum(1 for o in objects if lo <= o["rate"] <= hi)
                                            for lbl, (lo, hi) in zip(OCCLUSION_LABELS[1:], OCCLUSION_RANGES[1:])}}
    if not detections:                       # nothing to load: AP 0 where there is ground truth
        present = [counts["ground_truth"]] * 3 + list(counts["ground_truth_by_occlusion"].values())
        return {**{f: (0.0 if n else None) for f, n in zip(FIGURES, present)}, **counts}
    ev = coco_eval(_coco(gt, _annotations(objects, mask, False)), _coco(gt, _annotations(detections, mask, True)), dets)
    p, thrs = ev.eval["precision"], ev.params.iouThrs
    figures = {"AP": average_precision(p, thrs, 0), "AP50": average_precision(p, thrs, 0, .5),
               "AP75": average_precision(p, thrs, 0, .75)}
    for a, label in enumerate(OCCLUSION_LABELS[1:], start=1):
        figures[f"AP_{label}"] = average_precision(p, thrs, a)
    return {**figures, **counts}


def evaluate_amodal_segm(gt_dir, pred, split: str | None = None) -> dict:
    """Score a COCO results file ``pred`` (a path, or the list of detections) against the kins
    export ``gt_dir`` (``annotations/{split}.json``): the report, with ``amodal`` and ``visible``
    each holding AP, AP50, AP75, AP_none, AP_partial, AP_heavy (0..1, None where no ground truth
    is scored) and counts. Bad input: :class:`~asdflow_gt.errors.InputError` naming the file."""
    mask_utils = require("pycocotools.mask")
    name, path = find_split(gt_dir, split)
    gt = read_ground_truth(path, mask_utils)
    detections = read_detections(pred, gt, mask_utils)
    dets = max_dets(gt)
    with_visible = [o for o in gt["objects"] if o["visible_area"] > 0]
    seen = [d for d in detections if d["visible_area"] > 0]
    amodal = _score(gt, gt["objects"], detections, "amodal", dets)
    visible = _score(gt, with_visible, seen, "visible", dets)
    visible["ground_truth_without_visible"] = len(gt["objects"]) - len(with_visible)
    visible["detections_without_visible"] = len(detections) - len(seen)
    return {"task": "amodal-segm", "split": name, "annotations": str(path),
            "predictions": str(pred) if isinstance(pred, (str, Path)) else None,
            "images": len(gt["images"]), "maxDets": dets, "iou_thresholds": [0.5, 0.95],
            "occlusion_ranges": {lbl: list(r) for lbl, r in zip(OCCLUSION_LABELS, OCCLUSION_RANGES)},
            "amodal": amodal, "visible": visible}


def amodal_segm_table(report: dict) -> str:
    """The report as a short table (AP in percent)."""
    def pct(v):
        return "    -" if v is None else f"{100 * v:5.1f}"
    lines = [f"amodal instance segmentation, split {report['split']}: {report['images']} images, "
             f"maxDets {report['maxDets']}",
             f"{'':8} {'AP':>5} {'AP50':>5} {'AP75':>5} {'none':>5} {'part.':>5} {'heavy':>5}   gt / det"]
    for key in ("amodal", "visible"):
        r = report[key]
        lines.append(f"{key:8} " + " ".join(pct(r[f]) for f in FIGURES) + f"   {r['ground_truth']} / {r['detections']}")
    v = report["visible"]
    if v["ground_truth_without_visible"] or v["detections_without_visible"]:
        lines.append(f"visible: left out without a visible pixel: {v['ground_truth_without_visible']} ground truth, "
                     f"{v['detections_without_visible']} detections")
    return "\n".join(lines)


def write_amodal_segm_report(report: dict, out) -> Path:
    """Write the report as canonical JSON (through :func:`asdflow_gt.io.write_json`)."""
    return write_json(out, report)


__all__ = ["FIGURES", "MAX_DETS", "OCCLUSION_LABELS", "OCCLUSION_RANGES", "TINY", "amodal_segm_table",
           "average_precision", "coco_eval", "evaluate_amodal_segm", "find_split", "mask_rle", "max_dets",
           "read_detections", "read_ground_truth", "write_amodal_segm_report"]
