"""``asdflow-gt evaluate --task amodal-segm``: COCO results scored against a kins export, checked
against pycocotools' COCOeval run by hand, with the occlusion ranges and maxDets."""
from __future__ import annotations

import copy
import json
import shutil

import numpy as np
import pytest

from asdflow_gt.cli import main
from asdflow_gt.eval.amodal_segm import OCCLUSION_RANGES, evaluate_amodal_segm
from asdflow_gt.extras import require
from dataset_helpers import add_rgb, make_samples

mask_utils = require("pycocotools.mask")
COCO = require("pycocotools.coco").COCO
COCOeval = require("pycocotools.cocoeval").COCOeval
FIGURES = ("AP", "AP50", "AP75", "AP_none", "AP_partial", "AP_heavy")


@pytest.fixture(scope="module")
def kins(tmp_path_factory):
    """A kins export of the forward samples (RLE), one with polygons, and its annotations."""
    root = tmp_path_factory.mktemp("amodal")
    samples = add_rgb(make_samples(root / "samples", "forward"))
    for name, extra in (("rle", []), ("polygons", ["--polygons"])):
        assert main(["export", str(samples), "--format", "kins", "--out", str(root / name), *extra]) == 0
    gt = json.loads((root / "rle" / "annotations" / "samples.json").read_text())
    return root, gt


def as_prediction(gt, score=1.0):
    return [{"image_id": a["image_id"], "category_id": a["category_id"], "score": score,
             "amodal_segm": a["amodal_segm"], "visible_segm": a["visible_segm"]} for a in gt["annotations"]]


def run(tmp_path, gt_dir, pred, *extra):
    path = tmp_path / "pred.json"
    path.write_text(json.dumps(pred))
    out = tmp_path / "report.json"
    rc = main(["evaluate", "--task", "amodal-segm", "--gt", str(gt_dir), "--pred", str(path), "--out", str(out), *extra])
    return rc, (json.loads(out.read_text()) if rc == 0 else None)


def rate(a_area, v_area):
    return min(1.0, max(0.0, 1.0 - v_area / a_area)) if a_area else 0.0


def by_hand(gt, dets, mask):
    """COCOeval as its users run it: the gt COCO with ``segmentation`` the ``mask`` and ``area``
    the occlusion rate, loadRes of the detections, summarize() with the occlusion ranges under
    the labels summarize looks up (small, medium, large); default maxDets [1, 10, 100]."""
    anns = []
    for a in gt["annotations"]:
        if mask == "visible_segm" and a["i_area"] == 0:
            continue
        anns.append(dict(a, segmentation=a[mask], area=rate(a["a_area"], a["i_area"])))
    coco = COCO()
    coco.dataset = {"images": gt["images"], "categories": gt["categories"], "annotations": anns}
    coco.createIndex()
    key = "amodal_segm" if mask == "amodal_segm" else "visible_segm"
    res = [{"image_id": d["image_id"], "category_id": d["category_id"], "score": d["score"], "segmentation": d[key]}
           for d in copy.deepcopy(dets) if mask == "amodal_segm" or mask_utils.area(d["visible_segm"]) > 0]
    rates = [rate(mask_utils.area(d["amodal_segm"]), mask_utils.area(d["visible_segm"])) for d in dets
             if mask == "amodal_segm" or mask_utils.area(d["visible_segm"]) > 0]
    dt = coco.loadRes(res)
    for ann, r in zip(dt.dataset["annotations"], rates):
        ann["area"] = r
    ev = COCOeval(coco, dt, "segm")
    ev.params.areaRng = [list(r) for r in OCCLUSION_RANGES]
    ev.params.areaRngLbl = ["all", "small", "medium", "large"]
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
    return [None if v == -1 else float(v) for v in ev.stats[:6]]


def shifted(gt, dx=3):
    """Every amodal mask rolled by ``dx`` pixels to the right; scores falling with the index."""
    dets = as_prediction(gt)
    for n, d in enumerate(dets):
        img = next(i for i in gt["images"] if i["id"] == d["image_id"])
        m = np.roll(mask_utils.decode(d["amodal_segm"]), dx, axis=1)
        rle = mask_utils.encode(np.asfortranarray(m))
        d["amodal_segm"] = {"size": [img["height"], img["width"]], "counts": rle["counts"].decode("ascii")}
        d["score"] = 1.0 - 0.03 * n
    return dets


