"""The documentation: every page under docs/ is linked from the README or docs/README.md and every
linked page exists; relative links (and their #anchors) resolve; the minimal capture example of
docs/capture-format.md is the file docs/examples/minimal_capture.py, and it runs end to end."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
INDEXES = (ROOT / "README.md", DOCS / "README.md")
#: pages that may be linked before they exist (none: every linked page must exist)
WRITTEN_ELSEWHERE: set = set()
EXAMPLE = DOCS / "examples" / "minimal_capture.py"

_LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")
_FENCE = re.compile(r"^```.*?^```", re.M | re.S)


def links(md: Path) -> list[str]:
    """The targets of the markdown links of ``md``, outside fenced code blocks."""
    return _LINK.findall(_FENCE.sub("", md.read_text()))


def relative(target: str) -> bool:
    return not re.match(r"^[a-z][a-z0-9+.-]*:", target)


def resolve(md: Path, target: str) -> tuple[Path, str]:
    path, _, anchor = target.partition("#")
    return ((md.parent / path).resolve() if path else md.resolve()), anchor


def anchors(md: Path) -> set[str]:
    """GitHub's anchors of the headings of ``md``: lower case, punctuation dropped, spaces -> '-'."""
    out = set()
    for line in _FENCE.sub("", md.read_text()).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*$", line)
        if m:
            out.add(re.sub(r"[^\w\- ]", "", m.group(1).lower()).replace(" ", "-"))
    return out


def pages() -> list[Path]:
    return [ROOT / "README.md"] + sorted(DOCS.rglob("*.md"))


def test_every_docs_page_is_linked_and_every_linked_page_exists():
    linked = set()
    for index in INDEXES:
        for target in links(index):
            path, _ = resolve(index, target)
            if relative(target) and path.suffix == ".md" and path.parent == DOCS.resolve():
                linked.add(path)
    on_disk = {p.resolve() for p in DOCS.glob("*.md")} - {(DOCS / "README.md").resolve()}
    assert on_disk - linked == set(), f"pages no index links: {sorted(p.name for p in on_disk - linked)}"
    absent = {p for p in linked if not p.is_file()} - {p.resolve() for p in WRITTEN_ELSEWHERE}
    assert absent == set(), f"linked pages that do not exist: {sorted(p.name for p in absent)}"
    assert (DOCS / "README.md").resolve() in {resolve(ROOT / "README.md", t)[0] for t in links(ROOT / "README.md")}


@pytest.mark.parametrize("md", pages(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(md):
    elsewhere = {p.resolve() for p in WRITTEN_ELSEWHERE}
    bad = []
    for target in links(md):
        if not relative(target):
            continue
        path, anchor = resolve(md, target)
        if not path.exists():
            if path not in elsewhere:
                bad.append(f"{target}: no such file")
            continue
        if anchor and path.suffix == ".md" and anchor not in anchors(path):
            bad.append(f"{target}: no heading with anchor #{anchor}")
    assert not bad, f"{md.relative_to(ROOT)}: " + "; ".join(bad)


def test_the_doc_shows_the_example_file():
    text = (DOCS / "capture-format.md").read_text()
    marker = "<!-- example: examples/minimal_capture.py -->\n```python\n"
    start = text.index(marker) + len(marker)
    block = text[start:text.index("```\n", start)]
    assert block == EXAMPLE.read_text(), "docs/capture-format.md's example differs from docs/examples/minimal_capture.py"


def asdflow_gt(*args, cwd):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    return subprocess.run([sys.executable, "-m", "asdflow_gt.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_minimal_capture_example_runs_end_to_end(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    made = subprocess.run([sys.executable, str(EXAMPLE), str(tmp_path / "capture")], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stderr
    assert json.loads((tmp_path / "capture" / "capture.json").read_text())["format"] == "asdflow-capture/1"

    checked = asdflow_gt("check-capture", str(tmp_path / "capture"), cwd=tmp_path)
    assert checked.returncode == 0, checked.stderr
    assert "minimal: OK: 3 frames, 1 camera, 2 objects, 9216 pixels checked" in checked.stdout

    run = asdflow_gt("from-capture", str(tmp_path / "capture"), "--out", str(tmp_path / "samples"),
                     "--direction", "both", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "4 samples" in run.stdout

    verified = asdflow_gt("verify", str(tmp_path / "samples"), cwd=tmp_path)
    assert verified.returncode == 0, verified.stdout + verified.stderr
    assert "4 samples checked: OK" in verified.stdout

    # what the doc says of the samples: the person is M1, the car M2 with 5 px of flow at every
    # pixel of its amodal mask, 140 of them hidden behind the person at frame 0
    from asdflow_gt import read_sample
    s = read_sample(tmp_path / "samples" / "minimal" / "front" / "000000.flow.exr")
    assert s.levels == [0, 1, 2]
    car = s.channels["M2.mask"] == 1
    assert set(np.unique(s.channels["M2.instance"][car])) == {1}
    assert set(np.unique(s.channels["M1.instance"][s.channels["M1.mask"] == 1])) == {2}
    assert np.all(s.channels["M2.u"][car] == 5.0) and np.all(s.channels["M2.v"][car] == 0.0)
    assert np.count_nonzero(car & (s.channels["M2.visible"] == 0)) == 140
    back = read_sample(tmp_path / "samples" / "minimal" / "front" / "000001.backward.flow.exr")
    assert np.all(back.channels["M2.u"][back.channels["M2.mask"] == 1] == -5.0)


NONRIGID_EXAMPLE = DOCS / "examples" / "nonrigid_capture.py"


def test_nonrigid_capture_example_runs_and_its_legs_move_alone(tmp_path):
    """docs/examples/nonrigid_capture.py (linked from the README's capture section): the person's
    legs step 0.2 m per frame at 3 m (f = 50 px: 3.33 px), its upper half stays, both directions."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    made = subprocess.run([sys.executable, str(NONRIGID_EXAMPLE), str(tmp_path / "capture")], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stderr
    checked = asdflow_gt("check-capture", str(tmp_path / "capture"), cwd=tmp_path)
    assert checked.returncode == 0 and "nonrigid: OK: 3 frames" in checked.stdout, checked.stderr
    run = asdflow_gt("from-capture", str(tmp_path / "capture"), "--out", str(tmp_path / "samples"),
                     "--direction", "both", cwd=tmp_path)
    assert run.returncode == 0 and "4 samples" in run.stdout, run.stderr
    from asdflow_gt import read_sample
    base = tmp_path / "samples" / "nonrigid" / "front"
    for name, step in (("000000.flow.exr", 1), ("000001.flow.exr", 1), ("000001.backward.flow.exr", -1),
                       ("000002.backward.flow.exr", -1)):
        s = read_sample(base / name)
        m = s.channels["M1.mask"] == 1
        rows = np.arange(s.shape[0])[:, None]
        legs = m & (rows >= 24)            # y >= 0 in the person's frame: rows from cy = 23.5 down
        upper = m & (rows < 24)
        assert legs.sum() > 100 and upper.sum() > 100
        np.testing.assert_allclose(s.channels["M1.u"][legs], step * 50.0 * 0.2 / 3.0, atol=1e-4)
        np.testing.assert_allclose(s.channels["M1.u"][upper], 0.0, atol=1e-6)
        vis = s.channels["full.instance"] == 1
        np.testing.assert_allclose(s.channels["full.u"][vis & legs], step * 50.0 * 0.2 / 3.0, atol=1e-4)
