"""No command deletes what it did not write; what killed runs left is removed by the next run and
reported by verify; an output that may not be written is bad input (one line, exit 2).

Every path option of every command is listed here as read or written (a new one fails
:func:`test_every_path_option_is_listed` until it is), and every written one is run with a user's
files in its place. Tiny inputs, in-process: commands that render are refused before they do.
"""
from __future__ import annotations

import builtins
import errno
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import click
import pytest

from asdflow_gt.cli import COMMANDS, cli, main
from asdflow_gt.io import MARKER
from dataset_helpers import make_samples

ROOT = Path(__file__).resolve().parents[1]
KEY = "analytic_0000/front/000000"
USER_FILES = {"notes.txt": "my notes", "thesis/ch1.tex": "\\chapter{One}"}

#: (command, parameter) of every path the commands read
READ = {("baseline", "data"), ("blender-capture", "scene"), ("build-split", "split"), ("check-capture", "capture"),
        ("evaluate", "gt"), ("evaluate", "pred"), ("export", "data"), ("from-capture", "capture"),
        ("pack", "data"), ("point-tracks", "capture"), ("realism", "external"), ("render-sequence", "scene_file"),
        ("show", "tracks_file"), ("stats", "data"), ("stats", "kitti"), ("track", "data"), ("verify", "data")}

SPLIT = """format: asdflow-split/1
name: tiny
seed: 5
sequences: 1
frames: 2
cameras: [front]
resolution: 32x24
source: analytic
"""


@pytest.fixture(scope="module")
def env(tmp_path_factory, capture_dir):
    """Forward samples, a prediction of them, a split file, a file that looks like a .blend."""
    root = tmp_path_factory.mktemp("never-delete")
    samples = make_samples(root / "samples", "forward")
    assert main(["baseline", "mean", "--data", str(samples), "--out", str(root / "pred")]) == 0
    (root / "split.yaml").write_text(SPLIT)
    (root / "street.blend").write_bytes(b"BLENDER-v300")
    (root / "external").mkdir()
    return {"root": root, "samples": samples, "pred": root / "pred", "capture": capture_dir,
            "split": root / "split.yaml", "blend": root / "street.blend", "external": root / "external"}


def _render(*more):
    return ["render-sequence", "--seed", "0", "--frames", "2", "--resolution", "32x24", "--no-pictures", *more]


# (command, parameter) of every path a command writes -> (argv, folder that gets the user's files,
# outcome) for a fresh folder ``t``: 'refused' (exit 2, one line naming the folder), 'kept' (exit 0),
# or 'stopped' (exit 2 for another reason, before it writes)
def _cases(e, t):
    return {
        ("baseline", "out"): (["baseline", "mean", "--data", e["samples"], "--out", t / "o"], t / "o", "refused"),
        ("blender-capture", "out"): (["blender-capture", e["blend"], "--out", t / "o"], t / "o", "refused"),
        ("build-split", "out"): (["build-split", e["split"], "--out", t / "o", "-q"], t / "o", "refused"),
        ("evaluate", "out"): (["evaluate", "--gt", e["samples"], "--pred", e["pred"], "--out", t / "o" / "r.json"],
                              t / "o", "kept"),
        ("export", "out"): (["export", e["samples"], "--format", "flo", "--out", t / "o"], t / "o", "refused"),
        ("from-capture", "out"): (["from-capture", e["capture"], "--out", t / "o", "--frames", "0:2",
                                   "--cameras", "front"], t / "o", "kept"),
        ("pack", "out"): (["pack", e["samples"], "--out", t / "o"], t / "o", "refused"),
        ("point-tracks", "out"): (["point-tracks", e["capture"], "--out", t / "o", "--n", "16"], t / "o", "kept"),
        ("realism", "out"): (["realism", "--external", e["external"], "--out", t / "o"], t / "o", "stopped"),
        # --out is kept as a whole; its folder of the sequence is replaced, and refused before rendering
        ("render-sequence", "out"): (_render("--out", t / "o"), t / "o" / "town_0000", "refused"),
        ("render-sequence", "capture_dir"): (_render("--out", t / "s", "--capture-dir", t / "o"), t / "o", "refused"),
        ("render-sequence", "save_scene"): (_render("--out", t / "s", "--capture-dir", t / "o",
                                                    "--save-scene", t / "k" / "scene.yaml"), t / "k", "stopped"),
        ("show", "out"): (["show", e["samples"], KEY, "--out", t / "o" / "p.png"], t / "o", "kept"),
        ("stats", "out"): (["stats", e["samples"], "--out", t / "o"], t / "o", "kept"),
        ("track", "out"): (["track", e["samples"], "--out", t / "o" / "r.json"], t / "o", "kept"),
        ("track", "pictures"): (["track", e["samples"], "--out", t / "r.json", "--pictures", t / "o"], t / "o", "kept"),
    }


