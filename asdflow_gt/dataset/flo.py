"""Middlebury / Sintel ``.flo``: little-endian float32 202021.25 ("PIEH"), int32 width, int32 height,
then u, v interleaved row by row, float32. Unknown flow is written as 1e10; readers treat
|x| > 1e9 as unknown (the Middlebury file stores 1.6666668e9)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import write_file

MAGIC = np.float32(202021.25)
UNKNOWN = np.float32(1e10)


def read_flo(path) -> tuple[np.ndarray, np.ndarray]:
    """Returns (flow (H, W, 2) float32 px with 0 where unknown, valid (H, W) bool)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("file is missing", path)
    raw = path.read_bytes()
    if len(raw) < 12 or np.frombuffer(raw[:4], "<f4")[0] != MAGIC:
        raise InputError("not a .flo file (bad magic number)", path)
    w, h = (int(x) for x in np.frombuffer(raw[4:12], "<i4"))
    if w <= 0 or h <= 0 or len(raw) != 12 + 8 * w * h:
        raise InputError(f"size {w}x{h} does not match the file length {len(raw)} (truncated?)", path)
    flow = np.frombuffer(raw[12:], "<f4").reshape(h, w, 2).astype(np.float32)
    valid = np.all(np.isfinite(flow) & (np.abs(flow) <= 1e9), axis=-1)
    flow[~valid] = 0
    return flow, valid


def write_flo(path, flow: np.ndarray, valid: np.ndarray | None = None) -> None:
    """Write (H, W, 2) flow atomically; pixels with valid == 0 become 1e10."""
    path = Path(path)
    f = np.asarray(flow, np.float32).copy()
    if f.ndim != 3 or f.shape[2] != 2:
        raise ValueError(f"expected (H, W, 2) flow, got {f.shape}")
    if valid is not None:
        f[~np.asarray(valid).astype(bool)] = UNKNOWN
    h, w = f.shape[:2]
    write_file(path, MAGIC.astype("<f4").tobytes() + np.array([w, h], "<i4").tobytes() + f.astype("<f4").tobytes())


__all__ = ["MAGIC", "UNKNOWN", "read_flo", "write_flo"]
