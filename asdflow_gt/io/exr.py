"""OpenEXR read/write of named 2-D channels (float32, uint32; float16 refused for flow).

Readers place a data window (a crop of the display window) at its offset; writers use lossless
ZIP compression by default and write scanline images whose header holds no time or host.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import OpenEXR

from ..errors import InputError
from .native import native_output_captured

COMPRESSION = {
    "zip": OpenEXR.ZIP_COMPRESSION,
    "zips": OpenEXR.ZIPS_COMPRESSION,
    "zstd": OpenEXR.ZSTD_COMPRESSION,
    "piz": OpenEXR.PIZ_COMPRESSION,
    "none": OpenEXR.NO_COMPRESSION,
}
_ALLOWED = (np.dtype(np.float32), np.dtype(np.uint32))
_threads_set = False


def _use_threads() -> None:
    """Let OpenEXR compress scanline blocks on every core (the bytes do not depend on it), or on
    ``ASDFLOW_EXR_THREADS`` threads (split workers run one each, so as not to oversubscribe)."""
    global _threads_set
    if not _threads_set:
        n = int(os.environ.get("ASDFLOW_EXR_THREADS") or min(os.cpu_count() or 1, 8))
        OpenEXR.set_global_thread_count(max(n, 0))
        _threads_set = True


def _first_line(text: str, path) -> str:
    """The OpenEXR library's message, without the file name it repeats, on one line."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("Warning:")]
    line = lines[0] if lines else ""
    return line.replace(f"{path}: ", "").replace(str(path), "<file>")[:200]


def write_channels(path, channels: dict, compression: str = "zip",
                   data_window: tuple[int, int, int, int] | None = None,
                   display_size: tuple[int, int] | None = None) -> None:
    """Write 2-D arrays ``{name: (h, w) float32|uint32}`` to ``path`` (overwrites; not atomic).

    ``path`` may also be a binary stream (e.g. ``io.BytesIO``); the bytes are those of the file.

    ``data_window = (x0, y0, x1, y1)`` inclusive and ``display_size = (width, height)`` write a
    crop placed inside a larger display window.
    """
    if compression not in COMPRESSION:
        raise ValueError(f"unknown EXR compression {compression!r}; one of {sorted(COMPRESSION)}")
    arrays = {}
    shape = None
    for name in sorted(channels):
        a = np.asarray(channels[name])
        if a.dtype not in _ALLOWED or a.ndim != 2:
            raise ValueError(f"EXR channel {name!r}: expected 2-D float32 or uint32, got {a.shape} {a.dtype}")
        if shape is not None and a.shape != shape:
            raise ValueError(f"EXR channel {name!r}: shape {a.shape} differs from {shape}")
        shape = a.shape
        arrays[name] = np.ascontiguousarray(a)     # OpenEXR replaces the dict values, not the data
    _use_threads()
    header = {"compression": COMPRESSION[compression], "type": OpenEXR.scanlineimage}
    if data_window is not None:
        x0, y0, x1, y1 = data_window
        if (y1 - y0 + 1, x1 - x0 + 1) != shape:
            raise ValueError(f"data window {data_window} does not match channel shape {shape}")
        w, h = display_size
        header["dataWindow"] = (np.array([x0, y0], np.int32), np.array([x1, y1], np.int32))
        header["displayWindow"] = (np.array([0, 0], np.int32), np.array([w - 1, h - 1], np.int32))
    OpenEXR.File(header, arrays).write(path if hasattr(path, "write") else str(path))


def read_channels(path, names=None, full_frame: bool = False, *, stream=None):
    """Read an EXR; returns ``(channels, (x0, y0), (width, height))``.

    With ``stream`` (a binary file object, e.g. a tar member) the image is read from it and
    ``path`` only names it in error messages.

    ``channels`` holds the data window only, unless ``full_frame`` is true, in which case each
    channel is placed into a zero-filled display-window array and the offset is (0, 0).
    Raises :class:`InputError` naming the file for a missing, truncated or unreadable file.
    """
    path = Path(path)
    if stream is None and not path.is_file():
        raise InputError("file is missing", path)
    with native_output_captured() as native:
        try:
            f = OpenEXR.File(str(path) if stream is None else stream, separate_channels=True)
            header = f.header()
            chans = {n: np.asarray(c.pixels) for n, c in f.channels().items()}
            error = None
        except Exception as exc:  # OpenEXR raises plain Exceptions for truncated/corrupt files
            error = exc
            library = _first_line(native(), path)
    if error is not None:
        detail = library or f"{error.__class__.__name__}: {error}"
        raise InputError(f"cannot read EXR ({detail}); truncated or not an EXR?", path) from None
    (dx0, dy0), (dx1, dy1) = (np.asarray(v) for v in header["dataWindow"])
    (wx0, wy0), (wx1, wy1) = (np.asarray(v) for v in header["displayWindow"])
    if (wx0, wy0) != (0, 0):
        raise InputError(f"display window must start at (0, 0), got ({wx0}, {wy0})", path)
    size = (int(wx1) + 1, int(wy1) + 1)
    if names is not None:
        missing = [n for n in names if n not in chans]
        if missing:
            raise InputError(f"missing channel(s) {missing}; has {sorted(chans)}", path)
        chans = {n: chans[n] for n in names}
    x0, y0 = int(dx0), int(dy0)
    if x0 < 0 or y0 < 0 or dx1 >= size[0] or dy1 >= size[1]:
        raise InputError(f"data window ({dx0}, {dy0})..({dx1}, {dy1}) leaves the display window {size}", path)
    if full_frame:
        out = {}
        for n, a in chans.items():
            full = np.zeros((size[1], size[0]), a.dtype)
            full[y0:y0 + a.shape[0], x0:x0 + a.shape[1]] = a
            out[n] = full
        return out, (0, 0), size
    return chans, (x0, y0), size


__all__ = ["COMPRESSION", "read_channels", "write_channels"]
