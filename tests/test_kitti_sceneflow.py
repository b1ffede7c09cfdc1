"""The kitti-sceneflow export and `evaluate --task sceneflow`: a stereo pair of the analytic street
(exact ray casting), the export read back with KITTI's encodings against the samples' EXR and an
independent computation of disparity and visibility in the right view, the calibration as RAFT-3D
reads it, and KITTI's devkit scores: 0 for the ground truth, a disparity offset's rate by hand."""
from __future__ import annotations

import csv
import dataclasses
import shutil

import cv2
import numpy as np
import pytest

from asdflow_gt.analytic import AnalyticCapture, cast, default_scene
from asdflow_gt.cli import main
from asdflow_gt.dataset.kitti import read_kitti_flow
from asdflow_gt.dataset.kitti_sceneflow import encode_disparity, read_disparity
from asdflow_gt.eval.sceneflow import evaluate_sceneflow, interpolate_background
from asdflow_gt.pipeline import run_capture
from asdflow_gt.sample import read_sample

B = 0.54


def stereo_scene():
    scene = default_scene(64, 40, 3)
    shift = np.eye(4)
    shift[0, 3] = B
    cams = {"front": scene.cameras["front"], "front_right": scene.cameras["front"]}
    poses = {"front": scene.camera_poses["front"], "front_right": tuple(p @ shift for p in scene.camera_poses["front"])}
    return dataclasses.replace(scene, cameras=cams, camera_poses=poses)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("sf")
    scene = stereo_scene()
    run_capture(AnalyticCapture(scene, seed=0), root / "samples", direction="both")
    assert main(["export", str(root / "samples"), "--format", "kitti-sceneflow", "--out", str(root / "kitti"),
                 "--missing-rgb", "grey"]) == 0
    return scene, root


def test_the_export_reads_back_as_the_samples_to_kittis_quantisation(exported):
    scene, root = exported
    train = root / "kitti" / "training"
    K = scene.cameras["front"].K
    fB = K[0, 0] * B
    names = sorted(p.name for p in (train / "disp_occ_0").iterdir())
    assert names == ["000000_10.png", "000001_10.png"]          # both pairs (backward samples give t+1)
    for n, frame in enumerate(("000000", "000001")):
        s = read_sample(root / "samples" / "analytic_0000" / "front" / f"{frame}.flow.exr")
        f = f"{n:06d}_10.png"
        d0, v0 = read_disparity(train / "disp_occ_0" / f)
        z = s.channels["full.depth"]
        assert np.array_equal(v0, z > 0)
        assert np.abs(d0[v0] - fB / z[v0]).max() <= 0.5 / 256 + 1e-6
        d1, v1 = read_disparity(train / "disp_occ_1" / f)
        z1 = s.channels["full.depth1"]
        assert np.array_equal(v1, (s.channels["full.valid"] > 0) & (z1 > 0))
        assert np.abs(d1[v1] - fB / z1[v1]).max() <= 0.5 / 256 + 1e-6
        flow, fv = read_kitti_flow(train / "flow_occ" / f)
        assert np.array_equal(fv, s.channels["full.valid"] > 0)
        assert np.abs(flow[fv] - s.flow("full")[fv]).max() <= 0.5 / 64 + 1e-6
        # noc at t: seen in the right view, by the right camera's own ray cast
        _, n0 = read_disparity(train / "disp_noc_0" / f)
        assert (n0 <= v0).all() and n0.sum() > 0.5 * v0.sum()
        # the right camera's own ray cast at the match u - f B / z: seen where the point is not
        # beyond the farthest of the four depths around it (the flow's rule), hidden elsewhere
        bg, objs = cast(scene, "front_right", n)
        zr = np.min([bg, *objs.values()], axis=0).astype(np.float32).astype(np.float64)   # its full depth
        vs, us = np.nonzero(v0)
        ur = us - fB / z[vs, us].astype(np.float64)
        inside = (ur >= -0.5) & (ur < 63.5)
        x0 = np.clip(np.floor(ur).astype(int), 0, 63)
        far = np.max([zr[np.clip(vs + dv, 0, 39), np.clip(x0 + du, 0, 63)] for du in (0, 1) for dv in (0, 1)], axis=0)
        seen = inside & (z[vs, us] <= far * 1.001 + 1e-3)
        assert np.mean(seen == n0[vs, us]) > 0.999 and (~seen).sum() > 10
        near = np.abs(zr[vs, np.clip(np.rint(ur).astype(int), 0, 63)] - z[vs, us]) < 0.05 * z[vs, us]
        assert near[seen].mean() > 0.95        # mostly the very surface there
        _, n1 = read_disparity(train / "disp_noc_1" / f)
        assert (n1 <= (v1 & (s.channels["full.noc"] > 0))).all()
        # the levels: M{k}.depth where the level has a surface
        for k in s.levels:
            dk, vk = read_disparity(train / f"disp_occ_0_M{k}" / f)
            zk = s.channels[f"M{k}.depth"]
            assert np.array_equal(vk, (s.channels[f"M{k}.mask"] > 0) & (zk > 0))
            assert np.abs(dk[vk] - fB / zk[vk]).max() <= 0.5 / 256 + 1e-6
        dense, dv = read_disparity(train / "disp_dense" / f"{n:06d}_11.png")
        bg, objs = cast(scene, "front", n + 1)                # the ray cast's full depth of frame t+1
        z_next = np.min([bg, *objs.values()], axis=0)
        assert np.array_equal(dv, np.isfinite(z_next))
        assert np.abs(dense[dv] - fB / z_next[dv]).max() <= 0.5 / 256 + 1e-5


