"""Stereo rigs (render/scene/rigs.py): the ``kitti-stereo`` preset, a scene's ``rig.baseline`` and a
split's ``baseline``; the right camera is the left one moved along its own +x axis, and adding it
leaves the left camera's captures as they were."""
import dataclasses

import numpy as np
import pytest
import yaml

from asdflow_gt.errors import InputError
from asdflow_gt.geometry import project, transform_points, unproject
from asdflow_gt.render.scene import (Rig, Scene, SceneObject, Shape, StaticItem, Trajectory, load_scene,
                                     preset_cameras, save_scene, scene_hash, stereo_cameras)
from asdflow_gt.render.scene.records import placement
from asdflow_gt.render.scene.rigs import KITTI_BASELINE_M, RIG_PRESETS
from asdflow_gt.splits import load_split

TRAJECTORY = {"waypoints": [{"t": 0.0, "xyz": [0, 0, 0]}, {"t": 1.0, "xyz": [5, 0, 0]}]}


def _translation_x(b: float) -> np.ndarray:
    m = np.eye(4)
    m[0, 3] = b
    return m


def test_right_camera_is_the_left_one_moved_along_its_x_axis():
    cams = preset_cameras("paper", (32, 24)) + (dataclasses.replace(preset_cameras("kitti")[0], name="tilted",
                                                                     yaw_deg=37.0, pitch_deg=-6.0),)
    pair = stereo_cameras(cams, 0.3)
    assert [c.name for c in pair] == [c.name for c in cams] + [c.name + "_right" for c in cams]
    assert pair[:len(cams)] == cams
    for left, right in zip(cams, pair[len(cams):]):
        np.testing.assert_allclose(right.ego_from_camera, left.ego_from_camera @ _translation_x(0.3),
                                   rtol=0, atol=1e-12)
        assert np.array_equal(right.ego_from_camera[:3, :3], left.ego_from_camera[:3, :3])
        assert np.array_equal(right.intrinsics.K, left.intrinsics.K)
        assert (right.width, right.height, right.hfov_deg) == (left.width, left.height, left.hfov_deg)
        # the right camera's centre is 0.3 m from the left one's, on the left camera's own x axis
        offset = np.linalg.inv(left.ego_from_camera) @ np.append(right.xyz, 1.0)
        np.testing.assert_allclose(offset[:3], [0.3, 0.0, 0.0], atol=1e-12)


def test_kitti_stereo_is_kitti_with_a_baseline_of_054():
    assert set(RIG_PRESETS) == {"paper", "kitti", "kitti-stereo"}
    (front,) = preset_cameras("kitti")
    assert front.xyz == (0.3, 0.0, 1.65) and front.name == "front" and front.fx == 721.5   # kitti unchanged
    front_, right = preset_cameras("kitti-stereo")
    assert front_ == front and right.name == "front_right" and KITTI_BASELINE_M == 0.54
    assert right.xyz == (0.3, -0.54, 1.65)          # looking along ego +x: the camera's right is ego -y
    assert right == dataclasses.replace(front, name="front_right", xyz=(0.3, -0.54, 1.65))
    traj = Trajectory.constant((0, 0, 0), 0.0, 5.0, 0.0, 1.0)
    assert Rig(traj, preset="kitti", baseline=0.54).cameras == preset_cameras("kitti-stereo")
    # resized, the pair stays a pair (the preset resized = the resized kitti camera with its right one)
    assert preset_cameras("kitti-stereo", (124, 38)) == stereo_cameras(preset_cameras("kitti", (124, 38)), 0.54)


def test_disparity_is_f_times_baseline_over_depth():
    """Points at depth z in ``front`` land fx * B / z pixels further left in ``front_right``, on the
    same row (both cameras from the world poses of a moving, pitched rig)."""
    traj = Trajectory.constant((3, 2, 0), 20.0, 5.0, 0.0, 1.0)
    rig = Rig(traj, preset="kitti-stereo")
    left, right = rig.camera("front"), rig.camera("front_right")
    world = rig.trajectory.pose(0.5) @ placement((0, 0, 0), 0.0, 2.0, 1.5)
    world_from_left, world_from_right = world @ left.ego_from_camera, world @ right.ego_from_camera
    K = left.intrinsics.K
    us, vs = np.array([0.0, 609.6, 1000.0, 300.0]), np.array([0.0, 172.9, 370.0, 50.0])
    z = np.array([2.0, 10.0, 37.5, 80.0])
    points_world = transform_points(world_from_left, unproject(us, vs, z, K))
    ur, vr, zr = project(transform_points(np.linalg.inv(world_from_right), points_world), right.intrinsics.K)
    np.testing.assert_allclose(us - ur, K[0, 0] * 0.54 / z, rtol=1e-9)
    np.testing.assert_allclose(vr, vs, atol=1e-9)
    np.testing.assert_allclose(zr, z, rtol=1e-12)