WRITTEN = sorted(_cases({k: Path(k) for k in ("samples", "pred", "capture", "split", "blend", "external")},
                        Path("t")))


def path_parameters():
    """(command, parameter) of every path option and argument of the command line."""
    return {(name, p.name) for name in COMMANDS for p in cli.get_command(None, name).params
            if isinstance(p.type, click.Path)}


def put_user_files(folder: Path) -> None:
    for rel, text in USER_FILES.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)


def assert_user_files(folder: Path) -> None:
    assert {rel: (folder / rel).read_text() for rel in USER_FILES if (folder / rel).is_file()} == USER_FILES


def one_error_line(capsys) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def test_every_path_option_is_listed():
    assert path_parameters() == READ | set(WRITTEN)


@pytest.mark.parametrize("case", WRITTEN, ids=["/".join(c) for c in WRITTEN])
def test_user_files_survive(env, tmp_path, capsys, case):
    argv, folder, outcome = _cases(env, tmp_path)[case]
    put_user_files(folder)
    if case[0] == "render-sequence":
        put_user_files(tmp_path / "o")             # the capture folder (or the sequence's) of someone else
    rc = main([str(a) for a in argv])
    if outcome == "kept":
        assert rc == 0, capsys.readouterr().err
    else:
        assert rc == 2
        line = one_error_line(capsys)
        if outcome == "refused":
            assert str(folder) in line and "not empty" in line, line
    assert_user_files(folder)


def test_a_marked_output_is_replaced_and_one_of_another_command_refused(env, tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["pack", str(env["samples"]), "--out", str(out)]) == 0
    assert main(["pack", str(env["samples"]), "--out", str(out), "--shard-size", "1"]) == 0     # its own: replaced
    assert main(["export", str(env["samples"]), "--format", "flo", "--out", str(out)]) == 2
    assert "output of another command (data set, says its .asdflow-output)" in one_error_line(capsys)
    (out / "notes.txt").write_text("mine")                 # put into an earlier output of the same command
    assert main(["pack", str(env["samples"]), "--out", str(out)]) == 2
    assert "did not write (notes.txt)" in one_error_line(capsys)
    assert (out / MARKER).is_file() and (out / "notes.txt").read_text() == "mine"


def example(name: str):
    """The module ``examples/{name}.py``."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(f"example_{name}", ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_an_example_refuses_a_folder_of_user_files(tmp_path, capsys):
    put_user_files(tmp_path / "cap")
    assert example("analytic_capture").main([str(tmp_path / "cap"), "--size", "32x24", "--frames", "2"]) == 2
    assert str(tmp_path / "cap") in one_error_line(capsys)
    assert_user_files(tmp_path / "cap")


# --- left-overs of killed runs

def dead_pid() -> int:
    """The pid of a process that was killed with -9 (and reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    p.kill()
    p.wait()
    return p.pid


def test_leftovers_of_a_killed_run_are_reported_then_removed(env, tmp_path, capsys):
    data = tmp_path / "data"
    assert main(["pack", str(env["samples"]), "--out", str(data)]) == 0
    pid = dead_pid()
    stage = tmp_path / f".data.staging-{pid}"
    (stage / "x").mkdir(parents=True)
    temp = data / f".manifest.tmp{pid}.json"
    temp.write_text("{")
    alive = tmp_path / f".data.staging-{os.getppid()}"        # a run still going: not a left-over
    others = [tmp_path / f".other.staging-{pid}", tmp_path / f".data.staging-{pid}x", tmp_path / "notes.staging-1"]
    for p in (alive, *others):
        p.mkdir()
    capsys.readouterr()
    assert main(["verify", str(data)]) == 1
    out = capsys.readouterr().out
    assert f"{stage}: left-over staging folder of a killed run (pid {pid}); the next run into this output " \
           f"removes it" in out, out
    assert f"{temp}: left-over temporary file of a killed run" in out
    assert str(alive) not in out and not any(str(p) in out for p in others)
    assert main(["pack", str(env["samples"]), "--out", str(data)]) == 0
    assert not stage.exists() and not temp.exists()
    assert alive.is_dir() and all(p.is_dir() for p in others)
    alive.rmdir()
    assert main(["verify", str(data)]) == 0


def test_a_temporary_file_beside_a_file_output_is_removed(env, tmp_path):
    pid = dead_pid()
    (tmp_path / "o").mkdir()
    temp, keep = tmp_path / "o" / f".p.tmp{pid}.png", tmp_path / "o" / f".q.tmp{pid}.png"
    temp.write_bytes(b"half")
    keep.write_bytes(b"another file's")
    assert main(["show", str(env["samples"]), KEY, "--out", str(tmp_path / "o" / "p.png")]) == 0
    assert not temp.exists() and keep.exists()          # only the temporary files of that output


# --- an output that may not be written

@pytest.fixture
def locked(tmp_path, monkeypatch):
    """A folder in which creating, writing or renaming anything fails with EACCES (as a read-only
    folder does for a user without the right; root ignores permission bits)."""
    root = tmp_path / "locked"
    root.mkdir()

    def inside(p) -> bool:
        try:
            s = os.path.abspath(os.fsdecode(p))
        except TypeError:
            return False
        return s == str(root) or s.startswith(str(root) + os.sep)

    def deny(p):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fsdecode(p))

    real = {"mkdir": os.mkdir, "open": builtins.open, "os_open": os.open, "replace": os.replace, "rename": os.rename}

    def mkdir(p, *a, **k):            # an existing folder is still "exists", as the system says
        return deny(p) if inside(p) and not os.path.isdir(p) else real["mkdir"](p, *a, **k)

    def open_(f, mode="r", *a, **k):
        if isinstance(f, (str, bytes, os.PathLike)) and set(mode) & set("wax+") and inside(f):
            deny(f)
        return real["open"](f, mode, *a, **k)

    def os_open(p, flags, *a, **k):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and inside(p):
            deny(p)
        return real["os_open"](p, flags, *a, **k)

    def move(name):
        return lambda src, dst, *a, **k: deny(dst) if inside(dst) or inside(src) else real[name](src, dst, *a, **k)
    monkeypatch.setattr(os, "mkdir", mkdir)
    monkeypatch.setattr(builtins, "open", open_)
    monkeypatch.setattr(io, "open", open_)
    monkeypatch.setattr(os, "open", os_open)
    monkeypatch.setattr(os, "replace", move("replace"))
    monkeypatch.setattr(os, "rename", move("rename"))
    return root


