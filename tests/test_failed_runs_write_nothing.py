"""A command that fails on bad input leaves nothing under its --out, keeps what was there, and
prints exactly one line on stderr. Run as the user runs it: the installed CLI in a
subprocess, so native libraries' own stderr output is seen too."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from asdflow_gt.io.exr import read_channels, write_channels

CLI = [sys.executable, "-m", "asdflow_gt.cli"]


def cli(*args, cwd=None):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd)


def files(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()} \
        if root.exists() else {}


def one_line_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def truncate(path: Path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def nan_depth(path: Path):
    ch, (x0, y0), size = read_channels(path)
    z = ch["Z"].copy()
    z[z.shape[0] // 2, z.shape[1] // 2] = np.nan
    write_channels(path, {"Z": z}, data_window=(x0, y0, x0 + z.shape[1] - 1, y0 + z.shape[0] - 1),
                   display_size=size)


@pytest.fixture
def cap(tmp_path, capture_dir):
    dst = tmp_path / "capture"
    shutil.copytree(capture_dir, dst)
    return dst


@pytest.mark.parametrize("damage", [nan_depth, truncate], ids=["nan", "truncated"])
def test_from_capture_last_frame_bad_writes_nothing(tmp_path, cap, damage):
    bad = cap / "frames/000002/back/depth.exr"
    damage(bad)
    out = tmp_path / "out"
    r = cli("from-capture", cap, "--out", out, "--direction", "both")
    one_line_error(r, str(bad))
    assert not out.exists()


def test_from_capture_failure_keeps_earlier_samples_of_other_captures(tmp_path, cap):
    out = tmp_path / "out"
    other = tmp_path / "other"
    shutil.copytree(cap, other)
    raw = (other / "capture.json").read_text().replace('"sequence": "', '"sequence": "other_')
    (other / "capture.json").write_text(raw)
    assert cli("from-capture", other, "--out", out).returncode == 0
    assert cli("from-capture", cap, "--out", out).returncode == 0
    before = files(out)
    nan_depth(cap / "frames/000002/back/depth.exr")
    one_line_error(cli("from-capture", cap, "--out", out))
    assert files(out) == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_from_capture_into_an_existing_non_directory(tmp_path, cap):
    f = tmp_path / "file"
    f.write_text("keep me")
    one_line_error(cli("from-capture", cap, "--out", f), str(f))
    assert f.read_text() == "keep me"
    one_line_error(cli("from-capture", cap, "--out", "/dev/null"), "/dev/null", "not a folder")


@pytest.fixture(scope="module")
def samples(tmp_path_factory, capture_dir):
    """Good samples (both directions) and a copy whose last forward sample's EXR is truncated."""
    root = tmp_path_factory.mktemp("samples")
    good = root / "good"
    assert cli("from-capture", capture_dir, "--out", good, "--direction", "both").returncode == 0
    bad = root / "bad"
    shutil.copytree(good, bad)
    last = sorted(p for p in bad.rglob("*.flow.exr") if ".backward." not in p.name)[-1]
    truncate(last)
    pred = root / "pred"
    assert cli("baseline", "mean", "--data", good, "--out", pred).returncode == 0
    return good, bad, last, pred


@pytest.mark.parametrize("command", [
    ["stats", "{bad}", "--out", "{out}"],
    ["evaluate", "--gt", "{bad}", "--pred", "{pred}", "--out", "{out}/report.json"],
    ["track", "{bad}", "--out", "{out}/track.json", "--pictures", "{out}/pictures"],
    ["baseline", "mean", "--data", "{bad}", "--out", "{out}"],
    ["export", "{bad}", "--format", "kitti", "--out", "{out}", "--missing-rgb", "grey"],
    ["export", "{bad}", "--format", "flo", "--out", "{out}"],
    ["export", "{bad}", "--format", "asd", "--out", "{out}", "--missing-rgb", "grey"],
    ["pack", "{bad}", "--out", "{out}"],
], ids=lambda c: "-".join(c[:3]) if c[0] == "export" else c[0])
def test_reading_commands_with_a_bad_last_sample_write_nothing(tmp_path, samples, command):
    good, bad, last, pred = samples
    out = tmp_path / "out"
    args = [a.format(bad=bad, out=out, pred=pred) for a in command]
    r = cli(*args)
    one_line_error(r, last.name)
    assert not out.exists(), sorted(files(out))


def test_failed_commands_keep_what_was_in_out(tmp_path, samples):
    good, bad, last, pred = samples
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("written before")
    for args in (["stats", bad, "--out", out], ["baseline", "mean", "--data", bad, "--out", out]):
        one_line_error(cli(*args))
        assert files(out) == {"mine.txt": b"written before"}


def test_render_sequence_with_a_broken_mesh_writes_nothing(tmp_path):
    scenes = Path(__file__).resolve().parents[1] / "examples" / "scenes"
    shutil.copy(scenes / "by_hand.yaml", tmp_path / "by_hand.yaml")
    (tmp_path / "box.obj").write_bytes(b"garbage\x00\x01")
    out = tmp_path / "new" / "out"
    r = cli("render-sequence", "--scene", tmp_path / "by_hand.yaml", "--out", out, "--frames", "2",
            "--resolution", "64x48")
    one_line_error(r, "box.obj")
    assert not (tmp_path / "new").exists()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals as on Linux")
def test_sigterm_cleans_up_like_ctrl_c(tmp_path):
    """``kill PID`` (SIGTERM) of a run that is writing its samples: exit 143, no staging folder,
    no --out, and what the folder above held is kept."""
    import os
    import signal
    import time
    from asdflow_gt.analytic import default_capture
    from asdflow_gt.capture import write_capture
    cap = write_capture(default_capture(160, 120, 30), tmp_path / "cap")
    (tmp_path / "keep.txt").write_text("keep")
    proc = subprocess.Popen([*CLI, "from-capture", str(cap), "--out", str(tmp_path / "run"), "--direction", "both"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.monotonic()
        while proc.poll() is None and time.monotonic() - t0 < 120:
            stage = next(tmp_path.glob(".run.staging-*"), None)
            if stage is not None and any(p.is_file() for p in stage.rglob("*")):
                break                               # samples are being written
            time.sleep(0.02)
        assert proc.poll() is None, "the run ended before it was stopped"
        os.kill(proc.pid, signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in proc.stderr.read()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cap", "keep.txt"]
