"""PQ, TQ, PAT (nuScenes panoptic-tracking definitions) on hand-built tracks, values derived by hand."""
import math

import numpy as np
import pytest

from asdflow_gt.tracking.metrics import PanopticTrackingEval, track_score

H, W = 6, 12
BOXES = {1: (slice(0, 3), slice(0, 4)), 2: (slice(3, 6), slice(6, 12))}   # 12 and 18 pixels


def labels(assign: dict) -> np.ndarray:
    """Label image painting box k with id assign[k]."""
    out = np.zeros((H, W), np.uint32)
    for k, i in assign.items():
        out[BOXES[k]] = i
    return out


def run(frames, *, min_pixels=1, gt_classes=None, pred_classes=None):
    """frames: list of (gt {box: id}, pred {box: id}); classes default 1 for every id."""
    ev = PanopticTrackingEval(min_pixels=min_pixels)
    for gt, pr in frames:
        gc = gt_classes or {i: 1 for i in gt.values()}
        pc = pred_classes or {i: 1 for i in pr.values()}
        ev.add_frame("seq/cam", labels(gt), gc, labels(pr), pc)
    return ev.result()


def test_perfect_tracking_is_100():
    frames = [({1: 5, 2: 9}, {1: 1, 2: 2})] * 3
    r = run(frames)
    assert (r.PQ, r.TQ, r.PAT) == (1.0, 1.0, 1.0)
    assert r.id_switches == 0 and len(r.tracks) == 2
    d = r.to_dict()
    assert (d["PQ"], d["TQ"], d["PAT"]) == (100.0, 100.0, 100.0)


def test_known_id_switch():
    # one object, 4 frames, predicted ids a a b b: TPA(a) = TPA(b) = 2, FPA = 0, L = 4
    # AQ = (2^2 / 4 + 2^2 / 4) / 4 = 1/2; one switch out of 3 transitions: IS = 2/3
    frames = [({1: 7}, {1: 1}), ({1: 7}, {1: 1}), ({1: 7}, {1: 2}), ({1: 7}, {1: 2})]
    r = run(frames)
    t, = r.tracks
    assert t.AQ == pytest.approx(0.5) and t.IS == pytest.approx(2 / 3) and t.id_switches == 1
    tq = math.sqrt(1 / 3)
    assert r.TQ == pytest.approx(tq)
    assert r.PQ == 1.0
    assert r.PAT == pytest.approx(2 * tq / (1 + tq))


def test_missed_frame_in_the_middle():
    # a, -, a: PQ has TP 2, FN 1 -> RQ = 2 / 2.5; AQ = 2^2 / 3 / 3 = 4/9; the devkit counts the
    # switch into the miss and out of it: IS = 1 - 2/2 = 0 -> TQ = 0, PAT = 0
    frames = [({1: 7}, {1: 1}), ({1: 7}, {}), ({1: 7}, {1: 1})]
    r = run(frames)
    t, = r.tracks
    assert t.AQ == pytest.approx(4 / 9) and t.IS == 0.0 and t.id_switches == 2
    assert r.PQ == pytest.approx(0.8) and r.TQ == 0.0 and r.PAT == 0.0


def test_missed_last_frame():
    # a, a, -: AQ = 4/9, IS = 1 - 1/2
    frames = [({1: 7}, {1: 1}), ({1: 7}, {1: 1}), ({1: 7}, {})]
    t, = run(frames).tracks
    assert t.AQ == pytest.approx(4 / 9) and t.IS == pytest.approx(0.5)
    assert t.TQ == pytest.approx(math.sqrt(2 / 9))


def test_spurious_detection_is_a_false_positive():
    # object tracked perfectly over 3 frames, a spurious segment (own id) in frame 1
    frames = [({1: 7}, {1: 1}), ({1: 7}, {1: 1, 2: 3}), ({1: 7}, {1: 1})]
    r = run(frames)
    assert r.classes[0].fp == 1 and r.classes[0].tp == 3
    assert r.PQ == pytest.approx(3 / 3.5)
    assert r.TQ == 1.0


