"""``kill -9`` of a ``build-split --jobs 2`` parent leaves no process behind, ``verify`` says what
is complete and that a rerun resumes, and the rerun completes and verifies; a foreign folder is
refused."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from asdflow_gt.cli import main

pytestmark = pytest.mark.slow          # renders towns or runs the docs: the slow part (docs/testing.md)

ROOT = Path(__file__).resolve().parents[1]

SPLIT = """format: asdflow-split/1
name: kill
seed: 3
sequences: 3
frames: 3
cameras: [front]
resolution: 96x54
source: town
scene: {detail: false}
direction: forward
shard_size: 64MB
"""


def _python(p) -> bool:
    try:
        return "python" in (p.cmdline() or [""])[0]
    except psutil.Error:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SIGKILL and process trees as on Linux")
@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM"])
def test_kill_9_of_the_parent_leaves_no_worker(tmp_path, sig):
    """kill -9: the workers die with the parent. kill (SIGTERM): the run stops at once, exit 143,
    its workers stopped (a forked worker must not keep the CLI's SIGTERM handler, which would let
    it finish its sequence first)."""
    cfg = tmp_path / "kill.yaml"
    cfg.write_text(SPLIT)
    out = tmp_path / "data"
    parent = subprocess.Popen([sys.executable, "-m", "asdflow_gt.cli", "build-split", str(cfg), "--out", str(out),
                               "--jobs", "2", "-q"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 60
        workers = []
        while time.time() < deadline:               # wait until both workers are at work
            assert parent.poll() is None, parent.stderr.read().decode()
            workers = [w for w in psutil.Process(parent.pid).children(recursive=True) if _python(w)]
            if len(workers) >= 2 and list((out / "sequences").glob("*/manifest.json")):
                break                               # both at work, and one sequence complete
            time.sleep(0.1)
        assert len(workers) >= 2, "the workers did not start"
        os.kill(parent.pid, getattr(signal, sig))
        code = parent.wait(timeout=10)
        gone, alive = psutil.wait_procs(workers, timeout=10)
        assert alive == [], f"processes outlived their parent: {[p.pid for p in alive]}"
    finally:
        if parent.poll() is None:
            parent.kill()
    if sig == "SIGTERM":
        assert code == 128 + signal.SIGTERM, parent.stderr.read().decode()[-2000:]
        assert "Traceback" not in parent.stderr.read().decode()
        return
    r = subprocess.run([sys.executable, "-m", "asdflow_gt.cli", "verify", str(out)], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 1 and "an unfinished split" in r.stdout and "rerun build-split" in r.stdout, r.stdout
    assert "kill_0000" in r.stdout or "kill_0001" in r.stdout, r.stdout
    assert main(["build-split", str(cfg), "--out", str(out), "--jobs", "2", "-q"]) == 0
    assert main(["verify", str(out)]) == 0


def test_build_split_refuses_a_folder_that_is_not_a_splits(tmp_path, capsys):
    cfg = tmp_path / "kill.yaml"
    cfg.write_text(SPLIT.replace("sequences: 3", "sequences: 1"))
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["build-split", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not empty and not a split's" in err and "notes.txt" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
