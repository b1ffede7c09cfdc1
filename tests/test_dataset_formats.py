"""KITTI PNG and .flo readers/writers: the real files in ../shared/external, round trips, clamping."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from asdflow_gt.dataset.flo import read_flo, write_flo
from asdflow_gt.dataset.kitti import MAX_FLOW, MIN_FLOW, decode, encode, read_kitti_flow, write_kitti_flow
from asdflow_gt.errors import InputError

from dataset_helpers import EXTERNAL

K15 = EXTERNAL / "kitti" / "KittiSceneFlow_kitti2015" / "training"
K12 = EXTERNAL / "kitti" / "PRSM_kitti2012" / "training"
needs_external = pytest.mark.skipif(not EXTERNAL.is_dir(), reason=f"real flow files not found at {EXTERNAL}")


@needs_external
@pytest.mark.parametrize("scene, fraction", [("000002", 0.2157), ("000003", 0.2031), ("000007", 0.2348)])
def test_kitti2015_valid_fractions(scene, fraction):
    flow, valid = read_kitti_flow(K15 / "flow_occ" / f"{scene}_10.png")
    assert flow.shape == (375, 1242, 2) and flow.dtype == np.float32
    assert valid.mean() == pytest.approx(fraction, abs=5e-5)
    assert not flow[~valid].any()
    raw = cv2.imread(str(K15 / "flow_occ" / f"{scene}_10.png"), cv2.IMREAD_UNCHANGED)
    assert set(np.unique(raw[..., 0]).tolist()) == {0, 1}                 # B (OpenCV's channel 0): 0/1 only
    assert (raw[..., 1:][raw[..., 0] == 0] == 32768).all()               # invalid pixels store R = G = 2^15
    noc_flow, noc = read_kitti_flow(K15 / "flow_noc" / f"{scene}_10.png")
    assert not (noc & ~valid).any()                                       # noc within occ
    assert np.array_equal(noc_flow[noc], flow[noc])                       # 2015: values agree


@needs_external
def test_kitti2015_u_range_and_channel_order():
    flow, valid = read_kitti_flow(K15 / "flow_occ" / "000007_10.png")
    assert flow[valid, 0].min() == pytest.approx(-82.22, abs=0.01)
    assert flow[valid, 0].max() == pytest.approx(101.75, abs=0.01)
    # warping frame 11 onto frame 10 with (R -> u, G -> v) lowers the photometric error
    flow, valid = read_kitti_flow(K15 / "flow_occ" / "000002_10.png")
    i0 = cv2.imread(str(K15 / "image_2" / "000002_10.png")).astype(np.float32)
    i1 = cv2.imread(str(K15 / "image_2" / "000002_11.png")).astype(np.float32)
    h, w = valid.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)

    def err(u, v):
        warped = cv2.remap(i1, xs + u, ys + v, cv2.INTER_LINEAR)
        return float(np.abs(warped - i0).mean(axis=-1)[valid].mean())
    right, swapped, none = err(flow[..., 0], flow[..., 1]), err(flow[..., 1], flow[..., 0]), err(0 * xs, 0 * ys)
    assert right < 0.6 * none and right < 0.6 * swapped     # measured 11.4 vs 21.4 unwarped


@needs_external
def test_kitti_other_real_files_round_trip(tmp_path):
    files = sorted((K12 / "flow_occ").glob("*.png")) + [EXTERNAL / "kitti" / "mmflow_sparse_flow.png",
                                                        EXTERNAL / "kitti" / "motion-rcnn_devkit" / "flow_gt.png"]
    assert len(files) >= 7
    for f in files:
        flow, valid = read_kitti_flow(f)
        assert 0 < valid.mean() < 1
        assert write_kitti_flow(tmp_path / "x.png", flow, valid) == 0
        back, bvalid = read_kitti_flow(tmp_path / "x.png")
        assert np.array_equal(bvalid, valid) and np.array_equal(back, flow)   # exact: same 1/64 grid
    assert read_kitti_flow(EXTERNAL / "kitti" / "mmflow_sparse_flow.png")[1].sum() == 39


@needs_external
def test_flo_real_files(tmp_path):
    flow, valid = read_flo(EXTERNAL / "flo" / "OpticalFlowToolkit" / "flow_gt.flo")
    assert flow.shape == (388, 584, 2)
    assert int((~valid).sum()) == 3622 and not flow[~valid].any()
    raw = np.fromfile(EXTERNAL / "flo" / "OpticalFlowToolkit" / "flow_gt.flo", "<f4")[3:].reshape(388, 584, 2)
    assert np.allclose(raw[~valid], 1.6666668e9)
    for i in range(1, 6):
        f, v = read_flo(EXTERNAL / "flo" / "flowiz" / f"frame_000{i}.flo")
        assert f.shape == (436, 1024, 2) and v.all()
        write_flo(tmp_path / "s.flo", f, v)
        assert (tmp_path / "s.flo").read_bytes() == (EXTERNAL / "flo" / "flowiz" / f"frame_000{i}.flo").read_bytes()
    write_flo(tmp_path / "m.flo", flow, valid)
    back, bvalid = read_flo(tmp_path / "m.flo")
    assert np.array_equal(bvalid, valid) and np.array_equal(back, flow)
    assert np.all(np.fromfile(tmp_path / "m.flo", "<f4")[3:].reshape(388, 584, 2)[~valid] == np.float32(1e10))


def test_kitti_encode_round_trip_and_clamping():
    rng = np.random.default_rng(0)
    flow = rng.uniform(-600, 600, (20, 30, 2)).astype(np.float32)
    valid = rng.random((20, 30)) > 0.3
    rgb, clamped = encode(flow, valid)
    beyond = valid & ((flow < MIN_FLOW) | (flow > MAX_FLOW)).any(-1)
    assert clamped == int(beyond.sum()) > 0
    back, bvalid = decode(rgb)
    assert np.array_equal(bvalid, valid)
    inside = valid & ~beyond
    assert np.abs(back[inside] - flow[inside]).max() <= 1 / 128 + 1e-6
    comp = valid[..., None] & ((flow < MIN_FLOW) | (flow > MAX_FLOW))
    assert np.array_equal(back[comp], np.clip(flow[comp], MIN_FLOW, MAX_FLOW))   # clamped to the edge
    assert (rgb[~valid] == 0).all()                                        # devkit writer: invalid = 0, 0, 0


def test_readers_name_bad_files(tmp_path):
    (tmp_path / "a.flo").write_bytes(b"PIEH" + b"\0" * 10)
    with pytest.raises(InputError, match="a.flo"):
        read_flo(tmp_path / "a.flo")
    cv2.imwrite(str(tmp_path / "b.png"), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(InputError, match="16-bit"):
        read_kitti_flow(tmp_path / "b.png")
    with pytest.raises(InputError, match="missing"):
        read_kitti_flow(tmp_path / "c.png")
