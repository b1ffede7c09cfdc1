"""Every ```python and ```sh block of README.md and docs/*.md runs, as a user would paste it.

Each page runs in a folder of its own that looks like a clone of the repository (``examples``,
``docs``, ``pipelines``, ``benchmarks``, the ``Makefile`` and ``.venv`` are links to this one), so
``python examples/...`` and ``make ...`` work as in the README while everything written stays in
the folder. Blocks of a page run in page order; python blocks through the package's python, shell
blocks with ``set -e`` and ``.venv/bin`` first on the PATH (``asdflow-gt``, ``python``). The README
runs first, and every other page starts from a copy of what its blocks wrote (``out/samples``, ...).

A block that cannot run here (Blender minutes, a cluster, paper-sized splits, external data, a
pattern whose names stand for the user's own arrays) has ``<!-- not run: reason -->`` on the line
before it; the minimal capture example has ``<!-- example: ... -->`` (the file, run by the block
after it and by test_docs.py). Such blocks are counted; an unmarked block that fails fails here.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from environments import require_blender

pytestmark = pytest.mark.slow          # renders towns or runs the docs: the slow part (docs/testing.md)

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: pages whose blocks are not run here (none: every page's blocks run)
OTHERS: set = set()
#: what a page folder links from the repository, so that it looks like a clone
LINKED = ("examples", "docs", "pipelines", "benchmarks", "Makefile", "pyproject.toml", ".venv", ".venv-blender")

_BLOCK = re.compile(r"^```(?P<lang>[\w-]*)[ \t]*\n(?P<body>.*?)^```[ \t]*$", re.M | re.S)
_MARK = re.compile(r"<!--\s*(not run|example):\s*(.*?)\s*-->\s*$")


def blocks(md: Path) -> list[dict]:
    """The fenced python and sh blocks of ``md``, in order: line, lang, code, and the exception
    (``not run`` / ``example`` with its reason) the line before it names, if any."""
    text = md.read_text()
    out = []
    for m in _BLOCK.finditer(text):
        if m.group("lang") not in ("python", "sh"):
            continue
        before = text[:m.start()].rstrip("\n").splitlines()
        mark = _MARK.search(before[-1]) if before else None
        out.append({"line": text.count("\n", 0, m.start()) + 1, "lang": m.group("lang"), "code": m.group("body"),
                    "skip": (mark.group(1), mark.group(2)) if mark else None})
    return out


def doc_pages() -> list[Path]:
    return [ROOT / "README.md"] + [p for p in sorted(DOCS.glob("*.md")) if p.name not in OTHERS]


def page_folder(path: Path, start_from: Path | None = None) -> Path:
    """A folder that looks like a clone: the repository's code links, an earlier page's outputs copied."""
    path.mkdir(parents=True)
    if start_from is not None:
        for entry in start_from.iterdir():
            if entry.name not in LINKED and not entry.name.startswith("block_"):
                if entry.is_dir() and not entry.is_symlink():
                    shutil.copytree(entry, path / entry.name, copy_function=os.link, symlinks=True)
                else:
                    shutil.copy2(entry, path / entry.name)
    for name in LINKED:
        if (ROOT / name).exists():
            (path / name).symlink_to(ROOT / name)
    return path


def environment() -> dict:
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(ROOT / ".venv" / "bin"), str(Path(sys.executable).parent), env.get("PATH", "")])
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env.pop("VIRTUAL_ENV", None)
    env.pop("MAKEFLAGS", None)
    env.pop("MFLAGS", None)
    return env


def run_block(block: dict, folder: Path, name: str) -> subprocess.CompletedProcess:
    script = folder / f"block_{block['line']}.{'py' if block['lang'] == 'python' else 'sh'}"
    if block["lang"] == "python":
        script.write_text(block["code"])
        cmd = [sys.executable, script.name]
    else:
        script.write_text("set -e -o pipefail\n" + block["code"])
        cmd = ["bash", script.name]
    return subprocess.run(cmd, cwd=folder, env=environment(), capture_output=True, text=True, timeout=300)


def run_page(md: Path, folder: Path) -> dict:
    """Run every block of ``md`` in ``folder``: {"ran": n, "skipped": [(line, kind, reason)], "failed": [...]}."""
    name = md.relative_to(ROOT).as_posix() if md.is_relative_to(ROOT) else md.name
    report = {"ran": 0, "skipped": [], "failed": []}
    for block in blocks(md):
        if block["skip"]:
            kind, reason = block["skip"]
            assert reason, f"{name}:{block['line']}: a '{kind}' mark must say why"
            report["skipped"].append((block["line"], kind, reason))
            continue
        r = run_block(block, folder, name)
        report["ran"] += 1
        if r.returncode != 0:
            report["failed"].append(f"{name}:{block['line']} ({block['lang']}) exit {r.returncode}:\n"
                                    f"{block['code']}\n--- stdout:\n{r.stdout[-1500:]}\n--- stderr:\n{r.stderr[-3000:]}")
    return report


@pytest.fixture(scope="session")
def readme_run(tmp_path_factory):
    """The README's blocks, run once; every other page starts from what they wrote."""
    folder = page_folder(tmp_path_factory.mktemp("docs") / "README")
    return folder, run_page(ROOT / "README.md", folder)


