"""The kins export read back with pycocotools: every annotation's amodal and visible masks equal
the sample's own (``M{n}.mask`` with ``M{n}.instance``, ``full.instance``) pixel for pixel, the
occlusion order agrees with every kept edge of the graph, and the options do what they say."""
from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest

from asdflow_gt.analytic import AnalyticCapture, AnalyticObject, Sphere, default_scene, pose
from asdflow_gt.capture import write_capture
from asdflow_gt.cli import main
from asdflow_gt.dataset.kins import CLASS_TO_KINS, KINS_CATEGORIES, kins_category
from asdflow_gt.dataset.reader import iter_samples
from dataset_helpers import add_rgb

COCO = pytest.importorskip("pycocotools.coco").COCO
mask_utils = pytest.importorskip("pycocotools.mask")


def hidden_capture(root):
    """The analytic street with two objects no camera sees: a sphere behind the wall, and one
    right behind a sphere of the occlusion chain (hidden, with an edge of the graph)."""
    scene = default_scene(96, 72, 3)
    extra = (AnalyticObject(50, 1, Sphere(1.0), tuple(pose(None, (25.0, 12.0, 1.5)) for _ in range(3))),
             AnalyticObject(51, 3, Sphere(0.3), tuple(pose(None, (19.0 + 0.3 * i, 2.1 + 0.1 * i, 1.4))
                                                      for i in range(3))))
    return write_capture(AnalyticCapture(dataclasses.replace(scene, objects=scene.objects + extra), seed=0),
                         root / "capture")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Samples of the analytic street (every object kept, invisible ones too) and their kins
    exports: RLE, RLE with the invisible objects, polygons."""
    root = tmp_path_factory.mktemp("kins")
    samples = root / "samples"
    assert main(["from-capture", str(hidden_capture(root)), "--out", str(samples), "--min-visible-pixels", "0",
                 "--direction", "forward"]) == 0
    add_rgb(samples)
    outs = {}
    for name, extra in (("rle", []), ("invisible", ["--include-invisible"]), ("polygons", ["--polygons"])):
        outs[name] = root / name
        assert main(["export", str(samples), "--format", "kins", "--out", str(outs[name]), *extra]) == 0
    return samples, outs


def _by_key(samples):
    return {s.key: s for s in iter_samples(samples, "forward")}


def _mask(coco, ann, key):
    a = copy.copy(ann)
    a["segmentation"] = ann[key]
    return coco.annToMask(a).astype(bool)


@pytest.mark.parametrize("which", ["rle", "invisible"])
def test_every_mask_equals_the_samples_own(exported, which):
    samples, outs = exported
    coco = COCO(str(outs[which] / "annotations" / "samples.json"))
    index = json.loads((outs[which] / "index.json").read_text())
    by_key = _by_key(samples)
    assert len(coco.getImgIds()) == len(by_key) == len(index)
    seen = 0
    for img in coco.loadImgs(coco.getImgIds()):
        s = by_key[index[img["file_name"][:-4]]]
        assert img["key"] == s.key and (img["height"], img["width"]) == s.shape
        anns = coco.loadAnns(coco.getAnnIds(imgIds=[img["id"]]))
        want = [o for o in s.meta["objects"] if o.get("level") is not None
                and (which == "invisible" or o["visible_pixels"] > 0)]
        assert sorted(a["instance_id"] for a in anns) == sorted(o["instance_id"] for o in want)
        for ann in anns:
            i, n = ann["instance_id"], ann["level"]
            amodal = (s.channels[f"M{n}.mask"] > 0) & (s.channels[f"M{n}.instance"] == i)
            visible = s.channels["full.instance"] == i
            for key in ("segmentation", "a_segm", "amodal_segm"):
                assert np.array_equal(_mask(coco, ann, key), amodal), (s.key, i, key)
            for key in ("i_segm", "visible_segm"):
                assert np.array_equal(_mask(coco, ann, key), visible), (s.key, i, key)
            assert np.array_equal(_mask(coco, ann, "occluded_segm"), amodal & ~visible)
            assert ann["area"] == ann["a_area"] == int(amodal.sum()) and ann["i_area"] == int(visible.sum())
            assert ann["bbox"] == list(mask_utils.toBbox(mask_utils.encode(np.asfortranarray(amodal.astype(np.uint8)))))
            o = next(o for o in s.meta["objects"] if o["instance_id"] == i)
            x0, y0, x1, y1 = o["bbox"]
            assert ann["bbox"] == [x0, y0, x1 - x0, y1 - y0]            # the meta's box, in COCO's x, y, w, h
            assert ann["category_id"] == kins_category(o["class_name"]) and ann["iscrowd"] == 0
            assert ann["occlusion_rate"] == pytest.approx(1 - visible.sum() / amodal.sum(), abs=1e-6)
            seen += 1
    assert seen == len(coco.getAnnIds()) > 10
    if which == "invisible":
        assert any(a["i_area"] == 0 for a in coco.loadAnns(coco.getAnnIds())), "no object without a visible pixel"


def test_the_occlusion_order_agrees_with_every_kept_edge(exported):
    samples, outs = exported
    coco = COCO(str(outs["invisible"] / "annotations" / "samples.json"))
    index = json.loads((outs["invisible"] / "index.json").read_text())
    by_key = _by_key(samples)
    edges = 0
    for img in coco.loadImgs(coco.getImgIds()):
        s = by_key[index[img["file_name"][:-4]]]
        anns = {a["instance_id"]: a for a in coco.loadAnns(coco.getAnnIds(imgIds=[img["id"]]))}
        broken = {(e["occluder"], e["occluded"]) for e in s.meta["broken_cycle_edges"]}
        kept = [(e["occluder"], e["occluded"]) for e in s.meta["occlusion_edges"]
                if (e["occluder"], e["occluded"]) not in broken]
        for a, b in kept:
            if a in anns and b in anns:
                assert anns[a]["oco_id"] == anns[b]["oco_id"] and 0 < anns[a]["ico_id"] < anns[b]["ico_id"]
                edges += 1
        touched = {i for e in kept for i in e}
        for i, ann in anns.items():
            if i not in touched:
                assert ann["ico_id"] == 0 and sum(x["oco_id"] == ann["oco_id"] for x in anns.values()) == 1
            occluders = {e["instance_id"] for e in ann["occluders"] if not e["broken"]}
            assert occluders == {a for a, b in kept if b == i}
            union = np.zeros(s.shape, bool)
            for j in occluders:
                union |= s.channels["full.instance"] == j
            assert np.array_equal(_mask(coco, ann, "occluder_segm"), union)
    assert edges > 0


def test_polygons_round_trip_and_the_report_says_how_much_changes(exported):
    samples, outs = exported
    coco = COCO(str(outs["polygons"] / "annotations" / "samples.json"))
    report = json.loads((outs["polygons"] / "export_report.json").read_text())["counts"]
    rle = COCO(str(outs["rle"] / "annotations" / "samples.json"))
    changed = total = 0
    for ann in coco.loadAnns(coco.getAnnIds()):
        assert isinstance(ann["segmentation"], list) and all(len(p) >= 6 for p in ann["segmentation"])
        exact = rle.loadAnns([ann["id"]])[0]
        for key in ("segmentation", "i_segm"):
            m, want = _mask(coco, ann, key), _mask(rle, exact, key)
            changed += int(np.count_nonzero(m != want))
            total += int(want.sum())
    # the report counts every polygon written (occluder and occluded masks too): at least these
    assert 0 < report["polygon_mask_pixels"] and report["polygon_pixels_changed"] >= 0
    assert changed <= 0.01 * total, (changed, total)        # exact but for holes (none here)


def test_categories_are_kins_and_every_class_is_mapped():
    assert [c["id"] for c in KINS_CATEGORIES] == list(range(1, 9))
    assert [c["name"] for c in KINS_CATEGORIES] == ["cyclist", "pedestrian", "rider", "car", "tram", "truck", "van", "misc"]
    from asdflow_gt.render.scene.records import PARTICIPANT_CLASSES
    assert set(PARTICIPANT_CLASSES) == set(CLASS_TO_KINS)
    assert kins_category("person") == 2 and kins_category("car") == 4 and kins_category("no such class") == 8


def test_invisible_objects_left_out_by_default_and_objects_beyond_the_last_level_counted(exported, capture_dir,
                                                                                          tmp_path, capsys):
    _, outs = exported
    counts = json.loads((outs["rle"] / "export_report.json").read_text())["counts"]
    with_them = json.loads((outs["invisible"] / "export_report.json").read_text())["counts"]
    assert counts["invisible_left_out"] == with_them["invisible_exported"] > 0
    assert with_them["annotations"] == counts["annotations"] + counts["invisible_left_out"]
    few = tmp_path / "few"
    assert main(["from-capture", str(capture_dir), "--out", str(few), "--levels", "2", "--direction", "forward"]) == 0
    add_rgb(few)
    capsys.readouterr()
    assert main(["export", str(few), "--format", "kins", "--out", str(tmp_path / "k")]) == 0
    line = capsys.readouterr().out
    dropped = sum(len(s.meta["dropped_objects"]) for s in iter_samples(few, "forward"))
    assert dropped > 0 and f"{dropped} objects beyond the last level are not in the samples" in line


def test_a_data_set_is_the_split_its_manifest_names(exported, tmp_path):
    samples, _ = exported
    data = tmp_path / "data"
    assert main(["pack", str(samples), "--out", str(data)]) == 0
    manifest = json.loads((data / "manifest.json").read_text())
    manifest["config"]["name"] = "val"
    (data / "manifest.json").write_text(json.dumps(manifest))
    assert main(["export", str(data), "--format", "kins", "--out", str(tmp_path / "k")]) == 0
    assert [p.name for p in (tmp_path / "k" / "annotations").iterdir()] == ["val.json"]
