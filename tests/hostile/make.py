"""The hostile corpus: small files that declare far more than they hold, or what no reader of
ours should follow. Generated, never committed: ``python tests/hostile/make.py DIR`` writes every
case to DIR (each at most a few MB on disk, most a few kB), and the tests import :func:`make`.

Each case is ``(name, role, path)``: the role says where in a capture, a data set or a prediction
folder the file stands in for a valid one (:data:`ROLES`). The EXRs are written byte by byte here
(:func:`exr_bytes`), so a bomb is a real, decodable image (the tests decode small ones of the
same writer with OpenEXR), not merely a bad header.
"""
from __future__ import annotations

import io
import struct
import sys
import tarfile
import zlib
from pathlib import Path

#: where a case stands in: a capture's depth / background / object / instance / semantic / rgb file, a sample's flow EXR,
#: meta.json or rgb.png (in a sample directory), a whole shard, a prediction EXR
ROLES = ("capture.depth", "capture.background", "capture.object", "capture.instance", "capture.semantic",
         "capture.rgb", "capture.json",
         "sample.flow", "sample.meta", "sample.rgb", "shard", "dataset.manifest", "prediction", "split.yaml",
         "scene.yaml")

#: every case: file name -> role
CASES = {
    "depth_bomb.exr": "capture.depth",
    "depth_window_bomb.exr": "capture.depth",
    "background_bomb.exr": "capture.background",
    "object_bomb.exr": "capture.object",
    "semantic_bomb.png": "capture.semantic",
    "instance_bomb.png": "capture.instance",
    "rgb_bomb.png": "capture.rgb",
    "flow_bomb.exr": "sample.flow",
    "flow_window_bomb.exr": "sample.flow",
    "sample_rgb_bomb.png": "sample.rgb",
    "prediction_bomb.exr": "prediction",
    "prediction_window_bomb.exr": "prediction",
    "many_channels.exr": "capture.depth",
    "many_channels_flow.exr": "sample.flow",
    "many_channels_prediction.exr": "prediction",
    "deep.exr": "capture.depth",
    "tiled.exr": "capture.depth",
    "many_parts.exr": "sample.flow",
    "half_depth.exr": "capture.depth",
    "offset_display.exr": "capture.depth",
    "sparse.tar": "shard",
    "symlink.tar": "shard",
    "hardlink.tar": "shard",
    "dotdot.tar": "shard",
    "absolute.tar": "shard",
    "huge_meta.tar": "shard",
    "deep.json": "sample.meta",
    "deep_capture.json": "capture.json",
    "huge.json": "sample.meta",
    "huge_capture.json": "capture.json",
    "bigint.json": "sample.meta",
    "bigint_capture.json": "capture.json",
    "bigint_manifest.json": "dataset.manifest",
    "bigint_split.yaml": "split.yaml",
    "bigint_scene.yaml": "scene.yaml",
    "exif_rgb.png": "sample.rgb",
    "deep_manifest.json": "dataset.manifest",
    "huge_manifest.json": "dataset.manifest",
    "deep_split.yaml": "split.yaml",
    "huge_split.yaml": "split.yaml",
    "deep_scene.yaml": "scene.yaml",
    "huge_scene.yaml": "scene.yaml",
}

_TYPES = {"uint": 0, "half": 1, "float": 2}
_BYTES = {"uint": 4, "half": 2, "float": 4}
ZIP, NONE = 3, 0


def _attr(name: str, kind: str, value: bytes) -> bytes:
    return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value


def _header(width, height, channels: dict, compression: int, *, data_window=None, extra=b"", type_name=None,
            part_name=None, chunks=None) -> bytes:
    chl = b"".join(n.encode() + b"\0" + struct.pack("<iB3xii", _TYPES[t], 0, 1, 1) for n, t in sorted(channels.items()))
    x0, y0, x1, y1 = data_window or (0, 0, width - 1, height - 1)
    out = (_attr("channels", "chlist", chl + b"\0") + _attr("compression", "compression", bytes([compression]))
           + _attr("dataWindow", "box2i", struct.pack("<4i", x0, y0, x1, y1))
           + _attr("displayWindow", "box2i", struct.pack("<4i", 0, 0, width - 1, height - 1))
           + _attr("lineOrder", "lineOrder", b"\0") + _attr("pixelAspectRatio", "float", struct.pack("<f", 1))
           + _attr("screenWindowCenter", "v2f", struct.pack("<2f", 0, 0))
           + _attr("screenWindowWidth", "float", struct.pack("<f", 1)) + extra)
    if type_name is not None:
        out += _attr("type", "string", type_name.encode())
    if part_name is not None:
        out += _attr("name", "string", part_name.encode())
    if chunks is not None:
        out += _attr("chunkCount", "int", struct.pack("<i", chunks))
    return out + b"\0"


