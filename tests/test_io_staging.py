"""Staged output: results appear only when the whole run succeeded; nothing earlier is lost."""
from __future__ import annotations

import pytest

from asdflow_gt.errors import InputError
from asdflow_gt.io import staged_output, staged_replacement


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
    out.mkdir()
    (out / "stray.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with staged_replacement(out) as stage:
            (stage / "new.txt").write_text("new")
            raise RuntimeError
    assert tree(out) == {"stray.txt": "old"}
    with staged_replacement(out) as stage:
        (stage / "new.txt").write_text("new")
    assert tree(out) == {"new.txt": "new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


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
