"""Staged output: results appear only when the whole run succeeded; nothing earlier is lost."""
from __future__ import annotations

import json

import pytest

from asdflow_gt.errors import InputError
from asdflow_gt.io import MARKER, staged_output, staged_replacement


def tree(root):
    return {p.relative_to(root).as_posix(): p.read_text() for p in sorted(root.rglob("*")) if p.is_file()}


def test_success_merges_and_keeps_other_files(tmp_path):
    out = tmp_path / "out"
    (out / "a").mkdir(parents=True)
    (out / "a/old.txt").write_text("old")
    (out / "a/same.txt").write_text("before")
    with staged_output(out) as stage:
        (stage / "a").mkdir()
        (stage / "a/same.txt").write_text("after")
        (stage / "b/c").mkdir(parents=True)
        (stage / "b/c/new.txt").write_text("new")
        assert tree(out) == {"a/old.txt": "old", "a/same.txt": "before"}     # nothing visible yet
    assert tree(out) == {"a/old.txt": "old", "a/same.txt": "after", "b/c/new.txt": "new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_failure_leaves_the_target_and_removes_created_parents(tmp_path, exc):
    out = tmp_path / "x" / "y" / "out"
    with pytest.raises(exc):
        with staged_output(out) as stage:
            (stage / "f.txt").write_text("partial")
            raise exc()
    assert list(tmp_path.iterdir()) == []


def test_failure_keeps_an_existing_target(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("keep")
    with pytest.raises(RuntimeError):
        with staged_output(out) as stage:
            (stage / "keep.txt").write_text("overwritten?")
            raise RuntimeError
    assert tree(out) == {"keep.txt": "keep"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_file_is_no_output_folder(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(InputError, match="exists and is not a folder"):
        with staged_output(f):
            pass
    assert f.read_text() == "x"


def test_replacement_swaps_the_whole_folder(tmp_path):
    out = tmp_path / "out"
    with staged_replacement(out, kind="test") as stage:
        (stage / "stray.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with staged_replacement(out, kind="test") as stage:
            (stage / "new.txt").write_text("new")
            raise RuntimeError
    assert tree(out) == {"stray.txt": "old", MARKER: tree(out)[MARKER]}
    with staged_replacement(out, kind="test") as stage:
        (stage / "new.txt").write_text("new")
    assert tree(out) == {"new.txt": "new", MARKER: tree(out)[MARKER]}
    assert json.loads(tree(out)[MARKER])["entries"] == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_replacement_refuses_what_it_did_not_write(tmp_path):
    out = tmp_path / "out"
    (out / "thesis").mkdir(parents=True)
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"did not write \(notes.txt, thesis\); choose an empty or new folder"):
        with staged_replacement(out, kind="test"):
            raise AssertionError("the refusal comes before the run")
    with pytest.raises(InputError, match=r"did not write \(notes.txt\)"):
        with staged_replacement(out, kind="test", layout=lambda folder: ["notes.txt"]):
            pass                              # the writer's layout does not account for notes.txt
    with staged_replacement(tmp_path / "other", kind="other") as stage:
        (stage / "a").write_text("a")
    with pytest.raises(InputError, match=r"output of another command \(other"):
        with staged_replacement(tmp_path / "other", kind="test"):
            pass
    with staged_replacement(out, kind="test", layout=lambda folder: []):
        pass                                  # recognised by its layout (an output from before the marker)
    assert sorted(p.name for p in out.iterdir()) == [MARKER]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other", "out"]


def test_a_conflict_is_found_before_anything_is_moved(tmp_path):
    out = tmp_path / "out"
    (out / "b").mkdir(parents=True)                      # a folder where the run has a file
    (out / "keep.txt").write_text("old")
    with pytest.raises(InputError, match="would replace a folder"):
        with staged_output(out) as stage:
            (stage / "a.txt").write_text("new")          # sorts before the conflict
            (stage / "keep.txt").write_text("new")
            (stage / "b").write_text("a file")
    assert tree(out) == {"keep.txt": "old"}             # nothing of the run got in
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
