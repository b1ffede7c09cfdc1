"""Amodal point tracks: positions against the analytic scene's closed-form flow and transforms,
visibility against the rendered instance ids, the raster convention, determinism, the file and
the command."""
from __future__ import annotations

import numpy as np
import pytest

from asdflow_gt.analytic import cast, closed_form_flow
from asdflow_gt.capture import DirectoryCapture
from asdflow_gt.cli import main
from asdflow_gt.errors import InputError
from asdflow_gt.geometry import invert_pose, transform_points, unproject
from asdflow_gt.points import (RASTER_OFFSET, point_tracks, read_tracks, tracks_bytes, tracks_path,
                               write_tracks)

CAMERAS = ("front", "back")


@pytest.fixture(scope="module")
def tracks(small_capture):
    return {c: point_tracks(small_capture, c, n=400, seed=3) for c in CAMERAS}


def query_pixels(tr):
    """Our (u, v) integer pixel of every query, and its frame."""
    t = tr.query_points[:, 0].astype(int)
    v = tr.query_points[:, 1] - RASTER_OFFSET
    u = tr.query_points[:, 2] - RASTER_OFFSET
    assert np.array_equal(u, np.round(u)) and np.array_equal(v, np.round(v))
    return t, u.astype(int), v.astype(int)


@pytest.mark.parametrize("camera", CAMERAS)
def test_positions_are_the_query_pixel_plus_the_closed_form_flow(small_capture, tracks, camera):
    scene, tr = small_capture.scene, tracks[camera]
    t, u, v = query_pixels(tr)
    assert (t == 0).all() and not tr.approximate.any()
    checked = 0
    for t1 in range(1, tr.n_frames):
        for sid in np.unique(tr.instance_id).tolist():
            m = tr.instance_id == sid
            flow, hit, _ = closed_form_flow(scene, camera, 0, t1, None if sid == 0 else sid)
            assert hit[v[m], u[m]].all()
            want = np.stack([u[m], v[m]], axis=1) + flow[v[m], u[m]] + RASTER_OFFSET
            got = tr.target_points[m, t1].astype(np.float64)
            front = ~tr.behind_camera[m, t1]
            assert np.array_equal(np.isnan(got[front]), np.isnan(want[front]))
            ok = front & np.isfinite(want[:, 0])
            assert np.abs(got[ok] - want[ok]).max(initial=0) < 1e-3
            checked += int(ok.sum())
    assert checked > 300


@pytest.mark.parametrize("camera", CAMERAS)
def test_3d_positions_follow_the_scenes_transforms(small_capture, tracks, camera):
    scene, tr = small_capture.scene, tracks[camera]
    _, u, v = query_pixels(tr)
    bg, objs = cast(scene, camera, 0)
    K = scene.cameras[camera].K
    cam_poses = scene.camera_poses[camera]
    by_id = {ob.instance_id: ob for ob in scene.objects}
    z = np.array([bg[vi, ui] if sid == 0 else objs[sid][vi, ui] for sid, ui, vi in zip(tr.instance_id, u, v)])
    x_world = transform_points(cam_poses[0], unproject(u.astype(float), v.astype(float), z, K))
    for t1 in range(tr.n_frames):
        want = np.full(x_world.shape, np.nan)
        for sid in np.unique(tr.instance_id).tolist():
            m = tr.instance_id == sid
            if sid == 0:
                want[m] = x_world[m]
            elif by_id[sid].poses[t1] is not None:
                move = by_id[sid].poses[t1] @ invert_pose(by_id[sid].poses[0])
                want[m] = transform_points(move, x_world[m])
        want = transform_points(invert_pose(cam_poses[t1]), want)
        got = tr.points_3d[:, t1].astype(np.float64)
        assert np.array_equal(np.isnan(got), np.isnan(want))
        ok = np.isfinite(want[:, 0])
        assert np.abs(got[ok] - want[ok]).max() < 1e-5 + 1e-7 * np.abs(want[ok]).max()


