"""AFQ metric on tiny hand-built frames; every expected value is computed by hand here."""
import math

import numpy as np
import pytest

from asdflow_gt.eval.afq import (LevelSums, add_sums, endpoint_error, frame_sums, frame_wauc, level_sums,
                                 level_weights, summarise, wauc_weights)

H, W = 6, 8


def flow(u=0.0, v=0.0):
    f = np.zeros((H, W, 2), np.float32)
    f[..., 0], f[..., 1] = u, v
    return f


def block(y0, y1, x0, x1, dtype=np.uint32):
    m = np.zeros((H, W), dtype)
    m[y0:y1, x0:x1] = 1
    return m


def run(frames, protocol="reference"):
    total = {}
    for fr in frames:
        total = add_sums(total, frame_sums(*fr, protocol=protocol))
    return summarise(total, protocol=protocol)


# sums of the WAUC weights, by hand: reference w_i = 1 - i/100 -> 100 - 5050/100 = 49.5;
# paper w_i = 1 - (i-1)/100 -> 100 - 4950/100 = 50.5
REF_SUM, PAPER_SUM = 49.5, 50.5


def ref_tail(first):
    """sum_{i=first}^{100} (1 - i/100), by hand."""
    return sum(1 - i / 100 for i in range(first, 101))


def paper_tail(first):
    return sum(1 - (i - 1) / 100 for i in range(first, 101))


def test_level_weights():
    w = level_weights()
    assert w.shape == (8,)
    np.testing.assert_allclose(w, [1, 1, 1, 1, 0.7071, 0.5, 0.3536, 0.25], atol=5e-5)
    assert w[4] == pytest.approx(2 ** -0.5, abs=1e-15) and w[7] == pytest.approx(0.25, abs=1e-15)


def test_wauc_weights_per_protocol():
    ref, paper = wauc_weights("reference"), wauc_weights("paper")
    assert ref[0] == pytest.approx(0.99) and ref[-1] == 0.0 and ref.sum() == pytest.approx(REF_SUM)
    assert paper[0] == 1.0 and paper[-1] == pytest.approx(0.01) and paper.sum() == pytest.approx(PAPER_SUM)
    with pytest.raises(ValueError, match="protocol"):
        wauc_weights("kitti")


def test_perfect_prediction_is_100():
    rng = np.random.default_rng(0)
    gtf = {n: rng.normal(0, 5, (H, W, 2)).astype(np.float32) for n in range(3)}
    gtm = {0: block(0, 3, 0, W), 1: block(1, 4, 1, 4), 2: block(2, 5, 3, 7)}
    for protocol in ("reference", "paper"):
        r = run([(gtf, gtm, gtf, {1: gtm[1], 2: gtm[2].astype(np.float32)})], protocol)
        assert (r.afq, r.mwauc, r.miou) == (100.0, 100.0, 100.0)
        assert all(f.epe == 0 and f.px1 == 100 for f in r.levels.values())


def test_constant_0p1_px_error():
    """float32(0.1) = 0.10000000149 > delta_2 = 0.1: counted from delta_3 on, under both protocols."""
    gt = {0: flow(), 1: flow(0.0, -1.0)}
    pred = {0: flow(np.float32(0.1)), 1: flow(np.float32(0.1), -1.0)}
    m = {1: block(1, 4, 2, 6)}
    pm = {1: m[1]}
    ref = run([(gt, m, pred, pm)], "reference")
    paper = run([(gt, m, pred, pm)], "paper")
    want_ref = 100 * ref_tail(3) / REF_SUM     # 47.53 / 49.5
    want_paper = 100 * paper_tail(3) / PAPER_SUM  # 48.51 / 50.5
    assert want_ref == pytest.approx(100 * 47.53 / 49.5) and want_paper == pytest.approx(100 * 48.51 / 50.5)
    for n in (0, 1):
        assert ref.levels[n].wauc == pytest.approx(want_ref, abs=1e-9)
        assert paper.levels[n].wauc == pytest.approx(want_paper, abs=1e-9)
    assert ref.mwauc == pytest.approx(want_ref, abs=1e-9) and ref.miou == 100.0
    assert ref.afq == pytest.approx(math.sqrt(want_ref * 100.0), abs=1e-9)
    assert ref.levels[0].epe == pytest.approx(0.1, abs=1e-7) and ref.levels[0].px1 == 100.0


