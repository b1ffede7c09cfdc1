"""KITTI ground truth for the comparison: finding its flow PNGs and counting them (read with
:func:`asdflow_gt.dataset.kitti.read_kitti_flow`; valid where the PNG's B channel is > 0)."""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

from ..errors import InputError
from .histograms import StatsAccumulator

__all__ = ["accumulate_kitti", "kitti_flow_files"]


def kitti_flow_files(kitti_dir) -> list[Path]:
    """The KITTI flow PNGs of ``kitti_dir``: ``kitti_dir/flow_occ/*.png`` if that folder exists, else
    ``kitti_dir/*.png``; sorted by name. Raises InputError if there are none."""
    d = Path(kitti_dir)
    if not d.is_dir():
        raise InputError("KITTI folder is missing (expected a folder of flow_occ PNGs or one holding flow_occ/)", d)
    if (d / "flow_occ").is_dir():
        d = d / "flow_occ"
    files = sorted(p for p in d.glob("*.png") if p.is_file())
    if not files:
        raise InputError("no KITTI flow PNGs found (expected *.png, or a flow_occ/ folder of them)", d)
    return files


def accumulate_kitti(paths: Iterable, *, acc: StatsAccumulator | None = None) -> StatsAccumulator:
    """Count KITTI flow PNGs (read with :func:`asdflow_gt.dataset.kitti.read_kitti_flow`) into ``acc``
    (a new accumulator if None); returns it."""
    from ..dataset.kitti import read_kitti_flow
    acc = StatsAccumulator() if acc is None else acc
    for p in paths:
        acc.add_kitti(*read_kitti_flow(p))
    return acc
