"""The hostile corpus (tests/hostile/make.py) through every command that reads each kind of file.

Every case takes the place of one valid file in a tiny capture, sample directory, lone shard or
prediction folder; every command that reads that file must answer exit 2 (``verify``: 1 or 2)
with one line on stderr naming the file, write nothing, and take under 2 s. A few cases run in a
process of their own to measure peak resident memory against the same command on valid input.
"""
from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tarfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from asdflow_gt.cli import main
from asdflow_gt.io.exr import read_channels
from dataset_helpers import add_rgb, make_samples

HERE = Path(__file__).parent
KEY = "analytic_0000/front/000000"
_spec = importlib.util.spec_from_file_location("hostile_make", HERE / "hostile" / "make.py")
corpus_maker = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(corpus_maker)

#: where a role's file stands in the valid input
CAPTURE_FILES = {"capture.depth": "frames/000000/front/depth.exr",
                 "capture.background": "frames/000000/front/background.exr",
                 "capture.semantic": "frames/000000/front/semantic.png",
                 "capture.object": None,           # the first object file of the frame
                 "capture.instance": "frames/000000/front/instance.png",
                 "capture.rgb": "frames/000000/front/rgb.png",
                 "capture.json": "capture.json"}
SAMPLE_FILES = {"sample.flow": f"{KEY}.flow.exr", "sample.meta": f"{KEY}.meta.json", "sample.rgb": f"{KEY}.rgb.png"}


@pytest.fixture(scope="module")
def world(tmp_path_factory, capture_dir):
    """The corpus, and the valid inputs its cases replace a file of."""
    root = tmp_path_factory.mktemp("hostile")
    depth = read_channels(capture_dir / CAPTURE_FILES["capture.depth"], names=["Z"])[0]["Z"]
    cases = corpus_maker.make(root / "corpus", width=96, height=72, key=KEY, depth=depth)
    cap = root / "capture"
    shutil.copytree(capture_dir, cap)
    samples = add_rgb(make_samples(root / "samples", direction="forward"))
    preds = root / "preds"
    assert main(["baseline", "mean", "--data", str(samples), "--out", str(preds)]) == 0
    assert main(["pack", str(samples), "--out", str(root / "data")]) == 0
    # the capture must hold what the cases replace: give frame 0 an rgb.png of its own
    shutil.copy(next(samples.rglob("*.rgb.png")), cap / CAPTURE_FILES["capture.rgb"])
    return {"cases": cases, "capture": cap, "samples": samples, "preds": preds, "data": root / "data", "root": root}


def _commands(role: str, data: Path, out: Path, world) -> list[list[str]]:
    """Every command that reads a file of ``role`` from ``data`` (its outputs under ``out``)."""
    if role.startswith("capture"):
        return [["check-capture", str(data)], ["from-capture", str(data), "--out", str(out / "s")]]
    if role == "split.yaml":
        return [["build-split", str(data), "--out", str(out / "d")]]
    if role == "scene.yaml":
        return [["render-sequence", "--scene", str(data), "--out", str(out / "o")],
                ["render-sequence", "--scene", str(data), "--out", str(out / "o"), "--capture-dir", str(out / "c")]]
    if role == "prediction":
        return [["evaluate", "--gt", str(world["samples"]), "--pred", str(data), "--out", str(out / "r.json")],
                ["baseline", "mean", "--data", str(world["samples"]), "--masks", str(data), "--out", str(out / "b")]]
    cmds = [["verify", str(data)],
            ["show", str(data), KEY, "--out", str(out / "p.png")],
            ["stats", str(data), "--out", str(out / "st")],
            ["pack", str(data), "--out", str(out / "d")],
            ["track", str(data), "--out", str(out / "t.json")],
            ["baseline", "mean", "--data", str(data), "--out", str(out / "b")],
            ["evaluate", "--gt", str(data), "--pred", str(world["preds"]), "--out", str(out / "r.json")]]
    cmds += [["export", str(data), "--format", f, "--out", str(out / f"e_{f}")] for f in ("kitti", "sintel", "flo", "asd")]
    return cmds