def test_the_right_camera_is_named_as_the_rigs_name_it():
    from asdflow_gt.dataset.kitti_sceneflow import RIGHT_SUFFIX
    from asdflow_gt.render.scene.rigs import RIGHT_SUFFIX as RIG_SUFFIX
    assert RIGHT_SUFFIX == RIG_SUFFIX


def test_the_calibration_reads_as_raft3d_reads_it(exported):
    scene, root = exported
    K = scene.cameras["front"].K
    with open(root / "kitti" / "training" / "calib_cam_to_cam" / "000000.txt") as fh:
        rows = {r[0]: r[1:] for r in csv.reader(fh, delimiter=" ")}          # RAFT-3D's reader
    rows = {k: np.array(v, np.float32) for k, v in rows.items() if k in ("K_02:", "P_rect_02:", "P_rect_03:")}
    np.testing.assert_allclose(rows["K_02:"].reshape(3, 3), K, rtol=1e-6)
    P2, P3 = rows["P_rect_02:"].reshape(3, 4), rows["P_rect_03:"].reshape(3, 4)
    assert P2[0, 0] == pytest.approx(K[0, 0], rel=1e-6)
    assert (P2[0, 3] - P3[0, 3]) / P3[0, 0] == pytest.approx(B, rel=1e-6)       # the baseline tools compute


def write_pred(src, dst, scale: float = 1.0):
    """A prediction folder: the ground truth, disparity at t times ``scale``."""
    train = src / "training"
    for name, gt in (("disp_0", "disp_occ_0"), ("disp_1", "disp_occ_1"), ("flow", "flow_occ")):
        shutil.copytree(train / gt, dst / name)
    if scale != 1.0:
        for p in sorted((dst / "disp_0").iterdir()):
            d, v = read_disparity(p)
            cv2.imwrite(str(p), encode_disparity(d * scale, v)[0])
    for k in range(8):
        for name, gt in (("disp_0", "disp_occ_0"), ("disp_1", "disp_occ_1"), ("flow", "flow_occ")):
            shutil.copytree(train / f"{gt}_M{k}", dst / f"{name}_M{k}")