def test_the_readme_blocks_run(readme_run):
    folder, report = readme_run
    assert not report["failed"], "\n\n".join(report["failed"])
    # what the README's commands say they make
    assert (folder / "out" / "samples" / "town_0000" / "report.json").is_file()
    assert sorted(p.name for p in (folder / "out" / "analytic").rglob("*.flow.exr"))
    assert report["ran"] >= 2


def needs_blender(md: Path) -> bool:
    """Whether a page's runnable blocks start Blender (its environment, or a Blender capture)."""
    return any(".venv-blender" in b["code"] or "blender_capture" in b["code"] or "blender-capture" in b["code"]
               for b in blocks(md) if not b["skip"])


@pytest.mark.parametrize("md", [pytest.param(p, marks=pytest.mark.blender) if needs_blender(p) else p
                                for p in doc_pages()[1:]], ids=lambda p: p.name)
def test_the_blocks_of_each_docs_page_run(md, readme_run, tmp_path):
    if needs_blender(md):
        require_blender()
    start, _ = readme_run
    report = run_page(md, page_folder(tmp_path / md.stem, start_from=start))
    assert not report["failed"], "\n\n".join(report["failed"])


def test_exceptions_are_few_and_say_why():
    """Every block either runs or is marked with a reason; the marked ones are counted here, so that
    a new exception is a decision (raise the number), not an accident."""
    skipped = [(md.relative_to(ROOT).as_posix(), b["line"], b["skip"]) for md in doc_pages() for b in blocks(md)
               if b["skip"]]
    total = sum(len(blocks(md)) for md in doc_pages())
    assert all(reason for _, _, (_, reason) in skipped)
    assert total - len(skipped) >= 10, f"only {total - len(skipped)} of {total} blocks run"
    assert len(skipped) <= 14, "blocks not run: " + "; ".join(f"{p}:{n} {r}" for p, n, (_, r) in skipped)


def test_an_unmarked_failing_block_fails_and_a_marked_one_is_counted(tmp_path):
    md = tmp_path / "page.md"
    md.write_text("# t\n\n```sh\ntrue\n```\n\n```python\nraise SystemExit(3)\n```\n\n"
                  "<!-- not run: needs a cluster -->\n```sh\nfalse\n```\n\n```json\n{}\n```\n")
    found = blocks(md)
    assert [(b["lang"], b["skip"]) for b in found] == [("sh", None), ("python", None), ("sh", ("not run", "needs a cluster"))]
    folder = tmp_path / "run"
    folder.mkdir()
    report = run_page(md, folder)
    assert report["ran"] == 2 and report["skipped"] == [(12, "not run", "needs a cluster")]
    assert len(report["failed"]) == 1 and report["failed"][0].startswith("page.md:7 (python) exit 3")