def _place(world, name: str, role: str, path: Path, where: Path) -> tuple[Path, str]:
    """A copy of the valid input with ``path`` in the place of a file of ``role``; returns (the
    input, the name the message must carry)."""
    if role in ("shard", "split.yaml", "scene.yaml"):
        return path, path.name                      # a lone shard, a split or scene file: the file is the input
    if role == "dataset.manifest":
        data = where / "data"
        shutil.copytree(world["data"], data)
        target = data / "manifest.json"
        target.unlink()
        os.symlink(path, target) if path.stat().st_size > 1 << 24 else shutil.copy(path, target)
        return data, target.name
    if role == "prediction":
        preds = where / "preds"
        shutil.copytree(world["preds"], preds)
        target = preds / f"{KEY}.flow.exr"
    elif role.startswith("capture"):
        preds = where / "capture"
        shutil.copytree(world["capture"], preds)
        rel = CAPTURE_FILES[role]
        target = sorted((preds / "frames/000000/front/objects").glob("*.exr"))[0] if rel is None else preds / rel
    else:
        preds = where / "samples"
        shutil.copytree(world["samples"], preds)
        target = preds / SAMPLE_FILES[role]
    target.unlink(missing_ok=True)
    os.symlink(path, target) if path.stat().st_size > 1 << 24 else shutil.copy(path, target)
    return preds, target.name


def _as_shard(samples: Path, where: Path) -> Path:
    """The sample directory ``samples`` as one tar (members ``{key}.{ext}``, a key's adjacent)."""
    shard = where / "shard-000000.tar"
    with tarfile.open(shard, "w", format=tarfile.PAX_FORMAT) as tf:
        for p in sorted(p for p in samples.rglob("*") if p.is_file() and not p.name.startswith(".")):
            tf.add(p.resolve(), arcname=p.relative_to(samples).as_posix())
    return shard


#: every case; a sample's file also inside a shard (a member that declares too much is huge_meta.tar,
#: without writing a gigabyte into a tar)
CASE_NAMES = sorted(corpus_maker.CASES) + [f"{n} in a shard" for n, r in sorted(corpus_maker.CASES.items())
                                           if r.startswith("sample.") and n != "huge.json"]


@pytest.mark.parametrize("name", CASE_NAMES)
def test_every_case_through_every_command_that_reads_it(world, name, tmp_path, capsys):
    name, in_shard = name.removesuffix(" in a shard"), name.endswith(" in a shard")
    role, path = next((r, p) for n, r, p in world["cases"] if n == name)
    data, shown = _place(world, name, role, path, tmp_path)
    if in_shard:
        data = _as_shard(data, tmp_path)
    out = tmp_path / "out"
    capsys.readouterr()
    commands = _commands(role, data, out, world)
    if name in corpus_maker.READABLE and role.startswith("sample"):   # a valid input: the commands that show it
        commands = [a for a in commands if a[0] in ("verify", "show") or a[-1].endswith("e_kitti")]
    for argv in commands:
        start = time.perf_counter()
        rc = main(argv)
        took = time.perf_counter() - start
        captured = capsys.readouterr()
        err = captured.err.strip().splitlines()
        if name in corpus_maker.READABLE:             # skipped channels: read as the valid input is
            assert rc == 0 and "error" not in captured.err, (argv, rc, captured.err[-2000:])
            continue
        if argv[0] == "verify" and rc == 1:         # data that fails verification: its report names it
            assert shown in captured.out, (argv, captured.out)
        else:
            assert rc == 2, (argv, rc, captured.err[-2000:])
            assert len(err) == 1 and "Traceback" not in err[0], (argv, err)
            assert shown in err[0], (argv, err[0])
        assert took < 2.0, (argv, took)
        assert not out.exists() or not any(out.iterdir()), (argv, sorted(out.rglob("*")))


# ----------------------------------------------------------------------------- memory
_RUNNER = ("import resource, sys\n"
           "from asdflow_gt.cli import main\n"
           "rc = main(sys.argv[2:])\n"
           "open(sys.argv[1], 'w').write(str(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss))\n"
           "sys.exit(rc)\n")


def _peak_mb(argv, tmp: Path) -> tuple[int, float]:
    report = tmp / f"rss-{abs(hash(tuple(argv)))}.txt"
    proc = subprocess.run([sys.executable, "-c", _RUNNER, str(report), *argv], capture_output=True, text=True,
                          timeout=120)
    return proc.returncode, int(report.read_text()) / 1024


