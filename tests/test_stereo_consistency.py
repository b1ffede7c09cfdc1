"""The built-in renderer's stereo pair is consistent (render/consistency.py, stereo check): the
right image sampled at (u - fx * B / z, v) is the left image, and the right depth there is z, on
planar textured patches visible in both views; a wrong baseline fails both."""
from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from asdflow_gt.render.consistency import (MAX_STEREO_PHOTOMETRIC_RATIO, MIN_FRACTION_WITHIN, planar_interior,
                                           sequence_consistency, stereo_baseline, stereo_consistency,
                                           stereo_frame_consistency, stereo_pairs)
from asdflow_gt.render.gl.capture import render_capture
from asdflow_gt.render.scene import (CameraSpec, Material, Rig, Scene, SceneObject, Shape, StaticItem,
                                     Trajectory)
from asdflow_gt.render.scene.rigs import KITTI_BASELINE_M

WRONG_BASELINES = (0.60, 0.48)          # metres, against the rig's 0.54


def _scene() -> Scene:
    """A textured road, a facade seen at 30 degrees (its depth changes along each row) and a car,
    160x90, one camera and its right camera 0.54 m away; clear weather, no camera model."""
    traj = Trajectory.constant((0, 0, 0), 0.0, 4.0, 0.0, 0.1)
    cam = CameraSpec("front", (0.0, 0.0, 1.5), 0.0, -5.0, 60.0, 160, 90)
    road = StaticItem("road", Shape("plane", (60.0, 30.0)), Material("road", (0.5, 0.5, 0.5)), (20.0, 0.0, 0.0))
    wall = StaticItem("building", Shape("building", (1.0, 30.0, 8.0)), Material("facade", (0.7, 0.5, 0.4)),
                      (14.0, 0.0, 0.0), 30.0)
    car = SceneObject(1, "car", Shape("car", (4.5, 1.8, 1.5)), Trajectory.constant((8.0, 1.5, 0.0), 90.0, 1.0, 0.0, 0.1),
                      Material("paint", (0.1, 0.2, 0.6), 2))
    return Scene("stereo", Rig(traj, (cam,), baseline=KITTI_BASELINE_M), background=(road, wall), objects=(car,),
                 n_frames=2, seed=3)


@pytest.fixture(scope="module")
def rendered():
    return render_capture(_scene())


