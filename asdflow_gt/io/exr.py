"""OpenEXR read/write of named 2-D channels (float32, uint32; float16 refused for flow).

Readers place a data window (a crop of the display window) at its offset; a multi-part file's
parts each at theirs. Writers use lossless compression (ZIP by default) and write scanline
images whose headers hold no time or host.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import OpenEXR

from ..errors import InputError, require_file
from .headers import check_exr_header, read_exr_header
from .native import native_output_captured

COMPRESSION = {
    "zip": OpenEXR.ZIP_COMPRESSION,
    "zips": OpenEXR.ZIPS_COMPRESSION,
    "zstd": OpenEXR.ZSTD_COMPRESSION,
    "piz": OpenEXR.PIZ_COMPRESSION,
    "none": OpenEXR.NO_COMPRESSION,
}
_ALLOWED = (np.dtype(np.float32), np.dtype(np.uint32))
_pool_pid: int | None = None


def _threads() -> int:
    return max(int(os.environ.get("ASDFLOW_EXR_THREADS") or min(os.cpu_count() or 1, 8)), 0)


def _quiesce_before_fork() -> None:
    """Stop the pool's threads before this process forks (they are idle between calls): a child then
    inherits no pool at all, and starts its own on first use (:func:`_use_threads`)."""
    if _pool_pid == os.getpid():
        OpenEXR.set_global_thread_count(0)


def _restart_after_fork_in_parent() -> None:
    if _pool_pid == os.getpid():
        OpenEXR.set_global_thread_count(_threads())


def _forget_pool_in_child() -> None:
    global _pool_pid
    _pool_pid = None


os.register_at_fork(before=_quiesce_before_fork, after_in_parent=_restart_after_fork_in_parent,
                    after_in_child=_forget_pool_in_child)


def _use_threads() -> None:
    """Set up OpenEXR's global thread pool for this process, once: every core (the bytes do not
    depend on it), or ``ASDFLOW_EXR_THREADS`` threads (split workers run one each, so as not to
    oversubscribe). Every OpenEXR call then uses the global pool (its default).

    A forked child must not inherit a pool whose threads are gone (waiting on it hangs, and
    dropping it crashed once the process had also made a GL context: the Blender town, then
    pyrender, then a DataLoader worker). So every ``os.fork`` (torch's DataLoader, multiprocessing,
    subprocess with a ``preexec_fn``) stops the pool first and restarts it in the parent
    (``os.register_at_fork``), and the child starts a pool of its own on first use."""
    global _pool_pid
    pid = os.getpid()
    if _pool_pid != pid:
        OpenEXR.set_global_thread_count(_threads())
        _pool_pid = pid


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
    arrays, shape = _checked(channels)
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


@dataclass(frozen=True)
class PartInfo:
    """One part of an EXR file: its name (None in a single-part file), data window (x0, y0, x1, y1)
    with inclusive ends, channel names and compression (a key of :data:`COMPRESSION`)."""
    name: str | None
    window: tuple
    channels: tuple
    compression: str


def write_parts(path, parts: list, compression: str = "zip", display_size: tuple[int, int] | None = None) -> None:
    """Write a multi-part EXR: ``parts`` is a list of ``(name, {channel: (h, w) array}, data_window)``
    with ``data_window`` = (x0, y0, x1, y1) inclusive, or None for the whole display window
    ``display_size`` = (width, height). ``path`` may be a binary stream."""
    if compression not in COMPRESSION:
        raise ValueError(f"unknown EXR compression {compression!r}; one of {sorted(COMPRESSION)}")
    w, h = display_size
    display = (np.array([0, 0], np.int32), np.array([w - 1, h - 1], np.int32))
    out = []
    for name, channels, window in parts:
        arrays, shape = _checked(channels)
        x0, y0, x1, y1 = window if window is not None else (0, 0, w - 1, h - 1)
        if (y1 - y0 + 1, x1 - x0 + 1) != shape:
            raise ValueError(f"part {name}: data window {window} does not match channel shape {shape}")
        header = {"compression": COMPRESSION[compression], "type": OpenEXR.scanlineimage,
                  "dataWindow": (np.array([x0, y0], np.int32), np.array([x1, y1], np.int32)),
                  "displayWindow": display}
        out.append(OpenEXR.Part(header, arrays, name=name))
    _use_threads()
    OpenEXR.File(out).write(path if hasattr(path, "write") else str(path))


def _checked(channels: dict) -> tuple[dict, tuple]:
    arrays, shape = {}, None
    for name in sorted(channels):
        a = np.asarray(channels[name])
        if a.dtype not in _ALLOWED or a.ndim != 2:
            raise ValueError(f"EXR channel {name!r}: expected 2-D float32 or uint32, got {a.shape} {a.dtype}")
        if shape is not None and a.shape != shape:
            raise ValueError(f"EXR channel {name!r}: shape {a.shape} differs from {shape}")
        shape = a.shape
        arrays[name] = np.ascontiguousarray(a)     # OpenEXR replaces the dict values, not the data
    return arrays, shape


_COMPRESSION_NAME = {v: k for k, v in COMPRESSION.items()}


_DTYPES = {"uint": np.dtype(np.uint32), "half": np.dtype(np.float16), "float": np.dtype(np.float32)}
#: channels that are not read may be decoded with the rest (and dropped) up to this many bytes;
#: beyond it a single-part file is read channel by channel, a multi-part one refused
_UNREAD_DECODE_LIMIT = 16 << 20


@dataclass(frozen=True)
class Expect:
    """What a caller expects of an EXR, checked against its header before any pixel is decoded.

    ``size`` (width, height): the display window (None: the pixel ceiling of
    :mod:`~asdflow_gt.io.headers` applies); ``read``: the channels to decode (None: all), the
    others are skipped; ``allowed``: the only channel names the file may hold (None: any);
    ``types`` ``{name: 'uint'|'half'|'float' or a tuple of them}``: the pixel type a channel must
    have where present; ``max_parts``: the most parts the format uses."""
    size: tuple | None = None
    read: frozenset | None = None
    allowed: frozenset | None = None
    types: dict | None = None
    max_parts: int = 1
    required: tuple = ()


def _header(path: Path, stream, expect: Expect) -> list:
    parts = read_header(path, stream=stream, max_parts=expect.max_parts)
    if expect.allowed is not None:
        for part in parts:
            other = sorted(n for n in part.channels if n not in expect.allowed)
            if other:
                raise InputError(f"channel(s) {other[:3]}{' ...' if len(other) > 3 else ''} are not part of "
                                 f"this file's format", path)
    have = {n for part in parts for n in part.channels}
    missing = [n for n in expect.required if n not in have]
    if missing:
        has = sorted(have)
        raise InputError(f"missing channel(s) {missing}; has {has[:8]}{' ...' if len(has) > 8 else ''}", path)
    check_exr_header(parts, path, size=expect.size, channels=expect.types, read=expect.read)
    return parts


def _read_selected(path: Path, stream, part, names) -> dict:
    """The channels ``names`` of a single-part file, decoded alone (the others are skipped)."""
    names = [n for n in sorted(part.channels) if n in names]
    w, h = part.data_size
    f = OpenEXR.InputFile(str(path) if stream is None else stream)
    try:
        data = f.channels(names) if names else []
    finally:
        f.close()
    return {n: np.frombuffer(b, _DTYPES[part.channels[n]]).reshape(h, w) for n, b in zip(names, data)}


def _open(path: Path, stream, expect: Expect = Expect()):
    headers = _header(path, stream, expect)
    read = expect.read
    unread = 0 if read is None else sum(
        p.data_size[0] * p.data_size[1] * sum(4 for n in p.channels if n not in read) for p in headers)
    _use_threads()
    with native_output_captured() as native:
        try:
            if unread > _UNREAD_DECODE_LIMIT:
                if len(headers) > 1:
                    raise InputError(f"{unread >> 20} MB of channels beyond the ones read in a multi-part "
                                     f"EXR", path)
                part = headers[0]
                (x0, y0, x1, y1), (_, _, w1, h1) = part.data_window, part.display_window
                header = {"dataWindow": ((x0, y0), (x1, y1)), "displayWindow": ((0, 0), (w1, h1)),
                          "compression": OpenEXR.Compression(part.compression)}
                return [(None, header, _read_selected(path, stream, part, read))]
            f = OpenEXR.File(str(path) if stream is None else stream, separate_channels=True)
            parts = [(p.name() if len(f.parts) > 1 else None, p.header,
                      {n: np.asarray(c.pixels) for n, c in p.channels.items() if read is None or n in read})
                     for p in f.parts]
            if parts:
                return parts
            # a file cut after its magic number: OpenEXR gives no parts at all rather than an error
            error, library = None, _first_line(native(), path)
        except InputError:
            raise
        except Exception as exc:  # OpenEXR raises plain Exceptions for truncated/corrupt files
            error = exc
            library = _first_line(native(), path)
    detail = library or ("no readable part" if error is None else f"{error.__class__.__name__}: {error}")
    detail = detail.replace(f"'{path}'", "the file").replace(str(path), "the file")
    raise InputError(f"cannot read EXR ({detail}); truncated or not an EXR?", path) from None


def _window(header, path) -> tuple[tuple, tuple]:
    """((x0, y0, x1, y1) inclusive data window, (width, height) display size), checked."""
    (dx0, dy0), (dx1, dy1) = (np.asarray(v) for v in header["dataWindow"])
    (wx0, wy0), (wx1, wy1) = (np.asarray(v) for v in header["displayWindow"])
    if (wx0, wy0) != (0, 0):
        raise InputError(f"display window must start at (0, 0), got ({wx0}, {wy0})", path)
    size = (int(wx1) + 1, int(wy1) + 1)
    if dx0 < 0 or dy0 < 0 or dx1 >= size[0] or dy1 >= size[1]:
        raise InputError(f"data window ({dx0}, {dy0})..({dx1}, {dy1}) leaves the display window {size}", path)
    return (int(dx0), int(dy0), int(dx1), int(dy1)), size


def read_header(path, *, stream=None, max_parts: int = 64) -> list:
    """The part headers (:class:`~asdflow_gt.io.headers.ExrPart`) of an EXR, read without
    decoding a pixel; :class:`InputError` naming the file as for the readers."""
    path = Path(path)
    if stream is None:
        require_file(path)
    if stream is None:
        with open(path, "rb") as f:
            return read_exr_header(f.read, path, max_parts=max_parts)
    start = stream.tell()
    try:
        return read_exr_header(stream.read, path, max_parts=max_parts)
    finally:
        stream.seek(start)


def read_parts(path, *, stream=None, expect: Expect | None = None) -> tuple[dict, tuple[int, int], list[PartInfo]]:
    """Read every part of an EXR (single- or multi-part) into full-frame arrays.

    ``expect`` (:class:`Expect`) is checked against the headers before any pixel is decoded;
    by default any number of parts (up to 64) of any size up to the pixel ceiling.

    Returns ``(channels, (width, height), parts)``: each channel placed at its part's data window
    in a zero-filled display-window array (no copy where the window is the whole image), and what
    each part held. :class:`InputError` naming the file for a missing, truncated or unreadable
    file, parts of different display windows, or a channel stored twice."""
    path = Path(path)
    if stream is None:
        require_file(path)
    out, size, infos = {}, None, []
    for name, header, chans in _open(path, stream, Expect(max_parts=64) if expect is None else expect):
        window, part_size = _window(header, path)
        if size is not None and part_size != size:
            raise InputError(f"part {name}: display window {part_size} differs from {size}", path)
        size = part_size
        x0, y0, x1, y1 = window
        whole = (x0, y0, x1, y1) == (0, 0, size[0] - 1, size[1] - 1)
        for n, a in chans.items():
            if n in out:
                raise InputError(f"channel {n!r} is stored in two parts", path)
            if whole:
                out[n] = a
            else:
                full = np.zeros((size[1], size[0]), a.dtype)
                full[y0:y1 + 1, x0:x1 + 1] = a
                out[n] = full
        infos.append(PartInfo(name, window, tuple(sorted(chans)),
                              _COMPRESSION_NAME.get(header.get("compression"), str(header.get("compression")))))
    return out, size, infos


def read_channels(path, names=None, full_frame: bool = False, *, stream=None, optional=(),
                  expect: Expect | None = None):
    """Read a single-part EXR; returns ``(channels, (x0, y0), (width, height))``.

    With ``stream`` (a binary file object, e.g. a tar member) the image is read from it and
    ``path`` only names it in error messages.

    ``names``: the channels to read, each required (None: every channel); ``optional``: channels
    read where the file has them. Other channels are not decoded. ``expect`` (:class:`Expect`,
    its ``read`` set from ``names``) is checked against the header first.

    ``channels`` holds the data window only, unless ``full_frame`` is true, in which case each
    channel is placed into a zero-filled display-window array and the offset is (0, 0) (a
    multi-part file is read that way too, see :func:`read_parts`).
    Raises :class:`InputError` naming the file for a missing, truncated or unreadable file.
    """
    path = Path(path)
    expect = Expect(max_parts=64 if full_frame else 1) if expect is None else expect
    if names is not None:
        expect = replace(expect, read=frozenset(names) | frozenset(optional), required=tuple(names))
    if full_frame:
        chans, size, _ = read_parts(path, stream=stream, expect=expect)
        x0 = y0 = 0
    else:
        if stream is None:
            require_file(path)
        parts = _open(path, stream, replace(expect, max_parts=1))
        _, header, chans = parts[0]
        (x0, y0, _, _), size = _window(header, path)
    if names is not None:
        missing = [n for n in names if n not in chans]
        if missing:
            has = sorted(chans)
            raise InputError(f"missing channel(s) {missing}; has {has[:8]}{' ...' if len(has) > 8 else ''}", path)
        chans = {n: chans[n] for n in (*names, *optional) if n in chans}
    return chans, (x0, y0), size


__all__ = ["COMPRESSION", "Expect", "PartInfo", "read_channels", "read_header", "read_parts", "write_channels", "write_parts"]