UNWRITABLE = {
    "from-capture": lambda e, o: ["from-capture", e["capture"], "--out", o, "--frames", "0:2", "--cameras", "front"],
    "show": lambda e, o: ["show", e["samples"], KEY, "--out", o / "p.png"],
    "build-split": lambda e, o: ["build-split", e["split"], "--out", o, "-q"],
    "track": lambda e, o: ["track", e["samples"], "--out", o / "r.json"],
    "track --pictures": lambda e, o: ["track", e["samples"], "--out", o.parent.parent / "r.json", "--pictures", o],
    "export": lambda e, o: ["export", e["samples"], "--format", "flo", "--out", o],
    "pack": lambda e, o: ["pack", e["samples"], "--out", o],
    "point-tracks": lambda e, o: ["point-tracks", e["capture"], "--out", o, "--n", "16"],
    "baseline": lambda e, o: ["baseline", "mean", "--data", e["samples"], "--out", o],
    "stats": lambda e, o: ["stats", e["samples"], "--out", o],
    "evaluate": lambda e, o: ["evaluate", "--gt", e["samples"], "--pred", e["pred"], "--out", o / "r.json"],
    "render-sequence": lambda e, o: _render("--out", o),
    "render-sequence --capture-dir": lambda e, o: _render("--out", o.parent.parent / "s", "--capture-dir", o),
}


@pytest.mark.parametrize("name", sorted(UNWRITABLE))
def test_an_unwritable_output_is_one_line_of_bad_input(env, locked, capsys, name):
    out = locked / "out"
    assert main([str(a) for a in UNWRITABLE[name](env, out)]) == 2
    line = one_error_line(capsys)
    assert "Permission denied" in line and str(out) in line, line
    assert list(locked.iterdir()) == []


@pytest.mark.parametrize("name", ["articulated_picture", "realism_pictures"])
def test_an_example_with_an_unwritable_output_is_one_line(locked, capsys, name):
    out = locked / "out"
    target = out / "p.png" if name == "articulated_picture" else out
    assert example(name).main(str(target)) == 2          # before it renders
    line = one_error_line(capsys)
    assert "Permission denied" in line and str(out) in line, line


def test_a_read_only_folder_for_real(env, tmp_path):
    """The same through the file system: the command runs without the capability that lets root
    write anywhere, into a folder without write permission."""
    capsh = shutil.which("capsh")
    if capsh is None:
        pytest.skip("capsh (libcap) is not installed: no way to drop root's override of permissions")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        probe = subprocess.run([capsh, "--drop=cap_dac_override", "--", "-c", f"touch {ro}/probe"],
                               capture_output=True)
        if probe.returncode == 0:
            pytest.skip("dropping cap_dac_override does not stop writes here (not root, or no capabilities)")
        r = subprocess.run([capsh, "--drop=cap_dac_override", "--", "-c",
                            f"exec {sys.executable} -m asdflow_gt.cli show {env['samples']} {KEY} --out {ro}/p.png"],
                           capture_output=True, text=True, cwd=ROOT, timeout=120)
    finally:
        ro.chmod(0o755)
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1, r.stderr
    assert f"{ro}/p.png" in err[0] and "cannot write here (Permission denied)" in err[0], err
    assert list(ro.iterdir()) == []