def test_ground_truth_as_prediction_scores_1(kins, tmp_path, capsys):
    root, gt = kins
    rc, rep = run(tmp_path, root / "rle", as_prediction(gt))
    assert rc == 0
    for key in ("amodal", "visible"):
        assert [rep[key][f] for f in FIGURES] == [1.0] * 6, rep[key]
        assert rep[key]["ground_truth"] == rep[key]["detections"] == len(gt["annotations"])
    by = rep["amodal"]["ground_truth_by_occlusion"]
    assert min(by.values()) > 0 and sum(by.values()) == len(gt["annotations"])
    assert rep["maxDets"] == 100 and rep["split"] == "samples"
    out = capsys.readouterr().out
    assert "amodal " in out and "100.0" in out and "creating index" not in out and "DONE" not in out
    # polygons (KINS's files): the export's own polygons as the prediction
    pgt = json.loads((root / "polygons" / "annotations" / "samples.json").read_text())
    assert isinstance(pgt["annotations"][0]["amodal_segm"], list)
    rep = evaluate_amodal_segm(root / "polygons", as_prediction(pgt))
    assert [rep["amodal"][f] for f in FIGURES] == [rep["visible"][f] for f in FIGURES] == [1.0] * 6


def test_an_object_without_visible_pixels_is_left_out_of_the_visible_evaluation(kins, tmp_path):
    root, gt = kins
    gt = copy.deepcopy(gt)
    a = gt["annotations"][0]
    h, w = a["amodal_segm"]["size"]
    empty = mask_utils.encode(np.zeros((h, w), np.uint8, order="F"))
    a["visible_segm"] = a["i_segm"] = {"size": [h, w], "counts": empty["counts"].decode("ascii")}
    a["i_area"], a["occlusion_rate"] = 0, 1.0
    folder = tmp_path / "hidden"
    shutil.copytree(root / "rle", folder)
    (folder / "annotations" / "samples.json").write_text(json.dumps(gt))
    rep = evaluate_amodal_segm(folder, as_prediction(gt))
    n = len(gt["annotations"])
    assert [rep["amodal"][f] for f in FIGURES] == [rep["visible"][f] for f in FIGURES] == [1.0] * 6
    assert (rep["visible"]["ground_truth"], rep["visible"]["ground_truth_without_visible"]) == (n - 1, 1)
    assert (rep["visible"]["detections"], rep["visible"]["detections_without_visible"]) == (n - 1, 1)
    assert rep["amodal"]["ground_truth"] == n


def test_a_shifted_prediction_scores_as_cocoeval_by_hand(kins, tmp_path):
    root, gt = kins
    dets = shifted(gt)
    rc, rep = run(tmp_path, root / "rle", dets)
    assert rc == 0
    amodal = [rep["amodal"][f] for f in FIGURES]
    assert amodal == by_hand(gt, dets, "amodal_segm")
    assert 0.0 < amodal[0] < amodal[1] < 1.0                # a 3 px shift: not perfect, not nothing
    assert [rep["visible"][f] for f in FIGURES] == by_hand(gt, dets, "visible_segm") == [1.0] * 6
    # visible masks shifted too, a false positive and a missed object
    dets = [dict(d, visible_segm=d["amodal_segm"] if n % 2 else d["visible_segm"]) for n, d in enumerate(dets[1:])]
    dets.append(dict(dets[0], image_id=gt["images"][-1]["id"], score=0.99))
    rep = evaluate_amodal_segm(root / "rle", dets)
    for key, mask in (("amodal", "amodal_segm"), ("visible", "visible_segm")):
        assert [rep[key][f] for f in FIGURES] == by_hand(gt, dets, mask), key


