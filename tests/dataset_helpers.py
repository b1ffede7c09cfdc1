"""Small sample directories for the data-set tests (analytic scene, 96 x 72, 3 frames, 2 cameras)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from asdflow_gt.analytic import default_capture
from asdflow_gt.pipeline import run_capture
from asdflow_gt.sample import find_samples, read_sample, write_sample

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
EXTERNAL = SHARED / "external"


def make_samples(root: Path, direction: str = "both") -> Path:
    """Forward and backward samples of the default analytic capture under ``root``."""
    run_capture(default_capture(96, 72, 3), root, direction=direction)
    return root


def synthetic_rgb(key: str, shape, frame: int) -> np.ndarray:
    """A deterministic (H, W, 3) uint8 test frame: smooth gradients that JPEG keeps well."""
    h, w = shape
    y, x = np.mgrid[0:h, 0:w]
    seed = sum(map(ord, key)) % 50
    return np.dstack([(x * 2 + frame * 20 + seed) % 256, (y * 3 + 40) % 256,
                      np.full((h, w), 90 + 30 * frame)]).astype(np.uint8)


def add_rgb(root: Path) -> Path:
    """Give every forward sample its frame t (and frame t+1 at a sequence end) as RGB."""
    for p in find_samples(root, "forward"):
        s = read_sample(p)
        cam = f"{s.sequence}/{s.camera}"
        t0, t1 = int(s.frame), int(s.meta["frame_target"])
        last = not (p.parent / f"{s.meta['frame_target']}.flow.exr").exists()
        s = dataclasses.replace(s, rgb=synthetic_rgb(cam, s.shape, t0),
                                rgb1=synthetic_rgb(cam, s.shape, t1) if last else None)
        write_sample(s, root)
    return root


def kins_agrees(export_dir: Path, data: Path, split: str) -> tuple[int, int]:
    """Read a kins export of ``data`` back with pycocotools: every annotation's amodal and visible
    masks equal the sample's own, and every kept edge of every occlusion graph is in order (both
    in one cluster, the occluder's ``ico_id`` lower). Returns (annotations, edges) checked."""
    import contextlib
    import io
    import json

    from pycocotools.coco import COCO

    from asdflow_gt.dataset.reader import iter_samples
    with contextlib.redirect_stdout(io.StringIO()):
        coco = COCO(str(export_dir / "annotations" / f"{split}.json"))
    index = json.loads((export_dir / "index.json").read_text())
    by_key = {s.key: s for s in iter_samples(data, "forward")}
    n = edges = 0
    for img in coco.loadImgs(coco.getImgIds()):
        s = by_key[index[img["file_name"][:-4]]]
        anns = {a["instance_id"]: a for a in coco.loadAnns(coco.getAnnIds(imgIds=[img["id"]]))}
        for i, a in anns.items():
            lv = a["level"]
            amodal = (s.channels[f"M{lv}.mask"] > 0) & (s.channels[f"M{lv}.instance"] == i)
            assert np.array_equal(coco.annToMask(a).astype(bool), amodal), (s.key, i)
            assert np.array_equal(coco.annToMask(dict(a, segmentation=a["i_segm"])).astype(bool),
                                  s.channels["full.instance"] == i), (s.key, i)
            n += 1
        broken = {(e["occluder"], e["occluded"]) for e in s.meta["broken_cycle_edges"]}
        for e in s.meta["occlusion_edges"]:
            a, b = anns.get(e["occluder"]), anns.get(e["occluded"])
            if (e["occluder"], e["occluded"]) in broken or a is None or b is None:
                continue
            assert a["oco_id"] == b["oco_id"] and 0 < a["ico_id"] < b["ico_id"], (s.key, e)
            edges += 1
    return n, edges