def exr_bytes(width: int, height: int, channels: dict, *, data_window=None, compression: int = ZIP,
              flags: int = 0, parts: int = 1) -> bytes:
    """A scan-line OpenEXR of zeros, ``channels`` ``{name: 'float'|'half'|'uint'}``, every part the
    same. With ZIP compression a chunk of 16 zero lines is one short zlib stream repeated, so the
    file stays small whatever it declares. ``flags`` are added to the version field (0x800: deep)."""
    x0, y0, x1, y1 = data_window or (0, 0, width - 1, height - 1)
    w, h = x1 - x0 + 1, y1 - y0 + 1
    lines = 16 if compression == ZIP else 1
    row = w * sum(_BYTES[t] for t in channels.values())
    multipart = parts > 1
    n_chunks = -(-h // lines)
    headers = b"".join(_header(width, height, channels, compression, data_window=data_window,
                               type_name="scanlineimage" if multipart else None,
                               part_name=f"p{i}" if multipart else None, chunks=n_chunks if multipart else None)
                       for i in range(parts)) + (b"\0" if multipart else b"")
    version = 2 | flags | (0x1000 if multipart else 0)
    start = 8 + len(headers) + 8 * n_chunks * parts
    body, offsets = io.BytesIO(), []
    cache = {}
    for p in range(parts):
        for c in range(n_chunks):
            n = min(lines, h - c * lines) * row
            if n not in cache:     # zeros, reordered and delta-predicted: a 0 then 128s
                raw = b"\0" + b"\x80" * (n - 1)
                cache[n] = zlib.compress(raw, 9) if compression == ZIP else bytes(n)
            data = cache[n]
            offsets.append(start + body.tell())
            body.write((struct.pack("<i", p) if multipart else b"") + struct.pack("<ii", y0 + c * lines, len(data)) + data)
    return (b"\x76\x2f\x31\x01" + struct.pack("<i", version) + headers
            + struct.pack(f"<{len(offsets)}Q", *offsets) + body.getvalue())


def png_bytes(width: int, height: int, *, bit_depth: int = 8, color_type: int = 0) -> bytes:
    """A PNG of zeros (a 20000 x 20000 one is about 1 MB): every byte of its image data is 0, so
    one deflate block, flushed to reset the history, is repeated, and the zlib checksum of n
    zero bytes is (n mod 65521) << 16 | 1."""
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[color_type]
    total = height * (1 + width * channels * bit_depth // 8)
    block = 1 << 22
    comp = zlib.compressobj(9, zlib.DEFLATED, -15)
    comp.compress(bytes(block))
    comp.flush(zlib.Z_FULL_FLUSH)                       # the first block differs (no history yet)
    repeat = comp.compress(bytes(block)) + comp.flush(zlib.Z_FULL_FLUSH)
    first = zlib.compressobj(9, zlib.DEFLATED, -15)
    head = first.compress(bytes(block)) + first.flush(zlib.Z_FULL_FLUSH)
    full, rest = divmod(total, block)
    tail = zlib.compressobj(9, zlib.DEFLATED, -15)
    end = tail.compress(bytes(rest)) + tail.flush(zlib.Z_FINISH)
    body = head + repeat * max(full - 1, 0) if full else b""
    stream = b"\x78\xda" + body + end + struct.pack(">I", ((total % 65521) << 16) | 1)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, color_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", stream) + chunk(b"IEND", b"")


def _tar(members: list) -> bytes:
    """A tar of ``(TarInfo, bytes or None)``."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.GNU_FORMAT) as tf:
        for info, data in members:
            tf.addfile(info, None if data is None else io.BytesIO(data))
    return buf.getvalue()


def sparse_tar(key: str, declared: int) -> bytes:
    """A tar whose member ``{key}.flow.exr`` is a GNU sparse file of ``declared`` bytes, all holes."""
    info = tarfile.TarInfo(f"{key}.flow.exr")
    info.type, info.size = tarfile.GNUTYPE_SPARSE, 0
    buf = bytearray(info.tobuf(tarfile.GNU_FORMAT))
    # the old GNU sparse header: one map entry (offset, 0 bytes) at 386, realsize at 483
    buf[386:398] = b"%011o\0" % 0
    buf[398:410] = b"%011o\0" % 0
    buf[483:495] = b"%011o\0" % declared
    buf[148:156] = b" " * 8
    buf[148:156] = b"%06o\0 " % (sum(buf) & 0o7777777)
    return bytes(buf) + bytes(1024)


def _link(name: str, kind, target: str) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.type, info.linkname = kind, target
    return info


def _file(name: str, data: bytes) -> tuple:
    info = tarfile.TarInfo(name)
    info.size = len(data)
    return info, data


#: cases that are valid apart from what costs nothing to skip: they must read as the valid input
#: does (thousands of channels nobody reads; an EXIF orientation that must not turn the pixels)
READABLE = ("many_channels.exr", "many_channels_prediction.exr", "exif_rgb.png")


def make(out, *, width: int = 96, height: int = 72, key: str = "analytic_0000/front/000000", depth=None) -> list:
    """Write every case under ``out``; ``width`` x ``height`` is the valid input's size (so a
    case can match it where only one thing is wrong), ``depth`` the (height, width) float32 Z of
    the valid depth.exr (many_channels.exr holds it, else zeros). Returns ``[(name, role, path)]``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    big = 20000
    sample_channels = {"full.u": "float", "full.v": "float", "full.valid": "uint", "full.noc": "uint",
                       "full.instance": "uint", "M0.u": "float", "M0.v": "float", "M0.mask": "uint", "M0.valid": "uint"}
    cases = {
        # decompression bombs, one per role: a few kB declaring gigabytes
        ("depth_bomb.exr", "capture.depth"): exr_bytes(big, big, {"Z": "float"}),
        ("depth_window_bomb.exr", "capture.depth"): exr_bytes(big, big, {"Z": "float"}, data_window=(0, 0, 0, 0)),
        ("background_bomb.exr", "capture.background"): exr_bytes(big, big, {"Z": "float"}),
        ("object_bomb.exr", "capture.object"): exr_bytes(big, big, {"Z": "float"}),
        ("semantic_bomb.png", "capture.semantic"): png_bytes(big, big),
        ("instance_bomb.png", "capture.instance"): png_bytes(big, big, bit_depth=16),
        ("rgb_bomb.png", "capture.rgb"): png_bytes(big, big, color_type=2),
        ("flow_bomb.exr", "sample.flow"): exr_bytes(big // 2, big // 2, sample_channels),
        ("flow_window_bomb.exr", "sample.flow"): exr_bytes(big, big, sample_channels, data_window=(0, 0, 0, 0)),
        ("sample_rgb_bomb.png", "sample.rgb"): png_bytes(big, big, color_type=2),
        ("prediction_bomb.exr", "prediction"): exr_bytes(big // 2, big // 2, {"full.u": "float", "full.v": "float",
                                                                   "M0.u": "float", "M0.v": "float"}),
        ("prediction_window_bomb.exr", "prediction"): exr_bytes(big, big, {"full.u": "float", "full.v": "float",
                                                                          "M0.u": "float", "M0.v": "float"},
                                                               data_window=(0, 0, 0, 0)),
        # thousands of channels at the right size
        ("many_channels.exr", "capture.depth"): _many_channels(width, height, depth),
        ("many_channels_flow.exr", "sample.flow"): exr_bytes(width, height, {**sample_channels,
                                                                              **{f"aov{i:05d}": "float" for i in range(5000)}}),
        ("many_channels_prediction.exr", "prediction"): exr_bytes(width, height, {
            "full.u": "float", "full.v": "float", "M0.u": "float", "M0.v": "float", "M1.u": "float",
            "M1.v": "float", "M1.mask": "uint",
            **{f"aov{i:05d}": "float" for i in range(5000)}}),
        # storage our formats do not use
        ("deep.exr", "capture.depth"): exr_bytes(width, height, {"Z": "float"}, flags=0x800),
        ("tiled.exr", "capture.depth"): _tiled(width, height),
        ("many_parts.exr", "sample.flow"): exr_bytes(width, height, sample_channels, parts=40),
        ("half_depth.exr", "capture.depth"): exr_bytes(width, height, {"Z": "half"}),
        ("offset_display.exr", "capture.depth"): _offset_display(width, height),
        # archives
        ("sparse.tar", "shard"): sparse_tar(key, 8 << 30),
        ("symlink.tar", "shard"): _tar([(_link(f"{key}.flow.exr", tarfile.SYMTYPE, "/etc/passwd"), None)]),
        ("hardlink.tar", "shard"): _tar([(_link(f"{key}.flow.exr", tarfile.LNKTYPE, "../../x"), None)]),
        ("dotdot.tar", "shard"): _tar([_file(f"../../{key}.meta.json", b"{}")]),
        ("absolute.tar", "shard"): _tar([_file(f"/tmp/{key}.meta.json", b"{}")]),
        ("huge_meta.tar", "shard"): _huge_member(f"{key}.meta.json", 4 << 30),
        # text
        ("deep.json", "sample.meta"): ("[" * 100_000 + "]" * 100_000).encode(),
        ("deep_capture.json", "capture.json"): ("[" * 100_000 + "]" * 100_000).encode(),
        # a number of more digits than Python converts by default
        ("bigint.json", "sample.meta"): b'{"frame": ' + b"9" * 5000 + b"}",
        ("bigint_capture.json", "capture.json"): b'{"frames": ' + b"9" * 5000 + b"}",
        ("bigint_manifest.json", "dataset.manifest"): b'{"seed": ' + b"9" * 5000 + b"}",
        ("bigint_split.yaml", "split.yaml"): b"seed: " + b"9" * 5000 + b"\n",
        ("bigint_scene.yaml", "scene.yaml"): b"name: x\nseed: " + b"9" * 5000 + b"\n",
        # an RGB frame of the right size whose EXIF orientation would turn it on decoding
        ("exif_rgb.png", "sample.rgb"): _with_exif(png_bytes(width, height, color_type=2)),
        ("deep_manifest.json", "dataset.manifest"): ("[" * 100_000 + "]" * 100_000).encode(),
        ("deep_split.yaml", "split.yaml"): ("a: " + "[" * 100_000 + "]" * 100_000 + "\n").encode(),
        ("deep_scene.yaml", "scene.yaml"): ("a: " + "[" * 100_000 + "]" * 100_000 + "\n").encode(),
    }
    written = []
    huge = {"huge.json": "sample.meta", "huge_capture.json": "capture.json", "huge_manifest.json": "dataset.manifest",
            "huge_split.yaml": "split.yaml", "huge_scene.yaml": "scene.yaml"}
    assert {n for n, _ in cases} | set(huge) == set(CASES)
    for (name, role), data in cases.items():
        p = out / name
        p.write_bytes(data)
        written.append((name, role, p))
    for name, role in huge.items():
        p = out / name                       # 1 GB declared, nothing on disk (a sparse file)
        with open(p, "wb") as f:
            f.write(b'{"a": "' if name.endswith(".json") else b'a: "')
            f.truncate(1 << 30)
        written.append((name, role, p))
    return written


def _many_channels(width: int, height: int, depth) -> bytes:
    """Z (``depth``, or zeros) and 5000 more channels of zeros."""
    if depth is None:
        return exr_bytes(width, height, {"Z": "float", **{f"aov{i:05d}": "float" for i in range(5000)}})
    import numpy as np
    import OpenEXR
    zeros = np.zeros((height, width), np.float32)        # one buffer for every extra channel
    buf = io.BytesIO()
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                 {"Z": np.ascontiguousarray(depth, np.float32), **{f"aov{i:05d}": zeros for i in range(5000)}}).write(buf)
    return buf.getvalue()


