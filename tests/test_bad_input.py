"""Bad captures: one clear error naming the file, exit code 2, no traceback, nothing written."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest

from asdflow_gt.cli import main
from asdflow_gt.io.exr import read_channels, write_channels
from asdflow_gt.errors import InputError


@pytest.fixture
def cap(tmp_path, capture_dir):
    dst = tmp_path / "capture"
    shutil.copytree(capture_dir, dst)
    return dst


def run(cap, out, *extra):
    return main(["from-capture", str(cap), "--out", str(out), "--cameras", "front", *extra])


def files(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()) if root.exists() else []


def edit_depth(path, fn):
    ch, (x0, y0), size = read_channels(path)
    z = fn(ch["Z"].copy())
    w, h = z.shape[1], z.shape[0]
    write_channels(path, {"Z": z}, data_window=(x0, y0, x0 + w - 1, y0 + h - 1), display_size=size)


def expect_error(capsys, rc, *needles):
    err = capsys.readouterr().err
    assert rc == 2
    assert "Traceback" not in err
    for n in needles:
        assert n in err, err
    return err


def test_good_capture_runs(tmp_path, cap, capsys):
    assert run(cap, tmp_path / "out") == 0
    assert "2 samples" in capsys.readouterr().out
    assert len(files(tmp_path / "out")) == 4


def test_nan_depth(tmp_path, cap, capsys):
    p = cap / "frames/000001/front/depth.exr"
    edit_depth(p, lambda z: np.where(np.arange(z.size).reshape(z.shape) < 5, np.nan, z).astype(np.float32))
    rc = run(cap, tmp_path / "out")
    expect_error(capsys, rc, str(p), "5 NaN pixel(s)")
    # the first sample needs frame 1 as its target, so nothing at all is written
    assert files(tmp_path / "out") == []


def test_negative_object_depth(tmp_path, cap, capsys):
    p = cap / "frames/000002/front/objects/20.exr"
    edit_depth(p, lambda z: np.where(z > 0, -z, z).astype(np.float32))
    rc = run(cap, tmp_path / "out")
    expect_error(capsys, rc, str(p), "negative")
    # the sample 0 -> 1 was complete before the bad frame was reached, but a failed run writes nothing
    assert files(tmp_path / "out") == []
    assert not (tmp_path / "out").exists()


def test_non_orthonormal_rotation(tmp_path, cap, capsys):
    p = cap / "frames/000000/poses.json"
    poses = json.loads(p.read_text())
    poses["objects"]["11"]["world_from_object"][0][0] = 1.1
    p.write_text(json.dumps(poses))
    rc = run(cap, tmp_path / "out")
    expect_error(capsys, rc, str(p), "objects.11", "not orthonormal")


def test_reflection_is_rejected(tmp_path, cap, capsys):
    p = cap / "frames/000000/poses.json"
    poses = json.loads(p.read_text())
    m = np.array(poses["world_from_camera"]["front"])
    m[:3, 0] *= -1
    poses["world_from_camera"]["front"] = m.tolist()
    p.write_text(json.dumps(poses))
    err = expect_error(capsys, run(cap, tmp_path / "out"), "world_from_camera.front: rotation determinant")
    assert err.count("world_from_camera") == 1, err


def test_shape_mismatch(tmp_path, cap, capsys):
    p = cap / "frames/000000/front/instance.png"
    cv2.imwrite(str(p), np.zeros((10, 12), np.uint16))
    expect_error(capsys, run(cap, tmp_path / "out"), str(p), "expected shape (72, 96)")


def test_missing_file(tmp_path, cap, capsys):
    p = cap / "frames/000000/front/background.exr"
    p.unlink()
    expect_error(capsys, run(cap, tmp_path / "out"), str(p), "missing")


def test_missing_capture(tmp_path, capsys):
    expect_error(capsys, run(tmp_path / "nope", tmp_path / "out"), "nope", "missing")


@pytest.mark.parametrize("cut", [0.02, 0.1, 0.5, 0.98])
def test_truncated_exr(tmp_path, cap, capsys, cut):
    for p in (cap / "frames/000000/front/depth.exr", next((cap / "frames/000000/front/objects").glob("*.exr"))):
        data = p.read_bytes()
        p.write_bytes(data[: int(len(data) * cut)])
        err = expect_error(capsys, run(cap, tmp_path / "out"), str(p), "cannot read EXR", "truncated or not an EXR?")
        assert len(err.strip().splitlines()) == 1 and err.count(str(p)) == 1, err
        assert not (tmp_path / "out").exists()
        p.write_bytes(data)


@pytest.mark.parametrize("cut", [0.05, 0.5, 0.999])
def test_a_truncated_exr_is_never_read_as_empty(tmp_path, cut):
    """OpenEXR gives a file cut after its header no parts at all (no error): both readers say so."""
    from asdflow_gt.io.exr import read_parts
    p = tmp_path / "a.exr"
    write_channels(p, {"Z": np.ones((12, 16), np.float32), "id": np.ones((12, 16), np.uint32)})
    p.write_bytes(p.read_bytes()[: int(p.stat().st_size * cut)])
    for read in (read_channels, read_parts):
        with pytest.raises(InputError, match="cannot read EXR .*truncated or not an EXR"):
            read(p)


def test_instance_pixel_outside_amodal_mask(tmp_path, cap, capsys):
    p = cap / "frames/000000/front/instance.png"
    inst = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    inst[0:6, 0:6] = 13          # far from object 13's amodal mask
    cv2.imwrite(str(p), inst)
    expect_error(capsys, run(cap, tmp_path / "out"), "objects/13.exr", "outside its amodal mask")


def test_visible_id_without_pose(tmp_path, cap, capsys):
    p = cap / "frames/000000/poses.json"
    poses = json.loads(p.read_text())
    del poses["objects"]["20"]
    p.write_text(json.dumps(poses))
    expect_error(capsys, run(cap, tmp_path / "out"), "objects/20.exr", "not listed in poses.json")


def test_bad_capture_json(tmp_path, cap, capsys):
    p = cap / "capture.json"
    raw = json.loads(p.read_text())
    raw["cameras"]["front"]["K"] = [[1, 0], [0, 1]]
    p.write_text(json.dumps(raw))
    expect_error(capsys, run(cap, tmp_path / "out"), str(p), "cameras.front")


def test_unknown_camera_and_bad_frames(tmp_path, cap, capsys):
    expect_error(capsys, main(["from-capture", str(cap), "--out", str(tmp_path), "--cameras", "left"]), "--cameras names unknown camera 'left'")
    expect_error(capsys, main(["from-capture", str(cap), "--out", str(tmp_path), "--frames", "x:y"]), "--frames")


def test_overflow_policy_from_the_cli(tmp_path, cap, capsys):
    assert run(cap, tmp_path / "drop", "--levels", "3", "--frames", "0:2") == 0
    meta = json.loads((tmp_path / "drop/analytic_0000/front/000000.meta.json").read_text())
    assert meta["levels"] == [0, 1, 2]
    assert sorted(d["instance_id"] for d in meta["dropped_objects"]) == [12, 13]
    assert "2 dropped" in capsys.readouterr().out
    # verify judges the drops against the levels the samples were made with, not M7
    assert main(["verify", str(tmp_path / "drop")]) == 0
    capsys.readouterr()
    mp = tmp_path / "drop/analytic_0000/front/000000.meta.json"
    meta["generator"]["options"]["levels"] = 8                  # as if M3 .. M7 had been there to keep them
    mp.write_text(json.dumps(meta))
    assert main(["verify", str(tmp_path / "drop")]) == 1
    assert "object 12 dropped at level 3, which the sample has (levels: M0 .. M7)" in capsys.readouterr().out
    rc = run(cap, tmp_path / "err", "--levels", "3", "--overflow", "error")
    err = expect_error(capsys, rc, "object 12 lands at occlusion level 3",
                       "sequence analytic_0000, camera front, frame 000000 -> 000001 (forward)")
    assert len(err.strip().splitlines()) == 1 and "(--overflow drop drops and records such objects)" in err
    assert files(tmp_path / "err") == []


def test_an_earlier_sample_survives_a_failed_rerun(tmp_path, cap, capsys):
    out = tmp_path / "out"
    assert run(cap, out) == 0
    before = {p: (out / p).read_bytes() for p in files(out)}
    (cap / "frames/000002/front/depth.exr").write_bytes(b"not an exr")
    assert run(cap, out) == 2
    assert {p: (out / p).read_bytes() for p in files(out)} == before


def test_cli_subprocess_has_no_traceback(tmp_path, cap):
    (cap / "frames/000000/front/depth.exr").unlink()
    r = subprocess.run([sys.executable, "-m", "asdflow_gt.cli", "from-capture", str(cap), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "depth.exr: file is missing" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_frames_must_be_decimal_strings(tmp_path, cap, capsys):
    p = cap / "capture.json"
    raw = json.loads(p.read_text())
    raw["frames"] = ["000000", "frame1", "000002"]
    p.write_text(json.dumps(raw))
    expect_error(capsys, run(cap, tmp_path / "out"), str(p), "key 'frames[1]'", "frame1")


@pytest.mark.parametrize("args", [["verify", "{x}"], ["stats", "{x}", "--out", "{o}"], ["show", "{x}", "--out", "{o}.png"],
                                  ["evaluate", "--gt", "{x}", "--pred", "{t}"], ["track", "{x}", "--out", "{o}.json"],
                                  ["baseline", "mean", "--data", "{x}", "--out", "{o}"], ["pack", "{x}", "--out", "{o}"],
                                  ["export", "{x}", "--format", "kitti", "--out", "{o}"],
                                  ["build-split", "{x}.yaml", "--out", "{o}"], ["render-sequence", "--scene", "{x}.yaml", "--out", "{o}"]])
@pytest.mark.slow
def test_every_command_reports_a_missing_input_in_one_line(tmp_path, args):
    """Exit code 2, exactly one line on stderr naming the missing path, nothing written."""
    x, o = tmp_path / "missing", tmp_path / "out"
    argv = [a.format(x=x, o=o, t=tmp_path) for a in args]
    r = subprocess.run([sys.executable, "-m", "asdflow_gt.cli", *argv], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(x) in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_library_errors_speak_of_parameters_and_the_cli_of_options(tmp_path, cap, capsys):
    from asdflow_gt.capture import DirectoryCapture
    from asdflow_gt.errors import InputError
    from asdflow_gt.pipeline import run_capture
    with pytest.raises(InputError) as exc:
        run_capture(DirectoryCapture(cap), tmp_path / "lib", frames="5:9")
    assert str(exc.value).startswith("frames '5:9' selects 0 of the capture's 3 frames") and "--" not in str(exc.value)
    err = expect_error(capsys, run(cap, tmp_path / "cli", "--frames", "5:9"), "--frames '5:9' selects 0")
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "cli").exists() and not (tmp_path / "lib").exists()
