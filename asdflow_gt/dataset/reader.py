"""Iterate samples of a data set, whatever its layout.

``iter_samples(DATA)`` accepts a sample directory (as ``from-capture`` / ``render-sequence`` write
it) and yields :class:`asdflow_gt.sample.Sample` records in key order.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator

from ..errors import InputError
from ..sample import Sample, find_samples, read_sample


def iter_samples(data, direction: str = "forward") -> Iterator[Sample]:
    """Samples of ``data`` (a sample directory) in key order."""
    data = Path(data)
    if not data.exists():
        raise InputError("data set is missing", data)
    if data.is_dir():
        for p in find_samples(data, direction):
            yield read_sample(p, direction)
        return
    raise InputError("not a sample directory", data)