def _with_exif(png: bytes) -> bytes:
    """``png`` with an eXIf chunk saying "rotate 90 degrees" (orientation 6) after its IHDR."""
    exif = b"MM\0*\0\0\0\x08\0\x01\x01\x12\0\x03\0\0\0\x01\0\x06\0\0\0\0\0\0"
    chunk = struct.pack(">I", len(exif)) + b"eXIf" + exif + struct.pack(">I", zlib.crc32(b"eXIf" + exif))
    return png[:33] + chunk + png[33:]


def _tiled(width: int, height: int) -> bytes:
    import numpy as np
    import OpenEXR
    buf = io.BytesIO()
    tiles = OpenEXR.TileDescription()
    tiles.xSize, tiles.ySize, tiles.mode = 16, 16, OpenEXR.ONE_LEVEL
    header = {"type": OpenEXR.tiledimage, "compression": OpenEXR.ZIP_COMPRESSION, "tiles": tiles}
    OpenEXR.File(header, {"Z": np.ones((height, width), np.float32)}).write(buf)
    return buf.getvalue()


def _offset_display(width: int, height: int) -> bytes:
    data = bytearray(exr_bytes(width, height, {"Z": "float"}))
    at = data.index(b"displayWindow\0box2i\0") + len(b"displayWindow\0box2i\0") + 4
    data[at:at + 16] = struct.pack("<4i", 5, 5, width + 4, height + 4)
    return bytes(data)


def _huge_member(name: str, declared: int) -> bytes:
    """A tar header declaring ``declared`` bytes for ``name``, followed by almost nothing."""
    info = tarfile.TarInfo(name)
    info.size = declared
    return info.tobuf(tarfile.GNU_FORMAT) + bytes(1024)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python tests/hostile/make.py DIR")
    for name, role, path in make(sys.argv[1]):
        print(f"{role:18s} {path.stat().st_size:>10d} bytes on disk  {name}")