@pytest.mark.parametrize("camera", CAMERAS)
def test_visibility_agrees_with_the_rendered_instances(small_capture, tracks, camera):
    tr = tracks[camera]
    t, u, v = query_pixels(tr)
    inst0 = small_capture.camera_frame(tr.frames[0], camera).instance
    assert not tr.occluded[:, 0].any() and (tr.occluder[:, 0] == -1).all()
    assert np.array_equal(inst0[v, u].astype(np.int32), tr.instance_id)
    h, w = inst0.shape
    seen = 0
    for t1 in range(1, tr.n_frames):
        inst = small_capture.camera_frame(tr.frames[t1], camera).instance.astype(np.int32)
        pad = np.pad(inst, 1, constant_values=-2)
        for i in np.flatnonzero(~tr.occluded[:, t1]):
            x, y = tr.target_points[i, t1] - RASTER_OFFSET
            c, r = int(np.floor(x + 0.5)), int(np.floor(y + 0.5))
            assert 0 <= c < w and 0 <= r < h
            if inst[r, c] != tr.instance_id[i]:          # an edge: a neighbour within one pixel has it
                assert (pad[r:r + 3, c:c + 3] == tr.instance_id[i]).any(), (i, t1)
            seen += 1
        hidden = tr.occluded[:, t1] & ~tr.out_of_frame[:, t1] & ~tr.behind_camera[:, t1] \
            & np.isfinite(tr.points_3d[:, t1, 2])
        assert (tr.occluder[hidden, t1] >= 0).all() and (tr.occluder[hidden, t1] != tr.instance_id[hidden]).all()
        flags = tr.out_of_frame[:, t1] | tr.behind_camera[:, t1]
        assert tr.occluded[flags, t1].all() and (tr.occluder[flags, t1] == -1).all()
    assert seen > 100


def test_every_visible_participant_gets_queries_and_strided_queries_share_n(small_capture):
    tr = point_tracks(small_capture, "back", n=90, seed=0, query="strided", stride=2)
    t, _, _ = query_pixels(tr)
    assert sorted(set(t.tolist())) == [0, 2] and tr.n_tracks == 90 and (t == 0).sum() == 45
    for f in (0, 2):
        inst = small_capture.camera_frame(tr.frames[f], "back").instance
        for oid in np.unique(inst[inst > 0]).tolist():
            assert (tr.instance_id[t == f] == oid).sum() >= min(8, int((inst == oid).sum()))
    gone = tr.instance_id == 40                   # no pose at the last frame: no position there
    assert gone.any() and np.isnan(tr.points_3d[gone, 2]).all() and tr.occluded[gone, 2].all()


def test_the_raster_convention_is_ours_plus_a_half(small_capture, tracks):
    tr = tracks["front"]
    _, u, v = query_pixels(tr)
    depth = small_capture.camera_frame(tr.frames[0], "front").depth
    assert (depth[v, u] > 0).all()
    assert np.allclose(tr.target_points[:, 0, 0], u + 0.5) and np.allclose(tr.target_points[:, 0, 1], v + 0.5)
    assert np.allclose(tr.points_3d[:, 0, 2], depth[v, u])


def test_same_capture_and_seed_give_the_same_bytes(small_capture, capture_dir, tracks, tmp_path):
    again = point_tracks(DirectoryCapture(capture_dir), "front", n=400, seed=3)
    assert tracks_bytes(again) == tracks_bytes(tracks["front"])
    assert tracks_bytes(point_tracks(small_capture, "front", n=400, seed=4)) != tracks_bytes(again)
    path = write_tracks(again, tmp_path)
    assert path == tracks_path(tmp_path, again) == tmp_path / "analytic_0000" / "front" / "tracks.npz"
    back = read_tracks(path)
    for key in ("query_points", "target_points", "occluded", "points_3d", "instance_id", "occluder"):
        assert np.array_equal(getattr(back, key), getattr(again, key), equal_nan=key in (
            "target_points", "points_3d")), key
    assert back.frames == again.frames and back.camera == "front"


def test_the_reader_names_the_file_of_a_bad_archive(tracks, tmp_path):
    bad = tmp_path / "tracks.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a point tracks archive") as exc:
        read_tracks(bad)
    assert exc.value.path == str(bad)
    tr = tracks["front"]
    arrays = {k: getattr(tr, k) for k in ("query_points", "target_points", "occluded", "out_of_frame",
                                           "behind_camera", "points_3d", "instance_id", "occluder", "approximate")}
    arrays["occluder"] = arrays["occluder"][:, :1]
    np.savez(bad, **arrays, frames=np.array(tr.frames), format=np.array("asdflow-point-tracks/1"),
             camera=np.array("front"), sequence=np.array("s"))
    with pytest.raises(InputError, match="key 'occluder': expected shape"):
        read_tracks(bad)