def test_a_missed_heavy_object_lowers_ap_heavy_only(kins, tmp_path):
    root, gt = kins
    heavy = [n for n, a in enumerate(gt["annotations"]) if 1 - a["i_area"] / a["a_area"] > 0.5]
    assert heavy
    dets = [d for n, d in enumerate(as_prediction(gt)) if n != heavy[0]]
    rep = evaluate_amodal_segm(root / "rle", dets)
    for key in ("amodal", "visible"):
        r = rep[key]
        assert r["AP_none"] == r["AP_partial"] == 1.0 and r["AP_heavy"] < 1.0 and r["AP"] < 1.0, r
        assert [r[f] for f in FIGURES] == by_hand(gt, dets, f"{key}_segm")
    # a confident detection of nothing, heavily occluded by its own masks: a false positive of
    # 'heavy' (and 'all') only; 'none' ignores it, as COCOeval ignores unmatched detections of
    # another size
    img = gt["images"][0]
    box = np.zeros((img["height"], img["width"]), np.uint8)
    box[0:6, 0:6] = 1
    spot = np.zeros_like(box)
    spot[0, 0] = 1
    enc = [mask_utils.encode(np.asfortranarray(m)) for m in (box, spot)]
    ghost = {"image_id": img["id"], "category_id": 4, "score": 2.0,
             "amodal_segm": {"size": enc[0]["size"], "counts": enc[0]["counts"].decode()},
             "visible_segm": {"size": enc[1]["size"], "counts": enc[1]["counts"].decode()}}
    rep = evaluate_amodal_segm(root / "rle", as_prediction(gt) + [ghost])
    r = rep["amodal"]
    assert r["AP_none"] == r["AP_partial"] == 1.0 and r["AP_heavy"] < 1.0 and r["AP"] < 1.0, r


def test_max_dets_is_not_capped_below_the_largest_image(tmp_path):
    """120 objects in one image: COCOeval's default maxDets of 100 would miss 20."""
    h, w = 40, 48
    anns = []
    for n in range(120):
        m = np.zeros((h, w), np.uint8)
        y, x = divmod(n, 12)
        m[4 * y:4 * y + 3, 4 * x:4 * x + 3] = 1
        rle = mask_utils.encode(np.asfortranarray(m))
        rle = {"size": [h, w], "counts": rle["counts"].decode()}
        anns.append({"id": n + 1, "image_id": 0, "category_id": 2, "iscrowd": 0, "segmentation": rle, "area": 9,
                     "amodal_segm": rle, "visible_segm": rle, "a_area": 9, "i_area": 9, "bbox": [4 * x, 4 * y, 3, 3]})
    gt = {"images": [{"id": 0, "width": w, "height": h}], "annotations": anns,
          "categories": [{"id": 2, "name": "pedestrian"}]}
    (tmp_path / "k" / "annotations").mkdir(parents=True)
    (tmp_path / "k" / "annotations" / "one.json").write_text(json.dumps(gt))
    dets = as_prediction(gt)
    rep = evaluate_amodal_segm(tmp_path / "k", dets)
    assert rep["maxDets"] == 120 and rep["amodal"]["AP"] == rep["visible"]["AP"] == 1.0
    assert rep["amodal"]["AP_partial"] is None and rep["amodal"]["AP_heavy"] is None
    assert by_hand(gt, dets, "amodal_segm")[0] < 1.0          # maxDets 100


def test_splits(kins, tmp_path, capsys):
    root, gt = kins
    folder = tmp_path / "two"
    (folder / "annotations").mkdir(parents=True)
    for name in ("train", "val"):
        shutil.copy(root / "rle" / "annotations" / "samples.json", folder / "annotations" / f"{name}.json")
    capsys.readouterr()
    rc, _ = run(tmp_path, folder, as_prediction(gt))
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "several splits (train, val)" in err[0] and "--split train" in err[0], err
    rc, rep = run(tmp_path, folder, as_prediction(gt), "--split", "val")
    assert rc == 0 and rep["split"] == "val" and rep["amodal"]["AP"] == 1.0
    rc, _ = run(tmp_path, folder, as_prediction(gt), "--split", "test")
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no split 'test' (splits: train, val)" in err[0], err