def test_spurious_reuse_of_a_track_id_costs_association():
    # gt in frames 0, 1 matched by id 1; id 1 also appears where no gt is (frame 2): FPA = 1
    # AQ = 2^2 / (2 + 1) / 2 = 2/3, IS = 1; PQ: TP 2, FP 1 -> 2 / 2.5
    frames = [({1: 7}, {1: 1}), ({1: 7}, {1: 1}), ({}, {2: 1})]
    r = run(frames)
    t, = r.tracks
    assert t.AQ == pytest.approx(2 / 3) and t.IS == 1.0
    assert r.TQ == pytest.approx(math.sqrt(2 / 3))
    assert r.PQ == pytest.approx(0.8)


def test_iou_must_exceed_one_half():
    ev = PanopticTrackingEval(min_pixels=1)
    gt = np.zeros((2, 4), np.uint32)
    gt[:, :2] = 1                      # 4 px
    half = np.zeros_like(gt)
    half[:, 1:3] = 1                   # overlap 2, union 6 -> IoU 1/3: no match
    ev.add_frame("s", gt, {1: 1}, half, {1: 1})
    exact = np.zeros((2, 4), np.uint32)
    exact[0, :2] = 1                   # overlap 2, union 4 -> IoU 0.5 exactly: no match (strict)
    ev.add_frame("s", gt, {1: 1}, exact, {1: 1})
    above = np.zeros((2, 4), np.uint32)
    above[:, :2] = 1
    above[1, 1] = 0                    # overlap 3, union 4 -> 0.75: match
    ev.add_frame("s", gt, {1: 1}, above, {1: 1})
    c, = ev.result().classes
    assert (c.tp, c.fp, c.fn) == (1, 2, 2)
    assert c.iou_sum == pytest.approx(0.75)


def test_class_mismatch_fails_pq_but_not_association():
    frames = [({1: 7}, {1: 1})] * 2
    r = run(frames, gt_classes={7: 3}, pred_classes={1: 4})
    assert r.PQ == 0.0 and r.TQ == 1.0
    assert {c.class_id: (c.tp, c.fp, c.fn) for c in r.classes} == {3: (0, 0, 2), 4: (0, 2, 0)}


def test_min_pixels_ignores_small_segments():
    # box 1 has 12 px: with min_pixels 13 the gt segment is not scored and the prediction is not an FP
    r = run([({1: 7, 2: 8}, {1: 1, 2: 2}), ({1: 7, 2: 8}, {2: 2})], min_pixels=13)
    assert len(r.tracks) == 1 and r.tracks[0].instance_id == 8
    assert (r.classes[0].tp, r.classes[0].fp, r.classes[0].fn) == (3, 0, 0)
    assert r.TQ == 1.0


def test_tracks_are_per_scene():
    ev = PanopticTrackingEval(min_pixels=1)
    for scene in ("a/front", "b/front"):
        for _ in range(2):
            ev.add_frame(scene, labels({1: 7}), {7: 1}, labels({1: 1}), {1: 1})
    r = ev.result()
    assert [t.scene for t in r.tracks] == ["a/front", "b/front"] and r.TQ == 1.0


def test_track_score_single_frame_has_no_switch_term():
    t = track_score("s", 1, 1, [4], {("s", 4): 3})
    assert t.IS == 1.0 and t.AQ == pytest.approx(1 / 3)


def test_bad_input():
    ev = PanopticTrackingEval()
    with pytest.raises(ValueError, match="differs"):
        ev.add_frame("s", np.zeros((2, 2), np.uint32), {}, np.zeros((3, 2), np.uint32), {})
    with pytest.raises(ValueError, match="no class"):
        ev.add_frame("s", labels({1: 7}), {}, labels({}), {})
    with pytest.raises(ValueError, match="integer"):
        ev.add_frame("s", np.zeros((2, 2), np.float32), {}, np.zeros((2, 2), np.uint32), {})
