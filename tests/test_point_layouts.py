"""Point tracks in other trackers' layouts (``point-tracks --format``): each layout's files and
keys, read back as its consumer's code reads them, equal tracks.npz after the layout's transform
(raster pixels where the layout is raster); the bytes are deterministic."""
from __future__ import annotations

import os
import pickle

import cv2
import numpy as np
import pytest

from asdflow_gt.capture import DirectoryCapture
from asdflow_gt.cli import main
from asdflow_gt.points import RASTER_OFFSET, read_tracks
from asdflow_gt.points.layouts import LAYOUTS, POINTODYSSEY_DEPTH_SCALE, write_layout

CAMERA = "back"
NAME = f"analytic_0000_{CAMERA}"


@pytest.fixture(scope="module")
def outs(capture_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("layouts")
    for layout in LAYOUTS:
        args = ["point-tracks", str(capture_dir), "--out", str(root / layout), "--n", "32", "--cameras", CAMERA]
        assert main(args + ["--format", layout]) == 0
    return root


@pytest.fixture(scope="module")
def ctx(capture_dir, outs):
    """The tracks (from tracks.npz), the capture, our K and (W, H)."""
    tr = read_tracks(outs / "ours" / "analytic_0000" / CAMERA / "tracks.npz")
    cap = DirectoryCapture(capture_dir)
    h, w = cap.info.cameras[CAMERA].shape
    return tr, cap, np.asarray(cap.info.cameras[CAMERA].K, np.float64), (w, h)


def finite_or_zero(a):
    return np.where(np.isnan(a).any(axis=-1, keepdims=True), 0, a)


def test_tapvid_pickle_reads_as_tapnets_davis_reader_does(outs, ctx):
    tr, _, _, (w, h) = ctx
    with open(outs / "tapvid" / "tapvid.pkl", "rb") as f:
        data = pickle.load(f)
    assert list(data) == [NAME]
    entry = data[NAME]
    video, points, occluded = entry["video"], entry["points"], entry["occluded"]
    assert video.dtype == np.uint8 and video.shape == (tr.n_frames, h, w, 3) and (video == 128).all()
    assert points.dtype == np.float32 and points.shape == (tr.n_tracks, tr.n_frames, 2)
    assert occluded.dtype == bool and np.array_equal(occluded, tr.occluded)
    assert np.isfinite(points).all()
    pixels = points * np.array([video.shape[2], video.shape[1]])           # tapnet: points * (W, H)
    np.testing.assert_allclose(pixels, finite_or_zero(tr.target_points), atol=1e-4)
    assert occluded[np.isnan(tr.target_points).any(axis=-1)].all()
    t = tr.query_points[:, 0].astype(int)                                   # raster: pixel centres at k + 0.5
    at_query = pixels[np.arange(tr.n_tracks), t] - RASTER_OFFSET
    np.testing.assert_allclose(at_query, np.round(at_query), atol=1e-3)


def test_tapvid3d_archive_has_tapnets_keys_and_projects_to_the_raster_tracks(outs, ctx):
    tr, cap, K, (w, h) = ctx
    with np.load(outs / "tapvid3d" / f"{NAME}.npz", allow_pickle=True) as npz:
        d = {k: npz[k] for k in npz.files}
    T, N = tr.n_frames, tr.n_tracks
    assert sorted(d) == sorted(["images_jpeg_bytes", "fx_fy_cx_cy", "tracks_XYZ", "visibility", "queries_xyt",
                                "extrinsics_w2c"])
    frames = [cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR) for b in d["images_jpeg_bytes"]]
    assert len(frames) == T and all(f.shape == (h, w, 3) for f in frames)
    fx, fy, cx, cy = d["fx_fy_cx_cy"].tolist()
    assert (fx, fy, cx, cy) == pytest.approx((K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5))
    xyz = d["tracks_XYZ"]
    assert xyz.shape == (T, N, 3) and xyz.dtype == np.float32
    np.testing.assert_allclose(xyz, finite_or_zero(tr.points_3d).transpose(1, 0, 2))
    assert d["visibility"].dtype == bool and np.array_equal(d["visibility"], ~tr.occluded.T)
    q = d["queries_xyt"]
    assert q.shape == (N, 3) and q.dtype == np.float32
    assert np.array_equal(q, tr.query_points[:, [2, 1, 0]])
    assert d["visibility"][q[:, 2].astype(int), np.arange(N)].all()
    front = np.isfinite(tr.target_points[..., 0]).T & (xyz[..., 2] > 0)
    z = np.where(front, xyz[..., 2], 1)
    uv = np.stack([fx * xyz[..., 0] / z + cx, fy * xyz[..., 1] / z + cy], axis=-1)
    np.testing.assert_allclose(uv[front], tr.target_points.transpose(1, 0, 2)[front], atol=2e-3)
    w2c = d["extrinsics_w2c"]
    assert w2c.shape == (T, 4, 4) and w2c.dtype == np.float32
    for t, frame in enumerate(tr.frames):
        np.testing.assert_allclose(w2c[t] @ cap.poses(frame).world_from_camera[CAMERA], np.eye(4), atol=1e-5)