def bad_cases(gt):
    good = as_prediction(gt)[0]
    h, w = good["amodal_segm"]["size"]
    small = mask_utils.encode(np.zeros((h - 1, w), np.uint8, order="F"))
    return [
        ("{not json", "not valid JSON"),
        ({"image_id": 0}, "must be a list of detections"),
        ([], "holds no detections"),
        ([good, 3], "detection 1: must be an object"),
        ([good, {k: v for k, v in good.items() if k != "score"}], "detection 1: lacks score"),
        ([good, {k: v for k, v in good.items() if k != "visible_segm"}], "detection 1: lacks visible_segm"),
        ([good, {k: v for k, v in good.items() if k != "amodal_segm"}], "detection 1: lacks amodal_segm (or segmentation)"),
        ([good, dict(good, image_id=999)], "detection 1: image_id 999 is not an image of the ground truth"),
        ([good, dict(good, image_id="0")], "detection 1: image_id '0' is not an image"),
        ([good, dict(good, category_id=42)], "detection 1: category_id 42 is not a category"),
        ([good, dict(good, score=True)], "detection 1: score True is not a finite number"),
        ('[{"image_id": 0, "category_id": 4, "score": NaN, "amodal_segm": [], "visible_segm": []}]',
         "detection 0: score nan is not a finite number"),
        ([good, dict(good, amodal_segm={"size": [h - 1, w], "counts": small["counts"].decode()})],
         f"detection 1: amodal mask: RLE size [{h - 1}, {w}] is not the image's"),
        ([good, dict(good, visible_segm={"size": [h, w], "counts": good["visible_segm"]["counts"][:-2]})],
         "detection 1: visible mask: RLE counts do not cover"),
        ([good, dict(good, visible_segm={"size": [h, w], "counts": "\u00ff\u00ff"})], "RLE counts do not cover"),
        ([good, dict(good, visible_segm={"size": [h, w], "counts": [5, 3]})], "uncompressed RLE counts are not"),
        ([good, dict(good, amodal_segm=[[1, 1, 5, 5]])], "detection 1: amodal mask: a polygon must be"),
        ([good, dict(good, amodal_segm=[[1, 1, 5, 5, 1, 1e9]])], "a polygon point lies outside"),
        ([good, dict(good, amodal_segm="mask")], "a mask must be an RLE object or a list of polygons"),
    ]


def test_bad_predictions_are_one_line_naming_the_file(kins, tmp_path, capsys):
    root, gt = kins
    for n, (content, why) in enumerate(bad_cases(gt)):
        path = tmp_path / f"bad{n}.json"
        path.write_text(content if isinstance(content, str) else json.dumps(content))
        out = tmp_path / f"bad{n}.report.json"
        capsys.readouterr()
        rc = main(["evaluate", "--task", "amodal-segm", "--gt", str(root / "rle"), "--pred", str(path), "--out", str(out)])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1, (why, err)
        assert err[0].startswith(f"asdflow-gt: error: {path}: ") and why in err[0], (why, err)
        assert not out.exists()
    capsys.readouterr()
    assert main(["evaluate", "--task", "amodal-segm", "--gt", str(root / "rle"), "--pred", str(tmp_path / "nope.json")]) == 2
    assert capsys.readouterr().err.strip() == f"asdflow-gt: error: {tmp_path / 'nope.json'}: file is missing"


def test_options_of_the_other_task_are_refused(kins, tmp_path, capsys):
    root, gt = kins
    capsys.readouterr()
    assert main(["evaluate", "--gt", str(root / "samples"), "--pred", str(root / "samples"), "--split", "x"]) == 2
    assert "--split does not apply to --task afq" in capsys.readouterr().err
    rc, _ = run(tmp_path, root / "rle", as_prediction(gt), "--direction", "backward")
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--direction does not apply to --task amodal-segm" in err[0]


def test_a_broken_annotation_file_is_one_line_naming_it(kins, tmp_path, capsys):
    root, gt = kins
    good = as_prediction(gt)
    for n, (content, why) in enumerate([({"images": []}, "not a COCO instance file"),
                                        (dict(gt, annotations=[{"image_id": 99}]), "annotation 0: needs an image_id"),
                                        (dict(gt, annotations=[dict(gt["annotations"][0], visible_segm={"counts": "x"})]),
                                         "annotation 0: RLE size None")]):
        path = tmp_path / f"k{n}" / "annotations" / "samples.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps(content))
        capsys.readouterr()
        rc, _ = run(tmp_path, path.parent.parent, good)
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and err[0].startswith(f"asdflow-gt: error: {path}: ") and why in err[0], err
