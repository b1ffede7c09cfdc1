"""Scene description: save/load round trips, hand-written files, errors naming file and key."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from asdflow_gt.errors import InputError
from asdflow_gt.render.scene import (Scene, Trajectory, Waypoint, load_scene, save_scene, scene_from_dict,
                                     scene_hash, scene_to_dict)
from asdflow_gt.render.town.textures import TEXTURES, texture
from asdflow_gt.render.town import town_scene

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "scenes"
HAND_WRITTEN = (EXAMPLES / "by_hand.yaml").read_text()


def _copy_mesh(tmp_path):
    shutil.copy(EXAMPLES / "box.obj", tmp_path / "box.obj")


def test_town_round_trip_yaml_and_json(tmp_path):
    scene = town_scene(5, n_frames=4, width=64, height=48)
    for name in ("s.yaml", "s.json"):
        path = save_scene(scene, tmp_path / name)
        back = load_scene(path)
        assert back == scene
        assert scene_hash(back) == scene_hash(scene)
        assert scene_to_dict(back) == scene_to_dict(scene)
    assert json.loads((tmp_path / "s.json").read_text())["format"] == "asdflow-scene/1"


def test_town_is_deterministic_and_seeded():
    a, b, c = town_scene(11, n_frames=3), town_scene(11, n_frames=3), town_scene(12, n_frames=3)
    assert a == b and scene_hash(a) == scene_hash(b)
    assert scene_hash(a) != scene_hash(c)
    classes = {o.class_name for o in a.objects}
    assert {"car", "person", "rider", "bicycle"} <= classes
    assert len(a.objects) > 40
    speeds = {round(np.linalg.norm(np.subtract(o.trajectory.waypoints[-1].xyz, o.trajectory.waypoints[0].xyz)), 3)
              for o in a.objects if o.class_name == "car"}
    assert 0.0 in speeds and len(speeds) > 2          # parked and moving cars


def test_hand_written_scene_loads(tmp_path):
    _copy_mesh(tmp_path)
    (tmp_path / "scene.yaml").write_text(HAND_WRITTEN)
    scene = load_scene(tmp_path / "scene.yaml")
    assert scene.name == "by_hand" and scene.n_frames == 3
    assert scene.objects[1].shape.mesh == str((tmp_path / "box.obj").resolve())
    # trajectory: linear between waypoints, absent after the last one
    pose = scene.objects[0].trajectory.pose(0.2)
    assert np.allclose(pose[:3, 3], [13, -1.7, 0])
    yaw = np.degrees(np.arctan2(pose[1, 0], pose[0, 0]))
    assert yaw == pytest.approx(5.0)
    assert scene.objects[1].trajectory.pose(0.4) is None
    # camera: OpenCV axes, z forward along the ego's x
    wc = scene.world_from_camera("front", 0)
    assert np.allclose(wc[:3, 2], [1, 0, 0]) and np.allclose(wc[:3, 1], [0, 0, -1])
    assert np.allclose(wc[:3, 3], [1.5, 0, 1.6])


@pytest.mark.parametrize("text, needle", [
    ("name: [unclosed", "not valid YAML"),
    ("- a list", "mapping at the top level"),
    (HAND_WRITTEN.replace("class_name: car", "class_name: tree"), "objects[0]"),
    (HAND_WRITTEN.replace("kind: car", "kind: spaceship"), "spaceship"),
    (HAND_WRITTEN.replace("{t: 0.4, xyz: [14", "{t: 0.0, xyz: [14"), "increase strictly"),
    (HAND_WRITTEN.replace("frame_rate_hz: 5.0", "frame_rate: 5.0"), "key 'frame_rate': is not a known key"),
    (HAND_WRITTEN.replace("n_frames: 3", "n_frames: 30"), "rig trajectory must cover"),
    (HAND_WRITTEN.replace("box.obj", "missing.obj"), "missing.obj"),
    (HAND_WRITTEN.replace("instance_id: 9", "instance_id: 7"), "unique"),
])
def test_bad_scene_files_name_the_file_and_problem(tmp_path, text, needle):
    _copy_mesh(tmp_path)
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as exc:
        load_scene(path)
    assert needle in str(exc.value)
    assert "bad.yaml" in str(exc.value) or "missing.obj" in str(exc.value)


def test_missing_scene_file(tmp_path):
    with pytest.raises(InputError, match="scene file is missing"):
        load_scene(tmp_path / "nope.yaml")


def test_trajectory_constant_speed():
    tr = Trajectory.constant((1.0, 2.0, 0.0), 90.0, 3.0, 0.0, 2.0)
    assert np.allclose(tr.pose(1.0)[:3, 3], [1.0, 5.0, 0.0])
    assert tr.pose(2.5) is None and tr.pose(-0.1) is None
    with pytest.raises(ValueError):
        Trajectory((Waypoint(1.0, (0, 0, 0)), Waypoint(1.0, (1, 0, 0))))


def test_scene_from_dict_names_key_path():
    d = scene_to_dict(town_scene(1, n_frames=2))
    d["rig"]["cameras"][0]["hfov_deg"] = 500
    with pytest.raises(ValueError, match=r"rig.cameras\[0\]"):
        scene_from_dict(d)
    assert isinstance(scene_from_dict(scene_to_dict(town_scene(1, n_frames=2))), Scene)


def test_textures_deterministic_and_tiling():
    for name in TEXTURES:
        a = texture(name, 3)
        assert a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3
        assert np.array_equal(a, texture.__wrapped__(name, 3))
        assert a.std() > 1.0, name                       # carries detail
    assert not np.array_equal(texture("asphalt", 1), texture("asphalt", 2))


@pytest.mark.parametrize("old, new, needle", [
    ("n_frames: 3", "n_frames: ten", "key 'n_frames': expected an integer >= 2, got 'ten'"),
    ("width: 64", "width: abc", "key 'rig.cameras[0].width': expected an integer"),
    ("frame_rate_hz: 5.0", "frame_rate_hz: fast", "key 'frame_rate_hz': expected a positive finite number, got 'fast'"),
    ("frame_rate_hz: 5.0", "frame_rate_hz: true", "key 'frame_rate_hz': expected a positive finite number, got True"),
    ("seed: null", "seed: 1.5", "key 'seed': expected an integer, got 1.5"),
    ("hfov_deg: 80", "hfov_deg: [1]", "key 'rig.cameras[0].hfov_deg': expected a finite number"),
    ("name: by_hand", "name: 7", "key 'name': expected a plain file name (no '/', not starting with '.'), got 7"),
    ("xyz: [30, 12, 0]", "xyz: '123'", "background[1]"),
    ("- instance_id: 7\n  class_name: car\n", "- instance_id: 7\n", "key 'objects[0].class_name' is missing"),
])
def test_scene_file_errors_name_the_key(tmp_path, old, new, needle):
    """A wrong type or a missing key is reported with its key path, not as a Python message."""
    _copy_mesh(tmp_path)
    assert old in HAND_WRITTEN
    path = tmp_path / "bad.yaml"
    path.write_text(HAND_WRITTEN.replace(old, new, 1))
    with pytest.raises(InputError) as exc:
        load_scene(path)
    assert needle in str(exc.value) and "bad.yaml" in str(exc.value)


def test_mesh_scene_is_the_same_wherever_it_lies(tmp_path):
    """A scene file with a mesh gives the same scene hash (capture config_hash) in any folder, and
    --save-scene writes the mesh path relative to the saved file (no absolute path of this machine)."""
    hashes = []
    for d in ("one", "two/deeper"):
        (tmp_path / d).mkdir(parents=True)
        shutil.copy(EXAMPLES / "box.obj", tmp_path / d / "box.obj")
        (tmp_path / d / "s.yaml").write_text(HAND_WRITTEN)
        hashes.append(scene_hash(load_scene(tmp_path / d / "s.yaml")))
    assert hashes[0] == hashes[1]
    scene = load_scene(tmp_path / "one" / "s.yaml")
    saved = save_scene(scene, tmp_path / "two" / "saved.yaml")
    text = saved.read_text()
    assert "mesh: ../one/box.obj" in text and str(tmp_path) not in text
    assert load_scene(saved) == scene
    # the mesh's content is part of the hash: a changed mesh is a different scene
    (tmp_path / "one" / "box.obj").write_text((EXAMPLES / "box.obj").read_text().replace("v 1 -1 -1", "v 1.5 -1 -1", 1))
    assert scene_hash(load_scene(tmp_path / "one" / "s.yaml")) != hashes[0]


def test_yaw_turns_the_shorter_way_between_waypoints():
    import numpy as np
    from asdflow_gt.render.scene import Trajectory, Waypoint, placement
    tr = Trajectory((Waypoint(0.0, (0, 0, 0), 170.0), Waypoint(1.0, (0, 0, 0), -170.0)))
    np.testing.assert_allclose(tr.pose(0.5), placement((0, 0, 0), 180.0), atol=1e-12)
    np.testing.assert_allclose(tr.pose(0.25), placement((0, 0, 0), 175.0), atol=1e-12)
    straight = Trajectory((Waypoint(0.0, (0, 0, 0), 10.0), Waypoint(1.0, (0, 0, 0), 50.0)))
    np.testing.assert_allclose(straight.pose(0.5), placement((0, 0, 0), 30.0), atol=1e-12)


def test_town_scenes_are_those_of_the_seed_forever():
    """The town's random draws happen in a fixed order: splitting ``town_scene`` into steps (or
    any later change) must give the very same scenes. Update these hashes only for an intended
    change of the town, which changes every rendered split (the cross street, the ego's
    manoeuvres, districts and weather changed them; before: d36066369041cb5b, 6a4ee9678114f31c)."""
    # articulated participants (motion: articulated) changed them again; with every object set back
    # to rigid the scenes hash as the crossing town before them did (adfb9a37cbbd7593, f38e6aba7ea23697): same draws
    import dataclasses
    rigid = lambda s: dataclasses.replace(s, objects=tuple(dataclasses.replace(o, motion="rigid") for o in s.objects))
    # facade relief and street furniture changed them again; without them (detail=False) the towns
    # are those before, hash for hash: their draws come from generators of their own
    a = town_scene(7, n_frames=7, width=100, height=60, detail=False)
    b = town_scene(3466196061, n_frames=7, width=100, height=60, density=0.3, detail=False)
    assert scene_hash(rigid(a)) == "adfb9a37cbbd7593" and scene_hash(rigid(b)) == "f38e6aba7ea23697"
    assert scene_hash(a) == "967cfc4b98747714" and scene_hash(b) == "04b9a07eb6bcee18"
    a = town_scene(7, n_frames=7, width=100, height=60)
    b = town_scene(3466196061, n_frames=7, width=100, height=60, density=0.3)
    assert scene_hash(a) == "4462504764d9a326" and scene_hash(b) == "894041ec3d93697f"


def test_the_scene_package_exports_every_public_name_of_its_modules(tmp_path):
    import importlib
    from asdflow_gt.render import scene
    from asdflow_gt.render.scene import files
    for name in ("bend", "description", "files", "mesh_files", "records", "rigs"):
        module = importlib.import_module(f"asdflow_gt.render.scene.{name}")
        for public in module.__all__:
            if public in ("KITTI_FRAME_RATE_HZ", "KITTI_INTRINSICS", "KITTI_SIZE", "kitti_cameras", "paper_cameras",
                          "MeshTriangles", "KITTI_BASELINE_M", "RIGHT_SUFFIX", "kitti_stereo_cameras"):
                continue              # reached through their module
            assert getattr(scene, public) is getattr(module, public), (name, public)
    with pytest.raises(AttributeError):
        _ = scene.no_such_name
    s = town_scene(2, n_frames=2, width=32, height=24)
    assert files.load_scene(files.save_scene(s, tmp_path / "s.yaml")) == s


def test_records_take_mappings_for_nested_records_and_name_the_field():
    from asdflow_gt.render.scene import Rig, StaticItem
    item = StaticItem("building", {"kind": "box", "size": [1, 2, 3]}, {"texture": "brick"})
    assert item.shape.size == (1.0, 2.0, 3.0) and item.material.texture == "brick"
    rig = Rig({"waypoints": [{"t": 0, "xyz": [0, 0, 0]}, {"t": 1, "xyz": [1, 0, 0]}]}, [{"name": "front"}])
    assert rig.trajectory.waypoints[1].xyz == (1.0, 0.0, 0.0) and rig.cameras[0].width == 480
    with pytest.raises(ValueError, match=r"shape: box size \(length_x, width_y, height_z\): expected 3"):
        StaticItem("building", {"kind": "box", "size": [1, 2]})
    with pytest.raises(ValueError, match="shape: expected a mapping"):
        StaticItem("building", 7)


def test_mesh_errors_name_the_scene_file_and_key(tmp_path):
    """A missing or unreadable mesh is found when the scene file is read, and the error names the
    file and the key (objects[i].shape.mesh), not only the mesh."""
    from asdflow_gt.errors import InputError
    shutil.copy(EXAMPLES / "box.obj", tmp_path / "box.obj")
    (tmp_path / "s.yaml").write_text(HAND_WRITTEN)
    load_scene(tmp_path / "s.yaml")
    (tmp_path / "box.obj").unlink()
    with pytest.raises(InputError) as e:
        load_scene(tmp_path / "s.yaml")
    assert e.value.path == str(tmp_path / "s.yaml") and "shape.mesh: mesh file 'box.obj' is missing" in e.value.message
    (tmp_path / "box.obj").write_text("v 0 0 0\nv 1 0 0\n")             # points, no face
    with pytest.raises(InputError) as e:
        load_scene(tmp_path / "s.yaml")
    assert e.value.path == str(tmp_path / "s.yaml") and "shape.mesh: mesh has no triangles" in e.value.message
    assert "objects[" in e.value.message or "background[" in e.value.message


def test_an_edited_mesh_file_is_read_again():
    """shape_parts caches a mesh by its path, size and modification time: an edited file is new."""
    import os
    import tempfile
    from asdflow_gt.render.shapes import shape_parts
    from asdflow_gt.render.scene import Material, Shape
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "m.obj")
        shutil.copy(EXAMPLES / "box.obj", p)
        shape = Shape("mesh", mesh=p)
        a = shape_parts(shape, Material())[0].vertices.copy()
        with open(p, "w") as f:
            f.write((EXAMPLES / "box.obj").read_text().replace("v 1 -1 -1", "v 1.5 -1 -1", 1))
        os.utime(p, ns=(os.stat(p).st_atime_ns, os.stat(p).st_mtime_ns + 10**9))
        b = shape_parts(shape, Material())[0].vertices
        assert a.shape == b.shape and not np.array_equal(a, b)
