"""The picture scripts of tools/: an output that cannot be written is one line and exit 2, before
anything is rendered."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[1] / "tools"


@pytest.mark.parametrize("script", ["amodal_outlines_picture.py", "point_tracks_picture.py"])
def test_an_unwritable_picture_is_one_line_before_rendering(script, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    r = subprocess.run([sys.executable, str(TOOLS / script), str(blocker / "pic.png")], capture_output=True,
                       text=True, timeout=60)
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and err[0].startswith(f"{script}: error:"), r.stderr
    assert blocker.read_text() == "not a folder" and not list(tmp_path.glob("**/*.png"))
