"""What identifies sequence ``index`` of a split: its seed, a pure function of (split seed, index),
so any sequence can be regenerated alone, and its name."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .config import SplitConfig

__all__ = ["sequence_name", "sequence_seed"]


def sequence_seed(split_seed: int, index: int) -> int:
    """The seed of sequence ``index``: ``SeedSequence([split seed, index])``'s first uint32."""
    return int(np.random.SeedSequence([int(split_seed), int(index)]).generate_state(1, np.uint32)[0])


def sequence_name(cfg: SplitConfig, index: int) -> str:
    """``{split name}_{index:04d}``: the sequence's folder under ``sequences/`` and its key prefix."""
    return f"{cfg.name}_{index:04d}"