def test_pointodyssey_folder_reprojects_and_decodes_as_its_readers_do(outs, ctx):
    tr, cap, K, (w, h) = ctx
    folder = outs / "pointodyssey" / NAME
    with np.load(folder / "anno.npz") as npz:
        d = {k: npz[k] for k in npz.files}
    T, N = tr.n_frames, tr.n_tracks
    shapes = {"trajs_2d": (T, N, 2), "trajs_3d": (T, N, 3), "visibs": (T, N), "valids": (T, N), "visibilities": (T, N),
              "intrinsics": (T, 3, 3), "extrinsics": (T, 4, 4)}
    assert {k: d[k].shape for k in d} == shapes
    np.testing.assert_allclose(d["trajs_2d"], finite_or_zero(tr.target_points).transpose(1, 0, 2))
    assert np.array_equal(d["visibs"], ~tr.occluded.T)
    assert np.array_equal(d["valids"], (np.isfinite(tr.target_points[..., 0]) & ~tr.behind_camera).T)
    assert np.allclose(d["intrinsics"][:, 0, 2], K[0, 2] + 0.5) and np.allclose(d["intrinsics"][:, 1, 2], K[1, 2] + 0.5)
    for t, frame in enumerate(tr.frames):
        cam = d["trajs_3d"][t] @ d["extrinsics"][t][:3, :3].T + d["extrinsics"][t][:3, 3]   # world -> camera
        ok = d["valids"][t]
        np.testing.assert_allclose(cam[ok], tr.points_3d[ok, t], atol=1e-4)
        pix = cam @ d["intrinsics"][t].T
        np.testing.assert_allclose(pix[ok, :2] / pix[ok, 2:], d["trajs_2d"][t][ok], atol=2e-3)
        rgb = cv2.imread(str(folder / "rgbs" / f"rgb_{t:05d}.jpg"))
        assert rgb.shape == (h, w, 3)
        depth16 = cv2.imread(str(folder / "depths" / f"depth_{t:05d}.png"), cv2.IMREAD_ANYDEPTH)
        assert depth16.dtype == np.uint16
        z = cap.camera_frame(frame, CAMERA).depth
        np.testing.assert_allclose(depth16.astype(np.float32) / 65535.0 * 1000.0, z,
                                   atol=0.5 / POINTODYSSEY_DEPTH_SCALE + 1e-6)
    # both flags in one, as PIPs++'s full-sequence reader takes them: 1 seen, 0 hidden, 2 not valid
    vis = d["visibilities"]
    assert vis.dtype == np.uint8 and np.array_equal(vis < 2, d["valids"]) and np.array_equal(vis == 1, d["visibs"] & d["valids"])
    with np.load(folder / "info.npz") as info:
        assert tuple(info["trajs_3d"]) == (T, N, 3)
    mask = cv2.imread(str(folder / "masks" / "mask_00000.png"), cv2.IMREAD_UNCHANGED)
    inst = cap.camera_frame(tr.frames[0], CAMERA).instance
    assert mask.dtype == np.uint8 and mask.min() >= 1 and np.array_equal(mask == 1, inst == 0)


def test_cotracker_folder_reads_as_its_kubric_dataset_does(outs, ctx):
    tr, _, _, (w, h) = ctx
    folder = outs / "cotracker"
    assert sorted(os.listdir(folder)) == [NAME]
    seq = folder / NAME
    names = sorted(os.listdir(seq / "frames"))
    assert names == [f"{t:03d}.png" for t in range(tr.n_frames)]
    rgbs = np.stack([cv2.imread(str(seq / "frames" / n)) for n in names])
    assert rgbs.shape == (tr.n_frames, h, w, 3)
    annot = np.load(seq / f"{NAME}.npy", allow_pickle=True).item()
    coords, vis = annot["coords"], annot["visibility"]
    assert coords.dtype == np.float32 and coords.shape == (tr.n_tracks, tr.n_frames, 2)
    np.testing.assert_allclose(coords, finite_or_zero(tr.target_points))
    visible = np.transpose(np.logical_not(vis), (1, 0))                     # CoTracker's reader
    assert np.array_equal(visible, ~tr.occluded.T)


def test_every_layout_is_deterministic(ctx, tmp_path):
    tr, cap, _, _ = ctx

    def files(root):
        return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
    for layout in LAYOUTS[1:]:
        a, b = tmp_path / layout / "a", tmp_path / layout / "b"
        write_layout(layout, cap, [tr], a)
        write_layout(layout, cap, [tr], b)
        assert files(a) and files(a) == files(b), layout


def test_pointodyssey_normals_of_a_tilted_plane():
    from asdflow_gt.points.layouts import pointodyssey_normals
    K = np.array([[40.0, 0, 16], [0, 40.0, 12], [0, 0, 1]])
    n_true = np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])     # faces the camera
    vs, us = np.mgrid[0:24, 0:32].astype(np.float64)
    rays = np.stack([(us - 16) / 40, (vs - 12) / 40, np.ones_like(us)], axis=-1)
    depth = (-6.0 / (rays @ n_true)).astype(np.float32)              # the plane n . X = 6
    depth[:3, :3] = 0
    enc = pointodyssey_normals(depth, K)
    got = enc[5:-1, 5:-1].astype(np.float64) / 127.5 - 1
    assert np.abs(got - n_true).max() < 0.01
    assert (enc[:3, :3] == 0).all()