def test_error_exactly_on_a_threshold():
    """e = 0.5 = delta_10: reference '<' counts from i = 11 with w = 1 - i/100; paper '<=' from
    i = 10 with w = 1 - (i-1)/100. e = 5 = delta_100: reference nothing, paper only w_100 = 0.01."""
    for e, ref_first, paper_first in ((0.5, 11, 10), (5.0, 101, 100), (0.25, 6, 5)):
        errors = np.full(10, e)
        assert frame_wauc(errors, "reference") == pytest.approx(ref_tail(ref_first) / REF_SUM, abs=1e-12)
        assert frame_wauc(errors, "paper") == pytest.approx(paper_tail(paper_first) / PAPER_SUM, abs=1e-12)
    assert frame_wauc(np.full(3, 0.5), "reference") == pytest.approx(40.05 / 49.5, abs=1e-12)
    assert frame_wauc(np.full(3, 0.5), "paper") == pytest.approx(41.86 / 50.5, abs=1e-12)
    assert frame_wauc(np.full(3, 5.0), "reference") == 0.0
    assert frame_wauc(np.full(3, 5.0), "paper") == pytest.approx(0.01 / 50.5, abs=1e-15)
    # through the frame API: an M0 error of exactly 0.5 px (exact in float32)
    r = run([({0: flow()}, {}, {0: flow(0.5)}, {})], "reference")
    p = run([({0: flow()}, {}, {0: flow(0.5)}, {})], "paper")
    assert r.mwauc == pytest.approx(100 * 40.05 / 49.5) and p.mwauc == pytest.approx(100 * 41.86 / 50.5)


def test_half_covered_mask():
    """GT object 4x4 with flow (3, 4); the prediction covers its left half (prob 0.7) with the exact
    flow, the right half has prob 0.3 -> flow taken as 0 there, error 5 px = delta_100."""
    gt = {0: flow(1.0), 1: np.where(block(1, 5, 2, 6)[..., None] > 0, flow(3.0, 4.0), 0).astype(np.float32)}
    gm = {0: np.ones((H, W), np.uint32), 1: block(1, 5, 2, 6)}
    pm = {1: (0.7 * block(1, 5, 2, 4, np.float32) + 0.3 * block(1, 5, 4, 6, np.float32)).astype(np.float32)}
    pred = {0: flow(1.0), 1: flow(3.0, 4.0)}      # flow everywhere; only the mask > 0.5 part counts
    r = run([(gt, gm, pred, pm)], "reference")
    lv = r.levels[1]
    assert (lv.tp, lv.fp, lv.fn) == (8, 0, 8) and lv.iou == 50.0
    assert lv.wauc == pytest.approx(50.0) and lv.epe == pytest.approx(2.5)
    assert lv.px5 == 50.0 and lv.px3 == 50.0
    assert r.mwauc == pytest.approx(75.0) and r.miou == pytest.approx(50.0)
    assert r.afq == pytest.approx(math.sqrt(75.0 * 50.0))            # 61.237
    p = run([(gt, gm, pred, pm)], "paper")
    assert p.levels[1].wauc == pytest.approx(100 * (0.5 + 0.5 * 0.01 / 50.5))


def test_false_positives_beyond_the_gt_mask_lower_iou():
    gt = {0: flow(), 1: flow(2.0)}
    gm = {1: block(0, 4, 0, 4)}                  # 16 px
    pm = {1: block(0, 5, 0, 4)}                  # + 4 false positives
    r = run([(gt, gm, gt, pm)])
    assert (r.levels[1].tp, r.levels[1].fp, r.levels[1].fn) == (16, 4, 0)
    assert r.levels[1].iou == pytest.approx(80.0) and r.levels[1].wauc == 100.0


def test_empty_gt_level_with_false_positives_is_not_penalised():
    gt = {0: flow(), 1: flow(2.0)}
    gm = {1: block(0, 3, 0, 3)}
    pred = {0: flow(), 1: flow(2.0), 2: flow(9.0)}
    pm = {1: gm[1], 2: block(3, 6, 3, 8)}        # level 2 is empty in the GT: 15 false positives
    r = run([(gt, gm, pred, pm)])
    assert sorted(r.levels) == [0, 1] and (r.afq, r.mwauc, r.miou) == (100.0, 100.0, 100.0)
    # a level present in one frame: false positives in a frame where it is empty do not count
    gt2 = {0: flow(), 1: flow(2.0), 2: flow(-1.0)}
    gm2 = {1: gm[1], 2: block(4, 6, 0, 2)}
    r2 = run([(gt2, gm2, gt2, gm2), (gt, gm, pred, pm)])
    assert r2.levels[2].frames == 1 and (r2.levels[2].fp, r2.levels[2].iou) == (0, 100.0)
    # an empty GT mask listed explicitly records nothing either
    r3 = run([(gt2, {1: gm[1], 2: np.zeros((H, W), np.uint32)}, pred, pm)])
    assert sorted(r3.levels) == [0, 1]


