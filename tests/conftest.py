"""Shared fixtures: small analytic captures (exact ray casting), written once per session."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

# Two pytest workers share two cores, as split workers do: each rasterises in its own thread and
# compresses EXR on one (the split's worker settings, asdflow_gt.splits.WORKER_THREAD_ENV), instead
# of every process starting a thread per core. A developer's own setting wins.
from asdflow_gt.splits.schedule import WORKER_THREAD_ENV  # noqa: E402

for _name, _value in WORKER_THREAD_ENV.items():
    os.environ.setdefault(_name, _value)

from asdflow_gt.analytic import default_capture
from asdflow_gt.capture import write_capture

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


def shared_path(*parts) -> Path:
    p = SHARED.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} is absent (the shared folder beside the repository holds the external data)")
    return p


@pytest.fixture(scope="session")
def small_capture():
    """The embedded analytic street scene at 96x72, 3 frames, two cameras (in memory)."""
    return default_capture(96, 72, 3)


@pytest.fixture(scope="session")
def capture_dir(tmp_path_factory, small_capture):
    """The same scene written as an asdflow-capture/1 directory (read-only for tests: copy to change)."""
    return write_capture(small_capture, tmp_path_factory.mktemp("cap") / "capture")


#: the files that take longest (measured, docs/testing.md), longest first: they are handed out
#: first, so that with --dist loadfile the two workers fill the rest with quick files and finish
#: together, instead of one waiting while the other runs a long file that came last alphabetically
SLOW_FIRST = ("test_docs_make.py", "test_docs_blocks.py", "test_splits.py", "test_blender.py",
              "test_render_patches.py", "test_split_parent_death.py", "test_render_sequence.py",
              "test_flow_pairs.py", "test_town_realism.py", "test_camera_model.py", "test_stats.py",
              "test_rig_presets.py", "test_failed_runs_write_nothing.py", "test_town_curve.py",
              "test_render_scene.py", "test_schema_mutation.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(Path(str(item.fspath)).name, len(SLOW_FIRST)))
