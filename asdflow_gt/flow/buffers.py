"""Full-frame arrays reused from one sample to the next (:class:`SampleBuffers`)."""
from __future__ import annotations

import numpy as np

#: rows of a frame are processed in blocks of about this many pixels, so temporaries stay in cache
BLOCK_PIXELS = 1 << 15


class SampleBuffers:
    """Full-frame output and scratch arrays of :func:`compute_sample`, kept from one sample to the
    next so that a stream of samples needs no new memory.

    Without buffers every sample's ~60 full-frame arrays are new memory, which the operating
    system must supply and clear page by page (for a 1080p sample that costs more than the rest
    of the stage). With buffers, arrays are reused per (name, shape, dtype), and a level array is
    cleared only in the boxes the previous sample wrote. The arrays of a sample computed with
    buffers are therefore valid only until the next :func:`compute_sample` call with the same
    buffers: write or copy a sample before computing the next. The pipeline does exactly that.
    """

    def __init__(self):
        self._arrays: dict = {}         # (name, shape, dtype) -> array
        self._dirty: dict = {}          # id of a zeros() array -> boxes (y0, y1, x0, x1) to clear

    def empty(self, name: str, shape, dtype) -> np.ndarray:
        """An array the caller overwrites whole (contents undefined)."""
        key = (name, tuple(shape), np.dtype(dtype))
        a = self._arrays.get(key)
        if a is None:
            a = self._arrays[key] = np.empty(shape, dtype)
        return a

    def zeros(self, name: str, shape, dtype) -> np.ndarray:
        """An array of zeros; the caller reports the boxes it writes with :meth:`written`."""
        key = (name, tuple(shape), np.dtype(dtype))
        a = self._arrays.get(key)
        if a is None:
            a = self._arrays[key] = np.zeros(shape, dtype)
        for y0, y1, x0, x1 in self._dirty.pop(id(a), ()):
            a[y0:y1, x0:x1] = 0
        return a

    def written(self, a: np.ndarray, box) -> None:
        """Record that box (y0, y1, x0, x1) of the :meth:`zeros` array ``a`` was written (the
        buffers keep ``a``, so its id stays its own)."""
        self._dirty.setdefault(id(a), []).append(box)


__all__ = ["BLOCK_PIXELS", "SampleBuffers"]