def test_background_region_differs_between_protocols():
    """M0 has a surface on the top 3 rows; the prediction is 10 px off below it. reference: every
    pixel counts -> WAUC 50; paper: only surface pixels -> 100."""
    surface = block(0, 3, 0, W)
    pred = flow()
    pred[3:] = 10.0
    frame = ({0: flow()}, {0: surface}, {0: pred}, {})
    r, p = run([frame], "reference"), run([frame], "paper")
    assert r.levels[0].wauc == pytest.approx(50.0) and r.levels[0].pixels == H * W
    assert p.levels[0].wauc == 100.0 and p.levels[0].pixels == 3 * W
    assert r.miou is None and r.afq is None           # no object level in the GT


def test_standard_flow_figures_beside():
    gt = {0: flow()}
    full_gt, full_pred = flow(1.0), flow(3.0)      # constant 2 px error
    valid = block(0, 2, 0, W)
    s = frame_sums(gt, {}, gt, {}, gt_full=full_gt, pred_full=full_pred, gt_full_valid=valid)
    r = summarise(s)
    assert r.full.epe == pytest.approx(2.0) and (r.full.px1, r.full.px3, r.full.px5) == (0.0, 100.0, 100.0)
    assert r.full.pixels == H * W and r.full.iou is None and r.mwauc == 100.0   # not part of AFQ
    sp = summarise(frame_sums(gt, {}, gt, {}, gt_full=full_gt, pred_full=full_pred, gt_full_valid=valid,
                              protocol="paper"), protocol="paper")
    assert sp.full.pixels == 2 * W


def test_aggregation_over_frames():
    """WAUC is a mean over frames (not pixel-weighted); IoU pools TP, FP, FN."""
    gt = {0: flow(), 1: flow(6.0)}
    a = (gt, {1: block(0, 2, 0, 2)}, gt, {1: block(0, 2, 0, 2)})                # 4 px, perfect
    bad = {0: flow(), 1: flow(16.0)}
    b = (gt, {1: block(0, 2, 0, 6)}, bad, {1: block(0, 1, 0, 6)})               # 12 px, all > 5 px off
    r = run([a, b])
    lv = r.levels[1]
    assert lv.frames == 2 and lv.wauc == pytest.approx(50.0)
    assert (lv.tp, lv.fp, lv.fn) == (4 + 6, 0, 6) and lv.iou == pytest.approx(100 * 10 / 16)
    # pixels outside the predicted mask count with flow 0: error 6 px there, 10 px inside
    assert lv.epe == pytest.approx((0.0 + (6 * 10 + 6 * 6) / 12) / 2)


def test_weights_renormalised_over_present_levels():
    """Levels 0..4 occur with WAUC 100, 90, 80, 70, 60 and IoU -, 50, 60, 70, 80 (percent)."""
    wauc = [1.0, 0.9, 0.8, 0.7, 0.6]
    iou = [None, (1, 1, 0), (3, 1, 1), (7, 2, 1), (4, 1, 0)]
    total = {n: LevelSums(frames=2, pixels=10, wauc=2 * wauc[n], epe=0.0,
                          **({} if iou[n] is None else dict(zip(("tp", "fp", "fn"), iou[n]))))
             for n in range(5)}
    r = summarise(total)
    w4 = 2 ** -0.5
    mwauc = 100 * (1.0 + 0.9 + 0.8 + 0.7 + w4 * 0.6) / (4 + w4)
    miou = 100 * (0.5 + 0.6 + 0.7 + w4 * 0.8) / (3 + w4)
    assert r.mwauc == pytest.approx(mwauc, abs=1e-9) and r.miou == pytest.approx(miou, abs=1e-9)
    assert r.afq == pytest.approx(math.sqrt(mwauc * miou), abs=1e-9)
    assert r.levels[3].wauc == pytest.approx(70.0) and r.levels[4].weight == pytest.approx(w4)