def test_the_command_writes_the_tracks_and_refuses_a_bad_capture(capture_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["point-tracks", str(capture_dir), "--out", str(out), "--n", "64", "--cameras", "back"]) == 0
    tr = read_tracks(out / "analytic_0000" / "back" / "tracks.npz")
    assert tr.n_tracks == 64 and not (out / "analytic_0000" / "front").exists()
    capsys.readouterr()
    assert main(["point-tracks", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nowhere" in err[0] and not (tmp_path / "o2").exists()
    assert main(["point-tracks", str(capture_dir), "--out", str(tmp_path / "o3"), "--cameras", "side"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--cameras" in err[0] and "'side'" in err[0]


def test_a_non_rigid_objects_tracks_are_flagged_approximate():
    from asdflow_gt.analytic import AnalyticCapture
    from test_flow_nonrigid import twist_scene
    tr = point_tracks(AnalyticCapture(twist_scene()), "cam", n=200, seed=0)
    assert (tr.instance_id == 1).any() and (tr.instance_id == 2).any()
    assert np.array_equal(tr.approximate, tr.instance_id == 1)        # only the twisting sphere


def test_show_draws_the_tracks_over_the_frames(capture_dir, tracks, tmp_path, capsys):
    from asdflow_gt.io.files import read_png
    from asdflow_gt.viz import track_colour, tracks_strip
    tr = tracks["front"]
    path = write_tracks(tr, tmp_path / "t")
    out = tmp_path / "strip.png"
    assert main(["show", "--tracks", str(path), str(capture_dir), "--out", str(out), "--frames", "0,2",
                 "--max-tracks", "400"]) == 0
    assert "frames 0, 2" in capsys.readouterr().out
    H, W = tr.image_size
    img = read_png(out)
    assert img.shape == (H, 2 * W + 4, 3)
    # one track drawn alone: a dot of its colour where it is seen, a ring (grey centre) where hidden
    hidden_then_seen = [i for i in range(tr.n_tracks) if tr.occluded[i].any() and not tr.occluded[i].all()
                        and not tr.out_of_frame[i].any() and not tr.behind_camera[i].any()]
    assert hidden_then_seen
    i = hidden_then_seen[0]
    strip = tracks_strip(tr, {}, range(tr.n_frames), [i])
    for t in range(tr.n_frames):
        x, y = np.round(tr.target_points[i, t] - RASTER_OFFSET).astype(int)
        pixel = tuple(strip[y, t * (W + 4) + x].tolist())
        assert (pixel == track_colour(i)) == (not tr.occluded[i, t]), (t, pixel)
    assert main(["show", "--tracks", str(path), "--out", str(tmp_path / "s2.png"), "--frames", "9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--frames" in err[0]


def test_the_reader_refuses_approximate_that_disagrees_with_method(tracks, tmp_path):
    import dataclasses
    tr = tracks["front"]
    assert tr.method is not None and np.array_equal(tr.approximate, tr.method == 2)
    flipped = dataclasses.replace(tr, approximate=~tr.approximate)
    path = tmp_path / "tracks.npz"
    path.write_bytes(tracks_bytes(flipped))
    with pytest.raises(InputError, match="'approximate' disagrees with key 'method'") as exc:
        read_tracks(path)
    assert exc.value.path == str(path)


def test_show_refuses_a_bad_tracks_file_or_target_and_writes_nothing(tracks, tmp_path, capsys):
    path = write_tracks(tracks["front"], tmp_path / "t")
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip")
    (tmp_path / "empty").mkdir()
    for args, named in ((["--tracks", str(garbage)], garbage), (["--tracks", str(path), str(tmp_path / "empty")],
                                                                tmp_path / "empty")):
        out = tmp_path / "strip.png"
        assert main(["show", *args, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(named) in err[0], err
        assert not out.exists()
