"""Data sets: sample directories and (issue 4) WebDataset tar shards with a manifest."""
from .reader import iter_samples

__all__ = ["iter_samples"]