def _scene_file(tmp_path, rig: dict, name="s.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump({"format": "asdflow-scene/1", "name": "s", "n_frames": 2,
                                 "rig": {"trajectory": TRAJECTORY, **rig}}))
    return p


def test_a_scene_file_asks_for_stereo(tmp_path):
    s = load_scene(_scene_file(tmp_path, {"preset": "kitti", "baseline": 0.54}))
    assert s.rig.cameras == preset_cameras("kitti-stereo") and s.rig.baseline is None
    back = load_scene(save_scene(s, tmp_path / "back.yaml"))        # the saved file lists both cameras
    assert back == s and scene_hash(back) == scene_hash(s)
    assert "baseline" not in (tmp_path / "back.yaml").read_text()
    cams = [{"name": "a", "yaw_deg": 90.0, "width": 32, "height": 24}, {"name": "b", "width": 32, "height": 24}]
    s = load_scene(_scene_file(tmp_path, {"cameras": cams, "baseline": 0.25}))
    assert [c.name for c in s.rig.cameras] == ["a", "b", "a_right", "b_right"]
    assert s.rig.camera("a_right").xyz == pytest.approx((1.75, 0.0, 1.6), abs=1e-12)   # looking left: its right is ego +x
    with pytest.raises(ValueError, match="'a_right', which the rig already has"):   # stereo once only
        s.with_overrides(baseline=0.1)


@pytest.mark.parametrize("bad", [-0.5, 0, "wide", True, None])
def test_a_scene_file_refuses_a_bad_baseline(tmp_path, bad):
    if bad is None:            # a name clash: the listed camera front_right is front's right camera
        rig = {"cameras": [{"name": "front"}, {"name": "front_right"}], "baseline": 0.5}
        with pytest.raises(InputError, match="rig: baseline: the right camera of 'front' would be named 'front_right'"):
            load_scene(_scene_file(tmp_path, rig))
        return
    with pytest.raises(InputError, match=r"key 'rig\.baseline': expected a positive finite number"):
        load_scene(_scene_file(tmp_path, {"preset": "kitti", "baseline": bad}))


def test_the_record_refuses_a_bad_baseline():
    traj = Trajectory.constant((0, 0, 0), 0.0, 5.0, 0.0, 1.0)
    for bad in (0.0, -1, float("nan"), float("inf"), "0.5", False):
        with pytest.raises(ValueError, match="baseline must be a positive finite number"):
            Rig(traj, preset="kitti", baseline=bad)
    with pytest.raises(ValueError, match="'front_right', which the rig already has"):
        Rig(traj, preset="kitti-stereo", baseline=0.3)


SPLIT = "format: asdflow-split/1\nname: st\nseed: 1\nsequences: 1\nframes: 2\nresolution: 32x10\n"


@pytest.fixture(scope="module")
def split_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("stereo-splits")


def _split(folder, extra: str):
    p = folder / "split.yaml"
    p.write_text(SPLIT + extra)
    return p


def test_split_files_ask_for_stereo(split_dir):
    k = load_split(_split(split_dir, "rig: kitti-stereo\n"))
    assert k.cameras == ("front", "front_right") and k.baseline is None and "baseline" not in k.to_dict()
    b = load_split(_split(split_dir, "rig: kitti\nbaseline: 0.54\n"))
    assert b.cameras == ("front", "front_right") and b.baseline == 0.54 and b.to_dict()["baseline"] == 0.54
    p = load_split(_split(split_dir, "baseline: 0.4\ncameras: [front, back_right]\n"))
    assert p.rig == "paper" and p.cameras == ("front", "back_right")