def test_bombs_cost_no_more_memory_than_valid_input(world, tmp_path):
    """Peak resident memory of a command given a bomb, against the same command on valid input:
    at most about 128 MB more (each in a process of its own)."""
    cases = {n: (r, p) for n, r, p in world["cases"]}
    runs = {}
    jobs = []
    for name, command in (("depth_bomb.exr", "from-capture"), ("rgb_bomb.png", "from-capture"),
                          ("flow_bomb.exr", "verify"), ("many_channels_flow.exr", "verify"),
                          ("prediction_bomb.exr", "evaluate"), ("many_channels.exr", "from-capture")):
        role, path = cases[name]
        where = tmp_path / name
        where.mkdir()
        data, _ = _place(world, name, role, path, where)
        bad = _commands(role, data, where / "out", world)
        argv = next(a for a in bad if a[0] == command)
        valid = {"capture": world["capture"], "sample": world["samples"], "prediction": world["preds"]}[role.split(".")[0]]
        good = [str(valid) if a == str(data) else a for a in argv]
        good = [a.replace(str(where / "out"), str(where / "good")) for a in good]
        jobs += [(name, "bad", argv), (name, "good", good)]
    with ThreadPoolExecutor(3) as pool:
        for (name, kind, _), result in zip(jobs, pool.map(lambda j: _peak_mb(j[2], tmp_path), jobs)):
            runs[name, kind] = result
    for name in sorted({n for n, _ in runs}):
        (rc_bad, bad), (rc_good, good) = runs[name, "bad"], runs[name, "good"]
        assert rc_bad in ((0,) if name in corpus_maker.READABLE else (1, 2)) and rc_good == 0, (name, rc_bad, rc_good)
        print(f"{name}: {bad:.0f} MB peak, {good:.0f} MB for valid input")
        assert bad <= good + 128, f"{name}: {bad:.0f} MB peak against {good:.0f} MB for valid input"


def test_the_corpus_writer_makes_real_images():
    """The bombs are real images: small ones of the same writer decode with OpenEXR and OpenCV."""
    import io

    import cv2
    import numpy as np
    import OpenEXR
    exr = corpus_maker.exr_bytes(40, 37, {"Z": "float", "n": "uint"}, data_window=(3, 4, 30, 33))
    part = OpenEXR.File(io.BytesIO(exr), separate_channels=True).parts[0]
    assert part.channels["Z"].pixels.shape == (30, 28) and part.channels["n"].pixels.dtype == np.uint32
    assert len(OpenEXR.File(io.BytesIO(corpus_maker.exr_bytes(20, 10, {"Z": "float"}, parts=3))).parts) == 3
    png = cv2.imdecode(np.frombuffer(corpus_maker.png_bytes(3000, 2000, color_type=2), np.uint8), cv2.IMREAD_UNCHANGED)
    assert png.shape == (2000, 3000, 3) and not png.any()
    assert json.loads("[]") == []


@pytest.mark.parametrize("name", ["../../evil", "..", ".", "/tmp/elsewhere", "a\x00b", "a\\b", "line\nbreak"])
def test_names_that_would_write_outside_the_output_are_refused(world, tmp_path, capsys, name):
    """A sequence or camera name becomes a folder: one that would climb out of --out (or is no
    folder name at all) is refused by the schema, naming the key, before anything is written."""
    for where in ("sequence", "camera"):
        cap = tmp_path / where / "capture"
        shutil.copytree(world["capture"], cap)
        info = json.loads((cap / "capture.json").read_text())
        if where == "sequence":
            info["sequence"] = name
        else:
            info["cameras"][name] = info["cameras"].pop("front")
        (cap / "capture.json").write_text(json.dumps(info))
        before = sorted(p for p in tmp_path.rglob("*"))
        for argv in (["check-capture", str(cap)], ["from-capture", str(cap), "--out", str(tmp_path / where / "out")]):
            assert main(argv) == 2, argv
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and "capture.json" in err[0] and "a plain name" in err[0], err
            assert ("key 'sequence'" in err[0]) if where == "sequence" else ("cameras" in err[0]), err
        assert sorted(p for p in tmp_path.rglob("*")) == before
        assert not Path("/tmp/elsewhere").exists()