def _remap_mae(rendered, frame: str, baseline: float) -> tuple[float, float, int]:
    """(warped, unwarped) mean absolute RGB error and pixel count, computed apart from the library:
    cv2.remap of the right image, planar patches by 3x3 erosion / dilation of the plane ids, the
    right view's occlusion by a 2x2 maximum of its depth."""
    cap = rendered.capture
    left, right = cap.camera_frame(frame, "front"), cap.camera_frame(frame, "front_right")
    assert left.rgb is not None and right.rgb is not None and not rendered.scene_rgb     # RGB on, no camera model
    ids_l, ids_r = (rendered.surfaces[(frame, c)].astype(np.float32) for c in ("front", "front_right"))
    kernel = np.ones((3, 3), np.uint8)
    flat_l = (cv2.erode(ids_l, kernel) == cv2.dilate(ids_l, kernel)) & (left.depth > 0)
    flat_r = (cv2.erode(ids_r, kernel) == cv2.dilate(ids_r, kernel)) & (right.depth > 0)
    H, W = left.depth.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    z = np.where(left.depth > 0, left.depth, np.inf).astype(np.float32)
    map_x, map_y = u - np.float32(left.intrinsics.K[0, 0] * baseline) / z, v
    nearest = lambda img: cv2.remap(img, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    d_max = cv2.dilate(right.depth.astype(np.float32), np.ones((2, 2), np.uint8), anchor=(0, 0))
    inside = (map_x >= 1) & (map_x <= W - 2)
    visible = z <= nearest(d_max) * (1 + 1e-3) + 1e-3
    same = (nearest(ids_r) == ids_l) & (nearest(flat_r.astype(np.uint8)) == 1)
    sel = flat_l & inside & visible & same
    img_l, img_r = left.rgb.astype(np.float32), right.rgb.astype(np.float32)
    warped = cv2.remap(img_r, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return (float(np.abs(warped - img_l)[sel].mean()), float(np.abs(img_r - img_l)[sel].mean()), int(sel.sum()))


def test_pairs_and_baseline_of_the_rig(rendered):
    cap = rendered.capture
    assert stereo_pairs(cap.info.cameras) == [("front", "front_right")]
    assert stereo_pairs(["a", "b_right", "a_right", "c"]) == [("a", "a_right")]
    wc = cap.poses("000001").world_from_camera
    assert stereo_baseline(wc["front"], wc["front_right"]) == pytest.approx(KITTI_BASELINE_M, abs=1e-9)
    with pytest.raises(ValueError, match="not a rectified stereo pair"):      # the cameras swapped: B < 0
        stereo_baseline(wc["front_right"], wc["front"])
    turned = wc["front_right"].copy()
    turned[:3, :3] = turned[:3, :3] @ cv2.Rodrigues(np.array([0.0, 0.01, 0.0]))[0]
    with pytest.raises(ValueError, match="not a rectified stereo pair"):
        stereo_baseline(wc["front"], turned)


def test_a_pair_of_other_intrinsics_is_refused(rendered):
    cap = rendered.capture
    left, right = cap.camera_frame("000000", "front"), cap.camera_frame("000000", "front_right")
    K = right.intrinsics.K.copy()
    K[0, 0] *= 1.01
    other = dataclasses.replace(right, intrinsics=dataclasses.replace(right.intrinsics, K=K))
    surfaces = rendered.surfaces[("000000", "front")], rendered.surfaces[("000000", "front_right")]
    assert stereo_frame_consistency(left, right, *surfaces, KITTI_BASELINE_M)["compared"] > 0
    with pytest.raises(ValueError, match="differ in intrinsics"):
        stereo_frame_consistency(left, other, *surfaces, KITTI_BASELINE_M)


def test_planar_interior_is_the_3x3_same_plane_test():
    ids = np.ones((5, 6), np.int64)
    ids[:, 4:] = 2
    ids[0, 0] = 0
    want = np.zeros((5, 6), bool)
    want[1:4, 2] = True        # not: the border, (1, 1) beside the no-surface pixel, columns 3 and 4 (the seam)
    want[2:4, 1] = True
    assert np.array_equal(planar_interior(ids), want)


def test_the_right_image_warped_by_the_disparity_is_the_left_one(rendered):
    report = stereo_consistency(rendered)
    c = report["sequence"]
    assert [row["key"] for row in report["frames"]] == ["front/000000", "front/000001"]
    assert c["compared_pixels"] >= 0.8 * c["planar_pixels"] > 10_000
    assert c["depth_ok"] and c["fraction_within_1e-3"] == 1.0 and c["p99_rel_error"] < 1e-4
    p = c["photometric"]
    assert c["photometric_ok"] and p["ratio"] <= MAX_STEREO_PHOTOMETRIC_RATIO and p["warped_mae"] < 1.5
    # the same figure computed with cv2.remap, apart from the library's code
    for frame in ("000000", "000001"):
        warped, unwarped, n = _remap_mae(rendered, frame, KITTI_BASELINE_M)
        assert n > 5000 and warped < 1.5 and warped <= MAX_STEREO_PHOTOMETRIC_RATIO * unwarped, (frame, warped, unwarped)
    # the renderer's consistency report carries it beside the frame-to-frame figures
    assert sequence_consistency(rendered, [])["stereo"] == report


@pytest.mark.parametrize("baseline", WRONG_BASELINES)
def test_a_wrong_baseline_fails(rendered, baseline):
    good = stereo_consistency(rendered)["sequence"]
    c = stereo_consistency(rendered, baseline=baseline)["sequence"]
    assert not c["depth_ok"] and c["fraction_within_1e-3"] < MIN_FRACTION_WITHIN
    assert not c["photometric_ok"] and c["photometric"]["warped_mae"] > 2.5 * good["photometric"]["warped_mae"]
    warped_good, _, _ = _remap_mae(rendered, "000000", KITTI_BASELINE_M)
    warped_bad, unwarped_bad, _ = _remap_mae(rendered, "000000", baseline)
    assert warped_bad > 2.5 * warped_good and warped_bad > MAX_STEREO_PHOTOMETRIC_RATIO * unwarped_bad
