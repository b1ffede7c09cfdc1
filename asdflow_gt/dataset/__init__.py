"""Data sets: sample directories and WebDataset tar shards with a manifest; verify; exports.

* :mod:`.shards`  ``ShardWriter`` / ``write_shards`` / ``pack``: shards + manifest.json
* :mod:`.reader`  ``iter_samples``, ``iter_records``, ``DataSet``, ``decode_entry``: read either layout
* :mod:`.verify`  ``verify``: sha256, decoding, sample-spec invariants
* :mod:`.export`  KITTI PNG / .flo / AmodalSynthDrive (:mod:`.asd`) exports; :mod:`.kitti`, :mod:`.flo`
"""
from .reader import DataSet, decode_entry, iter_records, iter_samples, to_record
from .shards import ShardWriter, pack, write_shards

__all__ = ["iter_samples", "iter_records", "to_record", "decode_entry", "DataSet", "ShardWriter", "pack",
           "write_shards"]
