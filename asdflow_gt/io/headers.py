"""Image headers read before any pixel is decoded: the size, channels and storage of an OpenEXR
or PNG file, from its first bytes, by a reader that never allocates more than the header holds.

The readers of :mod:`.exr` and :mod:`.files` compare what a header declares with what the caller
expects (the camera's resolution from capture.json, a sample's from its meta.json, a prediction's
from its ground truth) and only then decode. Where nothing is expected, the pixel ceiling applies
(:func:`pixel_limit`, in the spirit of Pillow's ``MAX_IMAGE_PIXELS``): ``ASDFLOW_MAX_PIXELS``
raises it. From the header alone we also refuse what none of our formats uses: deep images,
subsampled channels, a display window that does not start at (0, 0), a data window outside it,
more parts than the format has.
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass

from ..errors import InputError

#: the environment variable that raises the pixel ceiling (a number of pixels, e.g. 300000000)
PIXEL_LIMIT_ENV = "ASDFLOW_MAX_PIXELS"
#: the default ceiling on width x height of one image: 8192 x 8192
PIXEL_LIMIT = 8192 * 8192
#: where no size is expected, an EXR may decode at most this many bytes per pixel of the ceiling
#: (four float channels: 1 GiB at the default ceiling)
DECODE_BYTES_PER_PIXEL = 16
#: the most header bytes an EXR may have before its pixels (thousands of channels fit easily)
HEADER_LIMIT = 16 << 20
#: the most channels one part may list (thousands of extra channels are skipped, not decoded)
MAX_CHANNELS = 65536
#: what the channels of an EXR that are *not* read may add to one decoded chunk of lines
UNREAD_CHUNK_LIMIT = 64 << 20

_EXR_MAGIC = b"\x76\x2f\x31\x01"
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_TILED, _LONG_NAMES, _DEEP, _MULTIPART = 0x200, 0x400, 0x800, 0x1000
#: OpenEXR pixel types, by their number in a channel list
PIXEL_TYPES = {0: "uint", 1: "half", 2: "float"}
_PIXEL_BYTES = {"uint": 4, "half": 2, "float": 4}
#: scan lines per compressed chunk, by compression number (none, rle, zips: 1; zip, pxr24: 16; ...;
#: an upper bound where versions differ, 256 for a number not listed)
_CHUNK_LINES = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32, 5: 16, 6: 32, 7: 32, 8: 32, 9: 256, 10: 256, 11: 32, 12: 256, 13: 32}


def pixel_limit() -> int:
    """The pixel ceiling in force: ``ASDFLOW_MAX_PIXELS`` or :data:`PIXEL_LIMIT`."""
    raw = os.environ.get(PIXEL_LIMIT_ENV)
    if not raw:
        return PIXEL_LIMIT
    try:
        value = int(float(raw))
    except ValueError:
        raise InputError(f"{PIXEL_LIMIT_ENV} must be a number of pixels, got {raw!r}") from None
    if value < 1:
        raise InputError(f"{PIXEL_LIMIT_ENV} must be positive, got {raw!r}")
    return value


def check_pixels(width, height, where, what: str = "image") -> None:
    """An :class:`InputError` naming ``where`` when ``width`` x ``height`` exceeds the ceiling."""
    limit = pixel_limit()
    if width * height > limit:
        raise InputError(f"{what} of {width}x{height} pixels is above the ceiling of {limit} pixels "
                         f"(set {PIXEL_LIMIT_ENV} to read larger images)", where)


# ----------------------------------------------------------------------------- OpenEXR
@dataclass(frozen=True)
class ExrPart:
    """One part's header: name (None in a single-part file), storage type ('scanlineimage',
    'tiledimage', 'deepscanline', 'deeptile'), channels ``{name: 'uint'|'half'|'float'}``, data
    and display windows (x0, y0, x1, y1) with inclusive ends, and the compression number."""
    name: str | None
    type: str
    channels: dict
    data_window: tuple
    display_window: tuple
    compression: int

    @property
    def display_size(self) -> tuple[int, int]:
        x0, y0, x1, y1 = self.display_window
        return x1 - x0 + 1, y1 - y0 + 1

    @property
    def data_size(self) -> tuple[int, int]:
        x0, y0, x1, y1 = self.data_window
        return max(x1 - x0 + 1, 0), max(y1 - y0 + 1, 0)

    def chunk_bytes(self, names) -> int:
        """Bytes of one decoded chunk of scan lines holding the channels ``names``."""
        lines = _CHUNK_LINES.get(self.compression, 256)
        return self.data_size[0] * lines * sum(_PIXEL_BYTES[self.channels[n]] for n in names)


class _Bytes:
    """Bytes of a file read on demand, in growing blocks, never past :data:`HEADER_LIMIT`."""

    def __init__(self, read, where):
        self._read, self.where, self.buf, self.pos = read, where, b"", 0

    def need(self, n: int) -> None:
        while len(self.buf) < self.pos + n:
            if len(self.buf) >= HEADER_LIMIT:
                raise InputError(f"EXR header is longer than {HEADER_LIMIT >> 20} MB", self.where)
            more = self._read(max(64 << 10, len(self.buf)))
            if not more:
                raise InputError("cannot read EXR (its header ends early); truncated or not an EXR?", self.where)
            self.buf += more

    def take(self, n: int) -> bytes:
        self.need(n)
        out = self.buf[self.pos:self.pos + n]
        self.pos += n
        return out

    def string(self, limit: int) -> bytes:
        """A null-terminated string of at most ``limit`` bytes (the null is consumed)."""
        out = b""
        while True:
            self.need(1)
            end = self.buf.find(b"\0", self.pos, self.pos + limit + 1)
            if end >= 0:
                out = self.buf[self.pos:end]
                self.pos = end + 1
                return out
            if len(self.buf) >= self.pos + limit + 1:
                raise InputError(f"EXR header: a name longer than {limit} bytes", self.where)
            self.need(len(self.buf) - self.pos + 1)


def _box(value: bytes, where, name: str) -> tuple:
    if len(value) != 16:
        raise InputError(f"EXR header: attribute {name!r} is not a box", where)
    return struct.unpack("<4i", value)


def _chlist(value: bytes, where) -> dict:
    out, pos = {}, 0
    while pos < len(value) and value[pos] != 0:
        end = value.find(b"\0", pos)
        if end < 0 or end + 17 > len(value):
            raise InputError("EXR header: the channel list is cut short", where)
        name = value[pos:end].decode("utf-8", "replace")
        ptype, _, xs, ys = struct.unpack("<iB3xii", value[end + 1:end + 17])
        if ptype not in PIXEL_TYPES:
            raise InputError(f"EXR header: channel {name!r} has unknown pixel type {ptype}", where)
        if name in out:
            raise InputError(f"EXR header: channel {name!r} is listed twice", where)
        if (xs, ys) != (1, 1):
            raise InputError(f"channel {name!r} is subsampled ({xs}x{ys}); only full-resolution channels "
                             f"are read", where)
        out[name] = PIXEL_TYPES[ptype]
        pos = end + 17
        if len(out) > MAX_CHANNELS:
            raise InputError(f"EXR header: more than {MAX_CHANNELS} channels in one part", where)
    return out


def _part(data: _Bytes, long_names: bool, default_type: str) -> ExrPart | None:
    """One header (None at the empty header that ends a multi-part file's list)."""
    limit = 255 if long_names else 31
    attrs, first = {}, True
    while True:
        name = data.string(limit)
        if not name:
            if first:
                return None
            break
        first = False
        kind = data.string(limit)
        (size,) = struct.unpack("<i", data.take(4))
        if size < 0:
            raise InputError(f"EXR header: attribute {name.decode(errors='replace')!r} has size {size}", data.where)
        if name in (b"channels", b"dataWindow", b"displayWindow", b"compression", b"type", b"name"):
            attrs[name.decode()] = data.take(size)
        else:
            data.need(size)
            data.pos += size
        del kind
    where = data.where
    for key in ("channels", "dataWindow", "displayWindow", "compression"):
        if key not in attrs:
            raise InputError(f"EXR header has no {key!r} attribute", where)
    return ExrPart(name=attrs["name"].decode("utf-8", "replace") if "name" in attrs else None,
                   type=attrs["type"].decode("ascii", "replace") if "type" in attrs else default_type,
                   channels=_chlist(attrs["channels"], where),
                   data_window=_box(attrs["dataWindow"], where, "dataWindow"),
                   display_window=_box(attrs["displayWindow"], where, "displayWindow"),
                   compression=attrs["compression"][0] if attrs["compression"] else -1)


def read_exr_header(read, where, *, max_parts: int = 1) -> list[ExrPart]:
    """The part headers of an OpenEXR file, from ``read(n)`` (a file's or stream's read method)
    called only for header bytes. :class:`InputError` naming ``where`` for a file that is not an
    EXR, a deep one, or one with more than ``max_parts`` parts (found before the next is read)."""
    data = _Bytes(read, where)
    try:
        data.need(8)
    except InputError:
        raise InputError("cannot read EXR (shorter than its header); truncated or not an EXR?", where) from None
    if data.take(4) != _EXR_MAGIC:
        raise InputError("cannot read EXR (no EXR magic number); truncated or not an EXR?", where)
    (version,) = struct.unpack("<i", data.take(4))
    if version & 0xFF != 2:
        raise InputError(f"OpenEXR file version {version & 0xFF} (this reader knows version 2)", where)
    if version & _DEEP:
        raise InputError("a deep EXR (samples per pixel); only flat images are read", where)
    multipart = bool(version & _MULTIPART)
    default = "tiledimage" if version & _TILED else "scanlineimage"
    parts = []
    while True:
        part = _part(data, bool(version & _LONG_NAMES), default)
        if part is None:
            break
        parts.append(part)
        if len(parts) > max_parts:
            if max_parts == 1:
                raise InputError("expected a single-part EXR, got a multi-part one", where)
            raise InputError(f"more than {max_parts} parts in one EXR; this file's format has at most "
                             f"{max_parts}", where)
        if not multipart:
            break
    if not parts:
        raise InputError("EXR file with no part", where)
    for p in parts:
        if p.type.startswith("deep"):
            raise InputError(f"a deep EXR part ({p.type}); only flat images are read", where)
        if p.type not in ("scanlineimage", "tiledimage"):
            raise InputError(f"EXR part of unknown type {p.type!r}", where)
    return parts


def check_exr_header(parts: list[ExrPart], where, *, size=None, channels=None, read=None) -> None:
    """Refuse, from the headers alone, what the caller cannot use.

    ``size`` (width, height): the display window every part must have; None: the pixel ceiling,
    and what is decoded at most :data:`DECODE_BYTES_PER_PIXEL` bytes per pixel of it.
    ``channels`` ``{name: kind or (kinds...)}``: where a channel of that name is stored it must be
    of that pixel type (kinds 'uint', 'half', 'float'); ``read``: the channels that will be decoded
    (None: every channel). The channels that are not read may add at most
    :data:`UNREAD_CHUNK_LIMIT` to a chunk. Windows: the display window starts at (0, 0), the data
    window lies inside it, every part has the same display window."""
    first = parts[0].display_size
    if size is None:            # nothing to compare with: what may be decoded is bounded instead
        total = sum(p.display_size[0] * p.display_size[1] *
                    sum(_PIXEL_BYTES[t] for n, t in p.channels.items() if read is None or n in read) for p in parts)
        if total > DECODE_BYTES_PER_PIXEL * pixel_limit():
            raise InputError(f"would decode {total >> 20} MB, more than {DECODE_BYTES_PER_PIXEL} bytes per pixel of the "
                             f"pixel ceiling ({pixel_limit()} pixels; set {PIXEL_LIMIT_ENV} to read larger images)",
                             where)
    for p in parts:
        x0, y0, x1, y1 = p.display_window
        if (x0, y0) != (0, 0):
            raise InputError(f"display window must start at (0, 0), got ({x0}, {y0})", where)
        w, h = p.display_size
        if w < 1 or h < 1:
            raise InputError(f"display window of {w}x{h} pixels", where)
        if p.display_size != first:
            raise InputError(f"part {p.name}: display window {p.display_size} differs from {first}", where)
        if size is not None and p.display_size != tuple(size):
            raise InputError(f"display window {w}x{h} differs from the expected {size[0]}x{size[1]}", where)
        check_pixels(w, h, where, "EXR display window")
        dx0, dy0, dx1, dy1 = p.data_window
        if dx1 >= dx0 and dy1 >= dy0 and (dx0 < 0 or dy0 < 0 or dx1 >= w or dy1 >= h):
            raise InputError(f"data window ({dx0}, {dy0})..({dx1}, {dy1}) leaves the display window {(w, h)}",
                             where)
        if p.type == "tiledimage":
            raise InputError("a tiled EXR; only scan-line images are read (write it with scan lines)", where)
        for name, kinds in (channels or {}).items():
            kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
            if name in p.channels and p.channels[name] not in kinds:
                raise InputError(f"channel {name!r} is {p.channels[name]}, expected {' or '.join(kinds)}", where)
        if read is not None:
            unread = [n for n in p.channels if n not in read]
            if unread and p.chunk_bytes(unread) > UNREAD_CHUNK_LIMIT:
                raise InputError(f"{len(unread)} channel(s) beyond the ones read ({', '.join(unread[:3])}"
                                 f"{', ...' if len(unread) > 3 else ''}) would cost "
                                 f"{p.chunk_bytes(unread) >> 20} MB per block of lines to skip", where)


# ----------------------------------------------------------------------------- PNG
@dataclass(frozen=True)
class PngHeader:
    """A PNG's IHDR: width, height, bit depth and colour type (0 grey, 2 RGB, 3 palette, 4 grey
    + alpha, 6 RGBA)."""
    width: int
    height: int
    bit_depth: int
    color_type: int

    @property
    def channels(self) -> int:
        return {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(self.color_type, 0)

    def raw_bytes(self) -> int:
        """Bytes of the decoded image as stored (one filter byte per row included)."""
        return self.height * (1 + -(-self.width * self.channels * self.bit_depth // 8))


def read_png_header(head: bytes, where) -> PngHeader:
    """The IHDR of a PNG from its first 33 bytes; :class:`InputError` naming ``where`` otherwise."""
    if head[:8] != _PNG_MAGIC:
        raise InputError("cannot decode PNG (no PNG signature)", where)
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise InputError("cannot decode PNG (no IHDR header)", where)
    width, height, depth, color = struct.unpack(">IIBB", head[16:26])
    if width < 1 or height < 1 or depth not in (1, 2, 4, 8, 16) or color not in (0, 2, 3, 4, 6):
        raise InputError(f"cannot decode PNG (header: {width}x{height}, bit depth {depth}, colour type {color})",
                         where)
    return PngHeader(width, height, depth, color)


def check_png_header(header: PngHeader, where, *, shape=None, file_bytes: int | None = None) -> None:
    """``shape`` (height, width): the size the caller expects (None: the pixel ceiling). A file far
    larger than its pixels stored uncompressed is refused too (it is not what its header says)."""
    if shape is not None and (header.height, header.width) != tuple(shape[:2]):
        raise InputError(f"expected shape {tuple(shape[:2])} (height, width), the PNG header says "
                         f"({header.height}, {header.width})", where)
    check_pixels(header.width, header.height, where, "PNG")
    if file_bytes is not None and file_bytes > 2 * header.raw_bytes() + (16 << 20):
        raise InputError(f"{file_bytes} bytes for a {header.width}x{header.height} PNG (more than its "
                         f"uncompressed pixels)", where)


__all__ = ["DECODE_BYTES_PER_PIXEL", "ExrPart", "HEADER_LIMIT", "MAX_CHANNELS", "PIXEL_LIMIT", "PIXEL_LIMIT_ENV", "PIXEL_TYPES", "PngHeader",
           "UNREAD_CHUNK_LIMIT", "check_exr_header", "check_png_header", "check_pixels", "pixel_limit",
           "read_exr_header", "read_png_header"]
