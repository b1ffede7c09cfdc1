"""Resuming a split: which sequences are done, and what a killed run left behind.

A sequence is done when its own manifest exists (written last, atomically, by the shard writer) and
every shard (and point tracks file) it lists still matches its size and sha256; anything else under ``sequences/`` that a
run of this split could have left (a hidden partial folder, a sequence folder without manifest) is
removed before the run and after a failed one.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from ..dataset.manifest import shard_matches
from ..io import read_json
from .config import SplitConfig
from .seeding import sequence_name

__all__ = ["clean_leftovers", "sequence_done"]


def sequence_done(out: Path, name: str) -> bool:
    """Whether sequence ``name`` under ``out/sequences/`` is complete: its manifest exists and every
    shard it lists matches its byte count and sha256."""
    d = out / "sequences" / name
    try:
        manifest = read_json(d / "manifest.json")
        return all(shard_matches(d / s["name"], s) for s in [*manifest["shards"], *manifest.get("tracks", [])])
    except (OSError, AttributeError, KeyError, TypeError, ValueError):
        return False


def clean_leftovers(out: Path, cfg: SplitConfig) -> None:
    """Remove what a killed run left: partial sequence folders and half-done sequences."""
    seq_dir = out / "sequences"
    if not seq_dir.is_dir():
        return
    names = {sequence_name(cfg, i) for i in range(cfg.sequences)}
    for p in seq_dir.iterdir():
        if p.name.startswith(".") or (p.name in names and not (p / "manifest.json").exists()):
            shutil.rmtree(p, ignore_errors=True)
