"""The mean / near-boundary baselines on small hand-made objects (expected flows written by hand)."""
import numpy as np
import pytest

from asdflow_gt.eval.baselines import LevelMasks, baseline_layers, fill_region, predicted_level_masks
from asdflow_gt.eval.predictions import Prediction

H, W = 8, 12


def scene():
    """Standard flow u = column + 1, v = row (every pixel defined). Level 1: object 1 at rows 1..5,
    cols 1..6, visible in cols 1..3 (cols 4..6 hidden by something in front, e.g. a pole). Object 2
    at rows 1..5, cols 8..10, fully visible, touching nothing. Level 2: object 3 at rows 6..7,
    cols 0..3, never visible."""
    rows, cols = np.mgrid[0:H, 0:W]
    full = np.dstack([cols + 1.0, rows * 1.0]).astype(np.float32)
    lab1 = np.zeros((H, W), np.int64)
    lab1[1:6, 1:7] = 1
    lab1[1:6, 8:11] = 2
    vis1 = lab1 > 0
    vis1[1:6, 4:7] = False
    lab2 = np.zeros((H, W), np.int64)
    lab2[6:8, 0:4] = 1
    levels = {1: LevelMasks(mask=lab1 > 0, visible=vis1, objects=lab1),
              2: LevelMasks(mask=lab2 > 0, visible=np.zeros((H, W), bool), objects=lab2)}
    return full, np.ones((H, W), bool), levels


def test_mean_fills_occluded_part_with_the_mean_visible_flow():
    full, valid, levels = scene()
    flows, masks, unfilled = baseline_layers(full, valid, levels, "mean")
    f1 = flows[1]
    # object 1 visible: cols 1..3 -> u = 2, 3, 4 (mean 3); rows 1..5 -> v mean 3
    np.testing.assert_array_equal(f1[1:6, 4:7], np.broadcast_to([3.0, 3.0], (5, 3, 2)))
    np.testing.assert_array_equal(f1[1:6, 1:4], full[1:6, 1:4])       # visible: the standard flow
    np.testing.assert_array_equal(f1[1:6, 8:11], full[1:6, 8:11])     # object 2 untouched by object 1
    assert np.all(f1[~levels[1].mask] == 0)
    np.testing.assert_array_equal(flows[2], 0)                        # no visible pixel: flow 0 ...
    assert unfilled == [(2, 1, 8)]                                    # ... and recorded
    assert masks[1].dtype == np.uint32 and np.array_equal(masks[1], levels[1].mask)


def test_near_boundary_takes_the_nearest_visible_pixel_of_the_same_object():
    full, valid, levels = scene()
    full[1:6, 8:11] = (50.0, -50.0)          # object 2 is closer to col 7 than col 3 is to col 6
    flows, _, _ = baseline_layers(full, valid, levels, "near-boundary")
    f1 = flows[1]
    for c in (4, 5, 6):                      # nearest visible pixel of object 1: same row, col 3 (u = 4)
        np.testing.assert_array_equal(f1[1:6, c, 0], 4.0)
        np.testing.assert_array_equal(f1[1:6, c, 1], np.arange(1, 6))
    np.testing.assert_array_equal(f1[1:6, 8:11], full[1:6, 8:11])


def test_background_filled_from_the_visible_background():
    full, valid, levels = scene()
    full[1:6, 1:4] = (100.0, 100.0)          # objects' own flow must not leak into M0
    full[1:6, 8:11] = (100.0, 100.0)
    hidden = levels[1].visible               # level 2 has no visible pixel
    flows, _, _ = baseline_layers(full, valid, levels, "mean")
    bg = full[~hidden].astype(np.float64).mean(axis=0)
    np.testing.assert_allclose(flows[0][hidden], np.broadcast_to(bg, (int(hidden.sum()), 2)), rtol=1e-6)
    np.testing.assert_array_equal(flows[0][~hidden], full[~hidden])
    flows, _, _ = baseline_layers(full, valid, levels, "near-boundary")
    # hidden (2, 3): the nearest visible background pixel is (2, 4) (behind the pole), distance 1;
    # hidden (5, 9): (6, 9) (level 2 lies at cols 0..3 only), distance 1; both unique
    np.testing.assert_array_equal(flows[0][2, 3], full[2, 4])
    np.testing.assert_array_equal(flows[0][5, 9], full[6, 9])


def test_only_defined_flow_is_a_source():
    full, valid, levels = scene()
    valid[1:6, 1:3] = False                  # cols 1, 2 of object 1 have no defined flow
    full[~valid] = 0
    flows, _, _ = baseline_layers(full, valid, levels, "mean")
    np.testing.assert_array_equal(flows[1][1:6, 4:7], np.broadcast_to([4.0, 3.0], (5, 3, 2)))


def test_fill_region_matches_brute_force_nearest():
    rng = np.random.default_rng(3)
    f = rng.normal(0, 3, (9, 7, 2)).astype(np.float32)
    src = np.zeros((9, 7), bool)
    src[2, 1] = src[7, 5] = True
    out = fill_region(f, src, np.ones((9, 7), bool), "near-boundary")
    for y in range(9):
        for x in range(7):
            d1, d2 = (y - 2) ** 2 + (x - 1) ** 2, (y - 7) ** 2 + (x - 5) ** 2
            if d1 != d2:
                want = f[2, 1] if d1 < d2 else f[7, 5]
                np.testing.assert_array_equal(out[y, x], want)
    with pytest.raises(ValueError, match="method"):
        fill_region(f, src, src, "median")


def test_predicted_masks_visible_is_mask_minus_lower_levels():
    m1 = np.zeros((H, W), np.float32)
    m1[0:4, 0:4] = 0.9
    m2 = np.zeros((H, W), np.uint32)
    m2[2:6, 2:6] = 1
    m2[7, 10:12] = 1                          # a second component
    pred = Prediction(key="s/c/0", path="x", shape=(H, W), full=None, flows={}, masks={1: m1, 2: m2})
    lv = predicted_level_masks(pred)
    assert lv[1].visible.sum() == 16 and lv[1].objects.max() == 1
    assert lv[2].objects.max() == 2
    assert not lv[2].visible[2:4, 2:4].any() and lv[2].visible[4:6, 4:6].all()
    assert lv[2].visible.sum() == 16 - 4 + 2