def test_stacked_arrays_equal_dicts():
    rng = np.random.default_rng(1)
    gtf = rng.normal(0, 2, (3, H, W, 2)).astype(np.float32)
    prf = (gtf + rng.normal(0, 0.5, gtf.shape)).astype(np.float32)
    gm = np.stack([np.ones((H, W)), block(0, 3, 0, 4), block(3, 6, 2, 8)]).astype(np.uint32)
    pm = rng.random((3, H, W)).astype(np.float32)
    a = frame_sums(gtf, gm, prf, pm)
    b = frame_sums({n: gtf[n] for n in range(3)}, {n: gm[n] for n in range(3)},
                   {n: prf[n] for n in range(3)}, {n: pm[n] for n in range(3)})
    assert a == b and set(a) == {0, 1, 2}


def test_bad_arrays_are_errors():
    with pytest.raises(ValueError, match=r"\(H, W, 2\)"):
        frame_sums({0: np.zeros((H, W))}, {}, {0: flow()}, {})
    with pytest.raises(ValueError, match="mask"):
        frame_sums({0: flow(), 1: flow()}, {1: np.ones((2, 2))}, {0: flow()}, {})
    with pytest.raises(ValueError, match="differ in shape"):
        frame_sums({1: flow()}, {1: block(0, 1, 0, 1)}, {1: np.zeros((2, 2, 2), np.float32)}, {})
    with pytest.raises(ValueError, match="beyond M0 .. M7"):
        frame_sums({8: flow()}, {8: block(0, 1, 0, 1)}, {}, {})
    one = ({1: flow()}, {1: block(0, 1, 0, 1)})
    for pred_flows, pred_masks in (({8: flow()}, {}), ({}, {9: block(0, 1, 0, 1)}),
                                   (np.zeros((9, H, W, 2), np.float32), None), ({-1: flow()}, {})):
        with pytest.raises(ValueError, match="predicted .* beyond M0 .. M7"):    # the prediction's levels too
            frame_sums(*one, pred_flows, pred_masks)
    with pytest.raises(ValueError, match="float32 or float64"):               # float16 cannot hold 0.05 px
        frame_sums(*one, {1: flow().astype(np.float16)}, {1: block(0, 1, 0, 1)})
    bad = flow().astype(np.float32)
    bad[0, 0, 1] = np.nan
    with pytest.raises(ValueError, match="predicted flow of level 1: 1 non-finite"):
        frame_sums(*one, {1: bad}, {1: block(0, 1, 0, 1)})
    with pytest.raises(ValueError, match="ground-truth standard flow: 1 non-finite"):
        frame_sums(*one, {}, {}, gt_full=bad, pred_full=flow())
    mask = block(0, 1, 0, 1).astype(np.float32)
    mask[1, 1] = np.inf
    with pytest.raises(ValueError, match="predicted mask of level 1: 1 non-finite"):
        frame_sums(*one, {1: flow()}, {1: mask})
    with pytest.raises(ValueError, match=r"predicted mask of level 1: a float mask is a probability in \[0, 1\]"):
        frame_sums(*one, {1: flow()}, {1: block(0, 1, 0, 1).astype(np.float32) * 4 - 2})
    with pytest.raises(ValueError, match="an integer mask holds 0 and 1 only"):
        frame_sums(*one, {1: flow()}, {1: block(0, 1, 0, 1).astype(np.int64) * 255})


def test_level_sums_of_full_arrays_equal_frame_sums():
    rng = np.random.default_rng(2)
    g, p = rng.normal(0, 2, (H, W, 2)).astype(np.float32), rng.normal(0, 2, (H, W, 2)).astype(np.float32)
    gm, pm = block(0, 4, 0, 5), block(2, 6, 3, 8)
    gi, pi = gm[..., None] > 0, pm[..., None] > 0
    e = endpoint_error(np.where(pi, p, 0), np.where(gi, g, 0))
    want = level_sums(e, gm > 0, gt_mask=gm, pred_mask=pm)
    got = frame_sums({0: g, 1: g}, {1: gm}, {0: g, 1: p}, {1: pm})[1]
    assert (got.tp, got.fp, got.fn) == (want.tp, want.fp, want.fn) == (4, 16, 16)
    assert got.wauc == pytest.approx(want.wauc, abs=1e-15) and got.epe == pytest.approx(want.epe, abs=1e-12)
