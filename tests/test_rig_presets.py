"""Rig presets (render/scene/rigs.py): KITTI's camera exactly, presets in scene files, split files and the CLI;
older scene files and split configs read and hash as before."""
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from asdflow_gt.cli import main
from asdflow_gt.errors import InputError
from asdflow_gt.render.scene.rigs import KITTI_INTRINSICS, RIG_PRESETS, preset_cameras
from asdflow_gt.render.scene import CameraSpec, Rig, Trajectory, load_scene, save_scene, scene_hash, scene_to_dict
from asdflow_gt.render.town import town_scene
from asdflow_gt.splits import load_split
from asdflow_gt.splits.config import config_digest

pytestmark = pytest.mark.slow          # renders towns or runs the docs: the slow part (docs/testing.md)

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples" / "scenes"


def test_kitti_preset_is_kittis_left_colour_camera():
    (cam,) = preset_cameras("kitti")
    intr = cam.intrinsics
    assert (intr.width, intr.height) == (1242, 375)
    assert intr.K.tolist() == [[721.5, 0.0, 609.6], [0.0, 721.5, 172.9], [0.0, 0.0, 1.0]]
    assert cam.name == "front" and cam.xyz[2] == 1.65
    scene = town_scene(2, n_frames=3, rig="kitti")
    assert scene.frame_rate_hz == 10.0 and [c.name for c in scene.rig.cameras] == ["front"]
    # 1.65 m above the road (the ego drives on z = 0), looking straight ahead: optical axis horizontal
    # (on a level body: the town's ego car pitches and rolls)
    level = Rig(Trajectory.constant((0, 0, 0), 0.0, 5.0, 0.0, 1.0), preset_cameras("kitti"), "kitti")
    wc = level.trajectory.pose(0.0) @ level.camera("front").ego_from_camera
    assert wc[2, 3] == pytest.approx(1.65)
    assert abs(wc[2, 2]) < 1e-12
    # a point 20 m ahead on the camera's axis lands on the principal point
    p = wc @ np.array([0.0, 0.0, 20.0, 1.0])
    cam_from_world = np.linalg.inv(wc)
    q = (cam_from_world @ p)[:3]
    u, v = (intr.K @ q)[:2] / q[2]
    assert (u, v) == pytest.approx((609.6, 172.9))


def test_paper_preset_is_the_default_rig():
    import dataclasses
    assert tuple(dataclasses.replace(c, rgb_supersampling=1) for c in town_scene(1, n_frames=2).rig.cameras) == \
        preset_cameras("paper")
    assert [c.name for c in preset_cameras("paper")] == ["front", "back", "left", "right"]
    assert set(RIG_PRESETS) == {"paper", "kitti", "kitti-stereo"}
    with pytest.raises(ValueError, match="unknown; known: paper, kitti"):
        preset_cameras("kitty")


def test_resized_calibrated_camera_keeps_its_field_of_view():
    (cam,) = preset_cameras("kitti")
    half = cam.resized(621, 187)
    K = half.intrinsics.K
    assert K[0, 0] == pytest.approx(721.5 / 2) and K[1, 1] == pytest.approx(721.5 * 187 / 375)
    # the image's left edge (u = -0.5) stays at the same ray
    assert (-0.5 - K[0, 2]) / K[0, 0] == pytest.approx((-0.5 - 609.6) / 721.5)
    assert cam.resized(1242, 375) == cam
    with pytest.raises(ValueError, match="all of fx, fy, cx, cy or none"):
        CameraSpec("c", fx=700.0)


def test_scene_file_with_a_preset_round_trips(tmp_path):
    scene = town_scene(4, n_frames=2, rig="kitti")
    for name in ("k.yaml", "k.json"):
        back = load_scene(save_scene(scene, tmp_path / name))
        assert back == scene and scene_hash(back) == scene_hash(scene)
    # a hand-written file may name only the preset
    traj = {"waypoints": [{"t": 0.0, "xyz": [0, 0, 0]}, {"t": 1.0, "xyz": [5, 0, 0], "pitch_deg": 0.5}]}
    (tmp_path / "p.yaml").write_text(yaml.safe_dump({"format": "asdflow-scene/1", "name": "p", "n_frames": 2,
                                                     "rig": {"preset": "kitti", "trajectory": traj}}))
    s = load_scene(tmp_path / "p.yaml")
    assert s.rig.cameras == preset_cameras("kitti") and s.rig.preset == "kitti"
    assert s.rig.trajectory.waypoints[1].pitch_deg == 0.5
    (tmp_path / "bad.yaml").write_text((tmp_path / "p.yaml").read_text().replace("kitti", "kitty"))
    with pytest.raises(InputError, match="bad.yaml: key 'rig.preset': expected 'paper' or 'kitti' or 'kitti-stereo', got 'kitty'"):
        load_scene(tmp_path / "bad.yaml")
    with pytest.raises(ValueError, match="at least one camera"):
        Rig(Trajectory.constant((0, 0, 0), 0, 1, 0, 1))