def test_ground_truth_scores_zero_and_an_offset_scores_what_it_should(exported, tmp_path, capsys):
    _, root = exported
    gt = root / "kitti"
    write_pred(gt, tmp_path / "same")
    report = evaluate_sceneflow(gt, tmp_path / "same")
    for m in ("occ", "noc"):
        for f in ("D1", "D2", "Fl", "SF"):
            assert report[m][f]["all"] == 0 and report[m][f]["pixels"] > 0
    assert any(row["hidden_pixels"] > 0 and row["SF"] == 0 for row in report["levels"].values())
    # twice the disparity at t: wrong by d px and by 100 %, an outlier where the true d is above 3 px
    write_pred(gt, tmp_path / "off", scale=2.0)
    report = evaluate_sceneflow(gt, tmp_path / "off")
    err = pix = 0
    for p in sorted((gt / "training" / "disp_occ_0").iterdir()):
        d, v = read_disparity(p)
        err += int((v & (d > 3)).sum())
        pix += int(v.sum())
    assert 0 < err < pix and report["occ"]["D1"]["all"] == pytest.approx(err / pix, abs=1e-12)
    assert report["occ"]["D2"]["all"] == 0 and report["occ"]["Fl"]["all"] == 0
    assert report["occ"]["SF"]["all"] > 0
    assert main(["evaluate", "--task", "sceneflow", "--gt", str(gt), "--pred", str(tmp_path / "off")]) == 0
    assert "D1-all" in capsys.readouterr().out
    small = np.zeros((8, 8, 3), np.uint16)              # a flow of the wrong size: refused from its header
    cv2.imwrite(str(tmp_path / "off" / "flow" / "000000_10.png"), small)
    assert main(["evaluate", "--task", "sceneflow", "--gt", str(gt), "--pred", str(tmp_path / "off")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "000000_10.png" in err[0] and "(8, 8)" in err[0]
    (tmp_path / "off" / "flow" / "000001_10.png").unlink()
    shutil.copy(gt / "training" / "flow_occ" / "000000_10.png", tmp_path / "off" / "flow" / "000000_10.png")
    assert main(["evaluate", "--task", "sceneflow", "--gt", str(gt), "--pred", str(tmp_path / "off")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "000001_10.png" in err[0]


def test_interpolate_background_is_the_devkits():
    v = np.array([[-1, 5, -1, -1, 3, -1], [-1, -1, -1, -1, -1, -1], [2, -1, 7, -1, -1, -1]], np.float32)
    filled, ok = interpolate_background(v, v >= 0)
    # row 0: the gap between 5 and 3 takes 3, the ends are extended; row 2 likewise; row 1 has
    # nothing valid and lies between valid rows: the columns extend only their ends, so it stays
    assert filled[0].tolist() == [5, 5, 3, 3, 3, 3]
    assert filled[2].tolist() == [2, 2, 7, 7, 7, 7]
    assert filled[1].tolist() == [-1] * 6 and not ok[1].any() and ok[[0, 2]].all()
    top = interpolate_background(v[1:], v[1:] >= 0)[0]           # an invalid first row takes the one below
    assert top[0].tolist() == [2, 2, 7, 7, 7, 7]


def test_the_static_world_baseline_is_exact_on_the_background(exported, tmp_path, capsys):
    _, root = exported
    gt = root / "kitti"
    assert main(["baseline", "static-world", "--data", str(gt), "--out", str(tmp_path / "sw")]) == 0
    assert "2 pairs" in capsys.readouterr().out
    report = evaluate_sceneflow(gt, tmp_path / "sw")
    assert report["occ"]["D1"]["all"] == 0 and report["noc"]["SF"]["bg"] == 0
    assert set(report["levels"]) == {f"M{k}" for k in range(8)}
    # the moving participants' disparity at t+1 is the part the baseline does not know
    train = gt / "training"
    obj = cv2.imread(str(train / "obj_map" / "000000_10.png"), cv2.IMREAD_UNCHANGED) > 0
    d1_gt, v1 = read_disparity(train / "disp_occ_1" / "000000_10.png")
    d1_sw, w1 = read_disparity(tmp_path / "sw" / "disp_1" / "000000_10.png")
    both = v1 & w1
    assert np.abs(d1_sw - d1_gt)[both & ~obj].max() < 0.02
    assert np.abs(d1_sw - d1_gt)[both & obj].max() > 0.1
    assert main(["baseline", "static-world", "--data", str(gt), "--out", str(tmp_path / "x"), "--masks", "gt"]) == 2
    capsys.readouterr()
    broken = tmp_path / "broken"
    shutil.copytree(gt, broken)
    (broken / "training" / "ego_motion" / "000001.txt").unlink()
    assert main(["baseline", "static-world", "--data", str(broken), "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "000001.txt" in err[0] and not (tmp_path / "y").exists()
