"""Non-rigid objects (per-pixel ``next.*`` / ``prev.*`` motion): closed form, dense reference,
capture round trip, bad channels through the CLI, and rigid samples unchanged."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil

import numpy as np
import pytest

from asdflow_gt.analytic import (AnalyticCapture, AnalyticObject, AnalyticScene, Box, Plane, Sphere,
                                 TwistUpperHalf, camera_pose, closed_form_flow, default_capture, pose,
                                 random_street)
from asdflow_gt.capture import DirectoryCapture, Intrinsics, ObjectDepth, write_capture
from asdflow_gt.cli import main
from asdflow_gt.errors import InputError
from asdflow_gt.flow import compute_sample
from asdflow_gt.io.exr import read_channels, write_channels
from asdflow_gt.pipeline import sample_pairs

from test_flow_analytic import check_against_closed_form
from flow_helpers import assert_equals_dense_reference

W, H, F = 96, 72, 80.0
K = np.array([[F, 0, (W - 1) / 2], [0, F, (H - 1) / 2], [0, 0, 1.0]])
TWIST = 0.25            # radians per frame: the sphere's upper half turns, its lower half only translates


def twist_scene(n_frames=3) -> AnalyticScene:
    """A sphere (id 1) driving across, its upper half turning about the vertical axis; a rigid box
    (id 2) in front of part of it, a rigid sphere (id 3) behind it; ground and a wall; the camera
    moves forward and turns a little."""
    cams = tuple(camera_pose((0.4 * i, 0.0, 1.5), 0.01 * i) for i in range(n_frames))
    sphere = AnalyticObject(1, 1, Sphere(1.0), tuple(pose(None, (9.0, 1.0 - 0.4 * i, 1.2)) for i in range(n_frames)),
                            motion=TwistUpperHalf(TWIST))
    box = AnalyticObject(2, 3, Box((0.3, 0.5, 0.6)), tuple(pose(None, (6.0, 0.1 + 0.05 * i, 0.9)) for i in range(n_frames)))
    behind = AnalyticObject(3, 3, Sphere(1.2), tuple(pose(None, (14.0, -0.2, 1.3)) for i in range(n_frames)))
    return AnalyticScene(cameras={"cam": Intrinsics(W, H, K)}, camera_poses={"cam": cams},
                         background=(Plane((0, 0, 1), 0.0), Plane((1, 0, 0), 40.0)),
                         objects=(sphere, box, behind), n_frames=n_frames, sequence="twist_0000")


@pytest.fixture(scope="module")
def twist():
    sc = twist_scene()
    return sc, AnalyticCapture(sc)


PAIRS = [("000000", "000001", "forward"), ("000001", "000002", "forward"),
         ("000001", "000000", "backward"), ("000002", "000001", "backward")]


@pytest.mark.parametrize("f0,f1,direction", PAIRS)
def test_nonrigid_sphere_equals_closed_form_on_every_layer(twist, f0, f1, direction):
    sc, cap = twist
    s = compute_sample(cap, f0, f1, "cam", direction=direction)
    worst = check_against_closed_form(s, sc)
    for name, (err, _count) in worst.items():
        assert err < 1e-3, (f0, f1, name, err)
    obj = next(o for o in s.meta["objects"] if o["instance_id"] == 1)
    assert obj["motion"] == "per-pixel" and obj["occluded_pixels"] > 20 and obj["level"] >= 2
    assert all("motion" not in o for o in s.meta["objects"] if o["instance_id"] != 1)
    # the twist really matters: on the upper half the flow is far from the rigid motion's
    L = s.layer(f"M{obj['level']}")
    m = (L["instance"] == 1) & (L["valid"] > 0)
    rigid_sc = dataclasses.replace(sc, objects=tuple(dataclasses.replace(o, motion=None) for o in sc.objects))
    rigid, _, _ = closed_form_flow(rigid_sc, "cam", int(f0), int(f1), 1)
    gap = np.abs(s.flow(f"M{obj['level']}")[m] - rigid[m]).max(axis=1)
    assert m.sum() > 150 and gap.max() > 2.0 and np.mean(gap < 1e-3) > 0.3     # lower half rigid, upper not


@pytest.mark.parametrize("f0,f1,direction", PAIRS[1:3])
def test_nonrigid_fast_path_equals_dense_reference(twist, f0, f1, direction):
    _, cap = twist
    assert_equals_dense_reference(cap, f0, f1, "cam", direction=direction)


def test_nonrigid_visible_pixels_with_disagreeing_depth_are_invalid(twist):
    """A visible pixel whose full-scene depth is not the object's has no known motion."""
    _, cap = twist
    cf = cap.camera_frame("000000", "cam")
    rows, cols = np.nonzero(cf.instance == 1)
    r, c = rows[len(rows) // 2], cols[len(rows) // 2]
    depth = cf.depth.copy()
    depth[r, c] *= 1.01
    bad = dataclasses.replace(cf, depth=depth)
    s = compute_sample(cap, "000000", "000001", "cam", cf0=bad)
    assert s.channels["full.valid"][r, c] == 0 and s.channels["full.u"][r, c] == 0
    assert s.channels["full.valid"][rows, cols].sum() == len(rows) - 1


def test_nonrigid_pair_that_is_not_adjacent_is_an_error(twist):
    _, cap = twist
    with pytest.raises(InputError, match="object 1 moves per pixel"):
        compute_sample(cap, "000000", "000002", "cam")


def test_capture_round_trip_keeps_the_motion_channels(tmp_path, twist):
    _, cap = twist
    root = write_capture(cap, tmp_path / "cap")
    ch, _, _ = read_channels(root / "frames/000001/cam/objects/1.exr")
    assert {"Z", "next.X", "next.Y", "next.Z", "prev.X", "prev.Y", "prev.Z"} <= set(ch)
    assert set(read_channels(root / "frames/000001/cam/objects/2.exr")[0]) == {"Z"}
    assert "prev.X" not in read_channels(root / "frames/000000/cam/objects/1.exr")[0]
    back = DirectoryCapture(root)
    for f0, f1, cam, d in sample_pairs(cap, direction="both"):
        a = compute_sample(cap, f0, f1, cam, direction=d)
        b = compute_sample(back, f0, f1, cam, direction=d)
        for k in a.channels:
            assert a.channels[k].tobytes() == b.channels[k].tobytes(), (f0, k)


def test_object_depth_rejects_motion_of_another_shape():
    with pytest.raises(ValueError, match="next_points of shape"):
        ObjectDepth(1, 0, 0, np.ones((4, 5), np.float32), next_points=np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match="prev_points"):
        ObjectDepth(1, 0, 0, np.ones((4, 5), np.float32), prev_points=np.zeros((4, 5, 3)))
    with pytest.raises(ValueError, match="next_points as a numpy array .* got list"):
        ObjectDepth(1, 0, 0, np.ones((4, 5), np.float32), next_points=np.zeros((4, 5, 3), np.float32).tolist())


def _digest(cap) -> str:
    h = hashlib.sha256()
    for f0, f1, cam, d in sample_pairs(cap, direction="both"):
        s = compute_sample(cap, f0, f1, cam, direction=d)
        for k in sorted(s.channels):
            if k.endswith((".depth", ".depth1")):       # channels added later (their own tests hold them)
                continue
            h.update(k.encode())
            h.update(np.ascontiguousarray(s.channels[k]).tobytes())
        h.update(json.dumps({k: v for k, v in s.meta.items() if k != "generator"}, sort_keys=True).encode())
    return h.hexdigest()[:16]


def test_rigid_samples_are_byte_identical_to_before_per_pixel_motion():
    """Digests of every channel and meta.json (less the generator's version) of rigid scenes,
    both directions, computed with the flow stage as it was before non-rigid objects existed
    (the depth channels, which came later, left out)."""
    assert _digest(default_capture(96, 72, 3)) == "c095586a4c914540"
    assert _digest(AnalyticCapture(random_street(5, 96, 64, 3))) == "8c89f0a3ea332de7"


# -- bad channels through the command line ---------------------------------------------------------

@pytest.fixture(scope="module")
def twist_dir(tmp_path_factory, twist):
    return write_capture(twist[1], tmp_path_factory.mktemp("twist") / "capture")


@pytest.fixture
def cap(tmp_path, twist_dir):
    dst = tmp_path / "capture"
    shutil.copytree(twist_dir, dst)
    return dst


def edit(path, fn):
    ch, (x0, y0), size = read_channels(path)
    ch = fn(dict(ch))
    z = ch["Z"]
    write_channels(path, ch, data_window=(x0, y0, x0 + z.shape[1] - 1, y0 + z.shape[0] - 1), display_size=size)
    return ch


def run_cli(cap, out, capsys, command="from-capture"):
    args = [command, str(cap)] + (["--out", str(out), "--direction", "both"] if command == "from-capture" else [])
    rc = main(args)
    return rc, capsys.readouterr()


def test_good_nonrigid_capture_runs_and_checks(tmp_path, cap, capsys):
    rc, io = run_cli(cap, None, capsys, "check-capture")
    assert rc == 0 and "OK: 3 frames, 1 camera, 3 objects (1 with per-pixel motion)," in io.out, io.out
    rc, io = run_cli(cap, tmp_path / "out", capsys)
    assert rc == 0 and "4 samples" in io.out


def _nan_inside(ch):
    z = ch["Z"]
    r, c = np.argwhere(z > 0)[3]
    x = ch["next.X"].copy()
    x[r, c] = np.nan
    return {**ch, "next.X": x}


def _nan_outside(ch):
    x = np.where(ch["Z"] > 0, ch["next.X"], np.float32(np.nan)).astype(np.float32)
    return {**ch, "next.X": x}


def _inf_prev(ch):
    y = ch["prev.Y"].copy()
    y[ch["Z"] > 0] = np.inf
    return {**ch, "prev.Y": y}


def _drop_next_y(ch):
    return {k: v for k, v in ch.items() if k != "next.Y"}


def _uint_next(ch):
    return {**ch, "next.Z": ch["next.Z"].astype(np.uint32)}


@pytest.mark.parametrize("edit_fn,needles", [
    (_nan_inside, ["next.X/Y/Z is NaN or infinite at 1 pixel(s)"]),
    (_inf_prev, ["prev.X/Y/Z is NaN or infinite"]),
    (_drop_next_y, ["has next.X, next.Z but not next.Y"]),
    (_uint_next, ["channel 'next.Z' is uint, expected float"]),
])
@pytest.mark.parametrize("command", ["from-capture", "check-capture"])
def test_bad_motion_channels_exit_2_naming_the_file(tmp_path, cap, capsys, edit_fn, needles, command):
    path = cap / "frames/000001/cam/objects/1.exr"
    edit(path, edit_fn)
    out = tmp_path / "out"
    rc, io = run_cli(cap, out, capsys, command)
    assert rc == 2, io.err
    assert "Traceback" not in io.err and len(io.err.strip().splitlines()) == 1, io.err
    assert str(path) in io.err
    for n in needles:
        assert n in io.err, io.err
    assert not out.exists() or not any(out.rglob("*"))


def test_nan_outside_the_mask_is_ignored(tmp_path, cap, capsys, twist):
    edit(cap / "frames/000001/cam/objects/1.exr", _nan_outside)
    rc, io = run_cli(cap, tmp_path / "out", capsys)
    assert rc == 0, io.err
    a = compute_sample(DirectoryCapture(cap), "000001", "000002", "cam")
    b = compute_sample(twist[1], "000001", "000002", "cam")
    assert all(a.channels[k].tobytes() == b.channels[k].tobytes() for k in a.channels)


def test_motion_of_a_multi_part_object_file_is_refused(tmp_path, cap, capsys):
    """A window of its own for the motion channels (a second part) is no valid object file."""
    from asdflow_gt.io.exr import write_parts
    path = cap / "frames/000001/cam/objects/1.exr"
    ch, (x0, y0), size = read_channels(path)
    h, w = ch["Z"].shape
    motion = {k: v[:-1] for k, v in ch.items() if k != "Z"}
    write_parts(path, [("depth", {"Z": ch["Z"]}, (x0, y0, x0 + w - 1, y0 + h - 1)),
                       ("motion", motion, (x0, y0, x0 + w - 1, y0 + h - 2))], display_size=size)
    rc, io = run_cli(cap, tmp_path / "out", capsys)
    assert rc == 2 and str(path) in io.err and "single-part" in io.err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*"))


def _drop_prev(ch):
    return {k: v for k, v in ch.items() if not k.startswith("prev.")}


def test_a_missing_group_fails_check_capture_as_it_fails_from_capture(tmp_path, cap, capsys):
    """next.* without prev.* in a middle frame: forward samples are fine, backward ones need prev.*
    there; check-capture with the same --direction finds it first, naming the file."""
    path = cap / "frames/000001/cam/objects/1.exr"
    edit(path, _drop_prev)
    assert main(["check-capture", str(cap)]) == 0                        # forward, the default
    assert main(["from-capture", str(cap), "--out", str(tmp_path / "fwd")]) == 0
    capsys.readouterr()
    assert main(["check-capture", str(cap), "--direction", "both"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "backward flow to frame 000000 needs its prev.X/Y/Z" in err[0]
    assert main(["from-capture", str(cap), "--out", str(tmp_path / "both"), "--direction", "both"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "object 1 moves per pixel" in err[0] and "needs prev.X/Y/Z" in err[0]
    assert not (tmp_path / "both").exists()


def test_a_second_depth_file_of_one_object_is_refused(tmp_path, cap, capsys):
    """7.exr and 007.exr would be the same object: refused, naming both (one was ignored)."""
    folder = cap / "frames/000001/cam/objects"
    shutil.copy(folder / "1.exr", folder / "001.exr")
    capsys.readouterr()
    assert main(["check-capture", str(cap)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a second depth file of object 1" in err[0] and "001.exr" in err[0], err
