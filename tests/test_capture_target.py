"""A capture folder is replaced whole, so a folder holding files no capture writer made is
refused before anything is written or rendered: the user's files survive, exit 2, one line."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from asdflow_gt.capture import write_capture
from asdflow_gt.capture.writer import foreign_entries
from asdflow_gt.cli import main
from asdflow_gt.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def users_files(folder: Path) -> dict:
    """A user's notes and thesis chapter in ``folder``; returns what they hold."""
    files = {folder / "notes.txt": "mine", folder / "thesis" / "ch1.tex": "\\chapter{One}"}
    for p, text in files.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return files


def survived(files: dict) -> bool:
    return all(p.is_file() and p.read_text() == text for p, text in files.items())


def test_write_capture_refuses_a_folder_of_someone_elses_files(small_capture, tmp_path):
    files = users_files(tmp_path / "cap")
    with pytest.raises(InputError, match="not empty and holds no capture"):
        write_capture(small_capture, tmp_path / "cap")
    assert survived(files) and sorted(p.name for p in (tmp_path / "cap").iterdir()) == ["notes.txt", "thesis"]


def test_an_earlier_capture_is_replaced_but_not_with_a_users_file_inside(small_capture, tmp_path):
    cap = tmp_path / "cap"
    write_capture(small_capture, cap)
    assert foreign_entries(cap) == []
    write_capture(small_capture, cap)                          # our own capture: replaced
    camera = next(p for p in (cap / "frames" / "000000").iterdir() if p.is_dir())
    files = users_files(camera)                                 # a user's file deep inside it
    with pytest.raises(InputError, match=r"holds 2 file\(s\) no capture writer made"):
        write_capture(small_capture, cap)
    assert survived(files) and (cap / "capture.json").is_file()
    (camera / "objects" / "x.exr").write_bytes(b"not ours")
    assert "x.exr" in [p.name for p in foreign_entries(cap)]


def test_render_sequence_capture_dir_refuses_before_rendering(tmp_path, capsys):
    files = users_files(tmp_path / "capdir")
    assert main(["render-sequence", "--seed", "0", "--frames", "2", "--cameras", "front", "--resolution", "32x18",
                 "--out", str(tmp_path / "out"), "--capture-dir", str(tmp_path / "capdir")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds no capture" in err[0] and str(tmp_path / "capdir") in err[0], err
    assert survived(files) and not (tmp_path / "out").exists()


def test_the_analytic_example_refuses_a_folder_of_someone_elses_files(tmp_path):
    files = users_files(tmp_path / "capdir")
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "analytic_capture.py"), str(tmp_path / "capdir")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "holds no capture" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and survived(files)


def test_blender_capture_refuses_before_blender_starts(tmp_path, capsys):
    blend = tmp_path / "scene.blend"
    blend.write_bytes(b"BLENDER-v500" + b"\0" * 64)             # looks like a .blend to the first check
    files = users_files(tmp_path / "capdir")
    code = main(["blender-capture", str(blend), "--out", str(tmp_path / "capdir")])
    err = capsys.readouterr().err
    assert code == 2 and "holds no capture" in err and survived(files), err