@pytest.mark.parametrize("extra,message", [
    ("baseline: 0\n", "key 'baseline': expected a positive finite number, got 0"),
    ("baseline: -0.54\n", "key 'baseline': expected a positive finite number"),
    ("baseline: wide\n", "key 'baseline': expected a positive finite number, got 'wide'"),
    ("rig: kitti-stereo\nbaseline: 0.3\n", "key 'baseline': .*'front_right', which the rig already has"),
    ("source: analytic\ncameras: [front]\nbaseline: 0.3\n", "key 'baseline': needs source 'town'"),
    ("rig: kitti\ncameras: [front_right]\n", "key 'cameras': unknown camera 'front_right'"),
])
def test_split_files_refuse_a_bad_baseline(split_dir, extra, message):
    with pytest.raises(InputError, match=message):
        load_split(_split(split_dir, extra))


def _tiny_scene(rig: str) -> Scene:
    traj = Trajectory.constant((0, 0, 0), 0.0, 4.0, 0.0, 0.1)
    return Scene("tiny", Rig(traj, preset_cameras(rig, (32, 10)), rig),
                 background=(StaticItem("road", Shape("slab", (40.0, 12.0, 0.2)), xyz=(15.0, 0.0, 0.0)),),
                 objects=(SceneObject(1, "car", Shape("car", (4.5, 1.8, 1.5)),
                                      Trajectory.constant((12.0, 1.0, 0.0), 0.0, 3.0, 0.0, 0.1)),),
                 n_frames=2, seed=3)


def test_the_front_camera_renders_as_in_the_kitti_rig():
    """The same scene with the kitti and the kitti-stereo rig: every pass of ``front`` is the same
    array, and the right camera sees the car further left (positive disparity)."""
    from asdflow_gt.render.gl.capture import render_capture
    mono, stereo = (render_capture(_tiny_scene(r)).capture for r in ("kitti", "kitti-stereo"))
    for frame in ("000000", "000001"):
        a, b = mono.camera_frame(frame, "front"), stereo.camera_frame(frame, "front")
        for name in ("depth", "background", "instance", "semantic", "rgb"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (frame, name)
        assert sorted(a.objects) == sorted(b.objects) == [1]
        oa, ob = a.objects[1], b.objects[1]
        assert (oa.x0, oa.y0) == (ob.x0, ob.y0) and np.array_equal(oa.depth, ob.depth), frame
        for name in ("next_points", "prev_points", "part"):
            x, y = getattr(oa, name), getattr(ob, name)
            assert (x is None and y is None) or np.array_equal(x, y), (frame, name)
        assert np.array_equal(a.intrinsics.K, stereo.camera_frame(frame, "front_right").intrinsics.K)
        np.testing.assert_array_equal(mono.poses(frame).world_from_camera["front"],
                                      stereo.poses(frame).world_from_camera["front"])
    r = stereo.camera_frame("000000", "front_right")
    cols_left = np.nonzero((a := stereo.camera_frame("000000", "front")).instance == 1)[1]
    cols_right = np.nonzero(r.instance == 1)[1]
    assert cols_left.size and cols_right.size and cols_right.mean() < cols_left.mean()


def test_render_sequence_rig_kitti_stereo(tmp_path):
    """End to end at 32x10: a sample for each camera of the pair, the right one's meta with the
    same intrinsics and its pose 0.54 m along the left one's x axis."""
    import json
    from asdflow_gt.cli import main
    scene_file = save_scene(_tiny_scene("paper"), tmp_path / "tiny.yaml")
    out = tmp_path / "o"
    assert main(["render-sequence", "--scene", str(scene_file), "--rig", "kitti-stereo", "--resolution", "32x10",
                 "--no-pictures", "--out", str(out), "--save-scene", str(tmp_path / "saved.yaml")]) == 0
    assert [c.name for c in load_scene(tmp_path / "saved.yaml").rig.cameras] == ["front", "front_right"]
    meta = {c: json.loads((out / "tiny" / c / "000000.meta.json").read_text()) for c in ("front", "front_right")}
    assert meta["front"]["intrinsics"] == meta["front_right"]["intrinsics"]
    assert (out / "tiny" / "front_right" / "000000.flow.exr").is_file()
    assert meta["front"]["intrinsics"]["K"][0][0] == pytest.approx(721.5 * 32 / 1242)
    for key in ("t", "t_target"):
        left, right = (np.array(meta[c]["world_from_camera"][key]) for c in ("front", "front_right"))
        np.testing.assert_allclose(right, left @ _translation_x(0.54), rtol=0, atol=1e-9)
