"""``asdflow-gt check-capture``: a good capture passes with one summary line; a broken one exits 2
with one line naming the file; nothing is ever written."""
from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from asdflow_gt.cli import main
from asdflow_gt.io.exr import read_channels, write_channels


@pytest.fixture
def cap(tmp_path, capture_dir):
    dst = tmp_path / "capture"
    shutil.copytree(capture_dir, dst)
    return dst


def tree(root):
    """Every path below ``root`` with its size and modification time (files and folders)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = os.path.join(dirpath, name)
            st = os.stat(p)
            out[os.path.relpath(p, root)] = (st.st_size, st.st_mtime_ns)
    return out


def check(tmp_path, cap, capsys, *extra):
    """Run the command from inside ``tmp_path``; returns (rc, stdout, stderr) and asserts that
    nothing below ``tmp_path`` (the capture included) changed."""
    before = tree(tmp_path)
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        rc = main(["check-capture", str(cap), *extra])
    finally:
        os.chdir(cwd)
    out, err = capsys.readouterr()
    assert tree(tmp_path) == before
    return rc, out, err


def expect_error(rc, out, err, *needles):
    assert rc == 2
    assert out == ""
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    for n in needles:
        assert n in err, err


def edit_depth(path, fn):
    ch, (x0, y0), size = read_channels(path)
    z = fn(ch["Z"].copy())
    h, w = z.shape
    write_channels(path, {"Z": z}, data_window=(x0, y0, x0 + w - 1, y0 + h - 1), display_size=size)


def test_good_capture_passes(tmp_path, cap, capsys):
    rc, out, err = check(tmp_path, cap, capsys)
    assert rc == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1
    info = json.loads((cap / "capture.json").read_text())
    W, H = info["cameras"]["front"]["width"], info["cameras"]["front"]["height"]
    n_frames, n_cams = len(info["frames"]), len(info["cameras"])
    assert f"{n_frames} frames, {n_cams} cameras" in lines[0]
    assert f"{n_frames * n_cams * W * H} pixels checked" in lines[0]
    objects = set()
    for f in info["frames"]:
        objects |= set(json.loads((cap / "frames" / f / "poses.json").read_text())["objects"])
    assert f"{len(objects)} objects" in lines[0]


def test_cameras_and_frames_select(tmp_path, cap, capsys):
    info = json.loads((cap / "capture.json").read_text())
    W, H = info["cameras"]["front"]["width"], info["cameras"]["front"]["height"]
    rc, out, _ = check(tmp_path, cap, capsys, "--cameras", "front", "--frames", "1:")
    assert rc == 0
    assert f"{len(info['frames']) - 1} frames, 1 camera," in out
    assert f"{(len(info['frames']) - 1) * W * H} pixels checked" in out
    # a broken frame outside the selection is not read
    last = info["frames"][-1]
    (cap / "frames" / last / "front" / "depth.exr").write_bytes(b"not an exr")
    rc, out, _ = check(tmp_path, cap, capsys, "--frames", f"0:{len(info['frames']) - 1}")
    assert rc == 0, out


def test_nan_depth_in_the_last_frame(tmp_path, cap, capsys):
    last = json.loads((cap / "capture.json").read_text())["frames"][-1]
    p = cap / "frames" / last / "back" / "depth.exr"
    edit_depth(p, lambda z: np.where(np.arange(z.size).reshape(z.shape) < 3, np.nan, z).astype(np.float32))
    expect_error(*check(tmp_path, cap, capsys), str(p), "3 NaN pixel(s)")


def test_truncated_exr(tmp_path, cap, capsys):
    p = cap / "frames/000002/front/objects/20.exr"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    expect_error(*check(tmp_path, cap, capsys), str(p), "cannot read EXR")


def test_missing_poses_file(tmp_path, cap, capsys):
    p = cap / "frames/000001/poses.json"
    p.unlink()
    expect_error(*check(tmp_path, cap, capsys), str(p), "file is missing")


def test_missing_object_pose(tmp_path, cap, capsys):
    p = cap / "frames/000001/poses.json"
    poses = json.loads(p.read_text())
    del poses["objects"]["20"]
    p.write_text(json.dumps(poses))
    rc, out, err = check(tmp_path, cap, capsys)
    expect_error(rc, out, err, "frames/000001/", "not listed in poses.json")


def test_missing_camera_pose(tmp_path, cap, capsys):
    p = cap / "frames/000002/poses.json"
    poses = json.loads(p.read_text())
    del poses["world_from_camera"]["back"]
    p.write_text(json.dumps(poses))
    expect_error(*check(tmp_path, cap, capsys), str(p), "no world_from_camera for camera 'back'")


@pytest.mark.parametrize("args, needle", [
    (("--cameras", "side"), "--cameras names unknown camera 'side'"),
    (("--frames", "7:"), "--frames '7:' selects none"),
    (("--frames", "one"), "--frames must look like A:B"),
])
def test_bad_options(tmp_path, cap, capsys, args, needle):
    expect_error(*check(tmp_path, cap, capsys, *args), needle)


def test_missing_capture(tmp_path, capsys):
    expect_error(*check(tmp_path, tmp_path / "absent", capsys), "capture directory is missing")


def test_a_part_channel_names_only_pieces_its_pose_lists(tmp_path, cap, capsys):
    """An object's ``part`` channel and its pose's ``parts`` read back as written; a piece beyond
    those listed is refused, naming the object's depth file."""
    from asdflow_gt.capture import DirectoryCapture
    p = cap / "frames/000002/front/objects/20.exr"
    ch, (x0, y0), size = read_channels(p)
    h, w = ch["Z"].shape
    part = np.where(ch["Z"] > 0, 2, 0).astype(np.uint32)
    write_channels(p, {**ch, "part": part}, data_window=(x0, y0, x0 + w - 1, y0 + h - 1), display_size=size)
    poses_path = cap / "frames/000002/poses.json"
    poses = json.loads(poses_path.read_text())
    turn = [[0.0, -1.0, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    poses["objects"]["20"]["parts"] = [np.eye(4).tolist()]          # one piece: the channel names a second
    poses_path.write_text(json.dumps(poses))
    expect_error(*check(tmp_path, cap, capsys), str(p), "beyond the 1 its pose lists")
    poses["objects"]["20"]["parts"].append(turn)
    poses_path.write_text(json.dumps(poses))
    assert check(tmp_path, cap, capsys)[0] == 0
    c = DirectoryCapture(cap)
    od = c.camera_frame("000002", "front").objects[20]
    assert np.array_equal(od.part[od.mask], np.full(int(od.mask.sum()), 2, np.uint32))
    assert np.array_equal(c.poses("000002").objects[20].parts[1], np.array(turn))
