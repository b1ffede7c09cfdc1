"""Data sets: sample directories and WebDataset tar shards with a manifest; verify; exports.

* :mod:`.layout`    which layout a path holds (sample directory, shard data set or split, one tar)
  and its entries: the one dispatcher every reader, writer and check uses
* :mod:`.manifest`  the manifest, assembled, read and hashed in one place
* :mod:`.shards`    ``ShardWriter`` / ``write_shards`` / ``pack``: shards + manifest.json
* :mod:`.reader`    ``iter_samples``, ``iter_records``, ``DataSet``, ``decode_entry``: read any layout
* :mod:`.pairs`     ``FlowPairs``: a training data set of frame pairs and their flow (no torch needed)
* :mod:`.verify`    ``verify``: sha256, decoding, sample-spec invariants
* :mod:`.export`    KITTI PNG / .flo / AmodalSynthDrive (:mod:`.asd`) exports; :mod:`.kitti`, :mod:`.flo`

Samples become bytes and back only in :mod:`asdflow_gt.sample` (``encode_sample``, ``decode_entry``).
"""
from .layout import Layout, layout_of
from .pairs import FlowPairs, collate_pairs
from .reader import (NO_SAMPLES_HINT, DataSet, count_samples, decode_entry, iter_records, iter_samples,
                     no_samples_error, to_record)
from .shards import ShardWriter, pack, write_shards

__all__ = ["DataSet", "FlowPairs", "Layout", "NO_SAMPLES_HINT", "ShardWriter", "collate_pairs", "count_samples", "decode_entry",
           "iter_records", "iter_samples", "layout_of", "no_samples_error", "pack", "to_record", "write_shards"]