def test_older_scene_files_read_and_hash_as_before(tmp_path):
    """The example file predates presets, pitch/roll and calibrated cameras: no new key appears in
    its dict, so its hash (the capture's config_hash) and its samples are unchanged."""
    shutil.copy(EXAMPLES / "box.obj", tmp_path / "box.obj")
    (tmp_path / "scene.yaml").write_text((EXAMPLES / "by_hand.yaml").read_text())
    d = scene_to_dict(load_scene(tmp_path / "scene.yaml"))
    assert "preset" not in d["rig"]
    assert all(set(c) == {"name", "xyz", "yaw_deg", "pitch_deg", "hfov_deg", "width", "height"}
               for c in d["rig"]["cameras"])
    waypoints = d["rig"]["trajectory"]["waypoints"] + [w for o in d["objects"] for w in o["trajectory"]["waypoints"]]
    assert all(set(w) == {"t", "xyz", "yaw_deg"} for w in waypoints)


def test_split_files_take_a_rig(tmp_path):
    mini = load_split(REPO / "pipelines" / "splits" / "mini.yaml")
    assert mini.rig == "paper" and "rig" not in mini.to_dict()       # older splits keep their hash
    text = (REPO / "pipelines" / "splits" / "mini.yaml").read_text()
    p = tmp_path / "k.yaml"
    p.write_text("\n".join(line for line in text.splitlines()
                           if not line.startswith(("cameras:", "resolution:"))) + "\nrig: kitti\n")
    k = load_split(p)
    assert k.rig == "kitti" and k.cameras == ("front",) and k.resolution == (1242, 375)
    assert config_digest(k) != config_digest(mini)
    p.write_text(text + "rig: kitty\n")
    with pytest.raises(InputError, match="k.yaml: key 'rig': expected 'paper' or 'kitti'"):
        load_split(p)


def test_render_sequence_rig_kitti(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["render-sequence", "--seed", "1", "--rig", "kitti", "--frames", "2", "--resolution", "124x38",
                 "--no-pictures", "--out", str(out), "--save-scene", str(tmp_path / "s.yaml")]) == 0
    s = load_scene(tmp_path / "s.yaml")
    assert s.rig.preset == "kitti" and s.rig.cameras[0].fx == pytest.approx(721.5 * 124 / 1242)
    assert (out / "town_0001" / "front").is_dir()
    assert main(["render-sequence", "--seed", "1", "--rig", "kitty", "--out", str(out)]) == 2
    assert "kitty" in capsys.readouterr().err
    assert KITTI_INTRINSICS == (721.5, 721.5, 609.6, 172.9)


def test_a_kitti_split_builds_with_the_kitti_camera(tmp_path):
    from asdflow_gt.dataset import iter_samples
    from asdflow_gt.splits import build_split
    text = (REPO / "pipelines" / "splits" / "mini.yaml").read_text()
    p = tmp_path / "k.yaml"
    p.write_text("\n".join(line for line in text.splitlines() if not line.startswith(("cameras:", "resolution:",
                                                                                       "sequences:", "frames:")))
                 + "\nrig: kitti\nsequences: 1\nframes: 2\nresolution: 124x38\n")
    build_split(load_split(p), tmp_path / "d")
    (s,) = list(iter_samples(tmp_path / "d"))
    assert s.camera == "front" and s.channels["full.u"].shape == (38, 124)
    K = np.asarray(s.meta["intrinsics"]["K"])
    assert K[0, 0] == pytest.approx(721.5 * 124 / 1242) and K[1, 2] == pytest.approx((172.9 + 0.5) * 38 / 375 - 0.5)
