"""Headers before pixels: our EXR header reader agrees with OpenEXR's, refuses from the header
what our formats do not use, skips channels nobody reads (with the same result as decoding them),
and the pixel ceiling can be raised; tar members are checked from their headers."""
from __future__ import annotations

import importlib.util
import io
import struct
import tarfile
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from asdflow_gt.dataset.tarfiles import iter_tar_entries, iter_tar_members
from asdflow_gt.errors import InputError
from asdflow_gt.io.exr import Expect, read_channels, read_header, read_parts, write_channels, write_parts
from asdflow_gt.io.files import read_png, write_png
from asdflow_gt.io.headers import PIXEL_LIMIT, PIXEL_LIMIT_ENV, check_pixels, pixel_limit
from asdflow_gt.io.jsonio import TEXT_LIMIT_ENV

_spec = importlib.util.spec_from_file_location("hostile_make", Path(__file__).parent / "hostile" / "make.py")
corpus = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(corpus)


def test_our_header_reader_agrees_with_openexr(tmp_path):
    rng = np.random.default_rng(3)
    for i in range(6):
        w, h = int(rng.integers(5, 60)), int(rng.integers(5, 60))
        parts = []
        for n in range(int(rng.integers(1, 4))):
            x0, y0 = int(rng.integers(0, w - 2)), int(rng.integers(0, h - 2))
            x1, y1 = int(rng.integers(x0, w)), int(rng.integers(y0, h))
            chans = {f"c{n}.{k}": np.zeros((y1 - y0 + 1, x1 - x0 + 1), np.float32 if k == "u" else np.uint32)
                     for k in ("u", "m")}
            parts.append((f"p{n}", chans, (x0, y0, x1, y1)))
        path = tmp_path / f"{i}.exr"
        if len(parts) == 1:
            write_channels(path, parts[0][1], data_window=parts[0][2], display_size=(w, h))
        else:
            write_parts(path, parts, display_size=(w, h))
        ours = read_header(path, max_parts=8)
        theirs = OpenEXR.File(str(path), header_only=True).parts
        assert len(ours) == len(theirs)
        for mine, part in zip(ours, theirs):
            (dx0, dy0), (dx1, dy1) = part.header["dataWindow"]
            assert mine.data_window == (dx0, dy0, dx1, dy1)
            assert mine.display_size == (w, h)
            assert set(mine.channels) == set(part.header["channels"] if isinstance(part.header["channels"], dict)
                                              else [c.name for c in part.header["channels"]])
            assert {mine.channels[n] for n in mine.channels} == {"float", "uint"}


def test_skipped_channels_read_as_decoded_ones(tmp_path):
    """A single-part file with channels not read: Z is the same whether the others are decoded
    and dropped (a few) or skipped channel by channel (many, over 16 MB), crop offset included."""
    z = np.random.default_rng(0).random((40, 50), dtype=np.float32)
    zeros = np.zeros_like(z)
    few, many = tmp_path / "few.exr", tmp_path / "many.exr"
    write_channels(few, {"Z": z, "a": zeros}, data_window=(7, 3, 56, 42), display_size=(64, 48))
    write_channels(many, {"Z": z, **{f"x{i:04d}": zeros for i in range(2200)}}, data_window=(7, 3, 56, 42),
                   display_size=(64, 48))
    for path in (few, many):
        chans, offset, size = read_channels(path, names=["Z"], expect=Expect(size=(64, 48), types={"Z": "float"}))
        assert set(chans) == {"Z"} and offset == (7, 3) and size == (64, 48)
        np.testing.assert_array_equal(chans["Z"], z)
    with pytest.raises(InputError, match="display window 64x48 differs from the expected 60x48"):
        read_channels(many, names=["Z"], expect=Expect(size=(60, 48)))
    with pytest.raises(InputError, match="channel 'Z' is float, expected uint"):
        read_channels(few, names=["Z"], expect=Expect(types={"Z": "uint"}))
    with pytest.raises(InputError, match=r"missing channel\(s\) \['Q'\]"):
        read_channels(many, names=["Q"])


def test_many_unread_channels_in_a_multipart_file_are_refused(tmp_path):
    zeros = np.zeros((40, 50), np.float32)
    path = tmp_path / "parts.exr"
    write_parts(path, [("a", {"Z": zeros}, None), ("b", {f"x{i:04d}": zeros for i in range(2200)}, None)],
                display_size=(50, 40))
    with pytest.raises(InputError, match="beyond the ones read in a multi-part EXR"):
        read_parts(path, expect=Expect(read=frozenset({"Z"}), max_parts=2))
    with pytest.raises(InputError, match="expected a single-part EXR, got a multi-part one"):
        read_parts(path, expect=Expect(max_parts=1))
    with pytest.raises(InputError, match="expected a single-part EXR"):
        read_channels(path, names=["Z"])
    assert set(read_parts(path, expect=Expect(max_parts=2))[0]) == {"Z", *(f"x{i:04d}" for i in range(2200))}


@pytest.mark.parametrize("edit, message", [
    (lambda b: b.replace(b"Z\0" + struct.pack("<iB3xii", 2, 0, 1, 1), b"Z\0" + struct.pack("<iB3xii", 2, 0, 2, 2)),
     "subsampled"),
    (lambda b: b[:4] + struct.pack("<i", 2 | 0x800) + b[8:], "a deep EXR"),
    (lambda b: b"\x76\x2f\x31\x01" + struct.pack("<i", 3) + b[8:], "version 3"),
    (lambda b: b[:20], "header ends early"),
    (lambda b: b"PK\3\4" + b[4:], "no EXR magic number"),
    (lambda b: b.replace(b"Y\0\x02\0\0\0", b"Z\0\x02\0\0\0", 1), "channel 'Z' is listed twice"),
])
def test_what_the_header_alone_refuses(tmp_path, edit, message):
    """A valid file, and one thing wrong with it, found before a pixel is decoded."""
    data = corpus.exr_bytes(8, 8, {"Y": "float", "Z": "float"})
    assert read_channels("ok.exr", names=["Z"], stream=io.BytesIO(data))[0]["Z"].shape == (8, 8)
    with pytest.raises(InputError, match=message):
        read_channels("bad.exr", names=["Z"], stream=io.BytesIO(edit(data)))


def test_the_pixel_ceiling_and_how_to_raise_it(tmp_path, monkeypatch):
    assert pixel_limit() == PIXEL_LIMIT == 8192 * 8192
    check_pixels(8192, 8192, "x")
    with pytest.raises(InputError, match=PIXEL_LIMIT_ENV):
        check_pixels(8193, 8192, "x")
    png = tmp_path / "a.png"
    write_png(png, np.zeros((30, 40, 3), np.uint8))
    monkeypatch.setenv(PIXEL_LIMIT_ENV, "1000")
    with pytest.raises(InputError, match="PNG of 40x30 pixels is above the ceiling of 1000 pixels"):
        read_png(png)
    with pytest.raises(InputError, match="above the ceiling"):
        read_channels("x.exr", stream=io.BytesIO(corpus.exr_bytes(40, 30, {"Z": "float"})))
    monkeypatch.setenv(PIXEL_LIMIT_ENV, "1200")
    assert read_png(png).shape == (30, 40, 3)
    monkeypatch.setenv(PIXEL_LIMIT_ENV, "many")
    with pytest.raises(InputError, match="must be a number of pixels"):
        pixel_limit()


def test_png_header_against_the_expected_shape(tmp_path):
    png = tmp_path / "a.png"
    write_png(png, np.zeros((30, 40), np.uint16))
    assert read_png(png, flags="unchanged", shape=(30, 40)).dtype == np.uint16
    with pytest.raises(InputError, match=r"expected shape \(30, 41\) \(height, width\), the PNG header says \(30, 40\)"):
        read_png(png, shape=(30, 41))
    padded = tmp_path / "padded.png"
    padded.write_bytes(png.read_bytes() + bytes(20 << 20))       # far more bytes than its pixels
    with pytest.raises(InputError, match="more than its uncompressed pixels"):
        read_png(padded)
    with pytest.raises(InputError, match="no PNG signature"):
        read_png(b"GIF89a" + bytes(40), "x.png")


def _tar(tmp_path, name, members) -> Path:
    path = tmp_path / name
    with tarfile.open(path, "w", format=tarfile.PAX_FORMAT) as tf:
        for member, data in members:
            info = tarfile.TarInfo(member)
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    return path


def test_tar_members_checked_from_their_headers(tmp_path, monkeypatch):
    good = _tar(tmp_path, "good.tar", [("s/c/000000.meta.json", b"{}" * 1000)])
    assert [k for k, _ in iter_tar_entries(good)] == ["s/c/000000"]
    cut = tmp_path / "cut.tar"                       # a member cut short: declared past the end
    cut.write_bytes(good.read_bytes()[:1536])
    with pytest.raises(InputError, match="past the end of the file"):
        list(iter_tar_members(cut))
    with pytest.raises(InputError, match="past the end of the file"):
        list(iter_tar_entries(cut))
    monkeypatch.setenv(TEXT_LIMIT_ENV, "0.001")       # 1000 bytes: a meta.json of 2000 is too large
    with pytest.raises(InputError, match="more than a meta.json member may hold"):
        list(iter_tar_entries(good))
    key = "s/c/000000"
    hostile = {"a symbolic link, not a regular file": corpus._tar([(corpus._link(f"{key}.flow.exr", tarfile.SYMTYPE, "/x"), None)]),
               "a hard link": corpus._tar([(corpus._link(f"{key}.flow.exr", tarfile.LNKTYPE, "../x"), None)]),
               "a fifo": corpus._tar([(corpus._link(f"{key}.flow.exr", tarfile.FIFOTYPE, ""), None)]),
               "not a plain relative name": corpus._tar([corpus._file(f"../{key}.meta.json", b"{}")]),
               "a sparse file": corpus.sparse_tar(key, 8 << 30)}
    for message, data in hostile.items():
        path = tmp_path / "hostile.tar"
        path.write_bytes(data)
        with pytest.raises(InputError, match=message):
            list(iter_tar_entries(path))
        with pytest.raises(InputError, match=message):
            list(iter_tar_members(path))


def test_with_no_size_to_compare_the_decode_is_bounded():
    """A sample whose meta.json has no image_size: its flow EXR may decode at most 16 bytes per
    pixel of the ceiling (a 6000 x 6000 file of nine channels is refused, a small one read)."""
    from asdflow_gt.sample import SAMPLE_EXR
    nine = {c: "float" if c.endswith((".u", ".v")) else "uint" for c in
            ("full.u", "full.v", "full.valid", "full.noc", "full.instance", "M0.u", "M0.v", "M0.mask", "M0.valid")}
    bomb = corpus.exr_bytes(6000, 6000, nine)
    assert len(bomb) < 3 << 20
    with pytest.raises(InputError, match=r"would decode 1235 MB, more than 16 bytes per pixel"):
        read_parts("flow.exr", stream=io.BytesIO(bomb), expect=SAMPLE_EXR)
    assert read_parts("flow.exr", stream=io.BytesIO(corpus.exr_bytes(60, 40, nine)), expect=SAMPLE_EXR)[1] == (60, 40)


def test_a_channel_list_longer_than_the_ceiling(monkeypatch):
    from asdflow_gt.io import headers
    monkeypatch.setattr(headers, "MAX_CHANNELS", 100)
    data = corpus.exr_bytes(4, 4, {f"c{i:03d}": "float" for i in range(101)})
    with pytest.raises(InputError, match="more than 100 channels in one part"):
        read_header("many.exr", stream=io.BytesIO(data))
    assert len(read_header("ok.exr", stream=io.BytesIO(corpus.exr_bytes(4, 4, {"Z": "float"})))[0].channels) == 1


def test_an_exif_orientation_does_not_turn_the_pixels():
    """The header's size is the decoded size: an eXIf chunk saying "rotate" is not applied."""
    png = corpus._with_exif(corpus.png_bytes(96, 72, color_type=2))
    assert read_png(png, "x.png", shape=(72, 96)).shape == (72, 96, 3)
    assert read_png(png, "x.png", flags="unchanged").shape == (72, 96, 3)


def test_a_number_of_too_many_digits_is_bad_input(tmp_path):
    from asdflow_gt.io.jsonio import parse_json
    with pytest.raises(InputError, match=r"not valid JSON \(a number of more than \d+ digits\)"):
        parse_json(b'{"seed": ' + b"9" * 5000 + b"}", "m.json")


def test_sample_depth_channels_must_be_float():
    """The depth channels of a sample EXR are float32 like the flow: read as such, refused as uint
    or half from the header alone."""
    from asdflow_gt.sample import SAMPLE_EXR
    base = {"full.u": "float", "full.v": "float", "full.valid": "uint", "full.noc": "uint", "full.instance": "uint",
            "M0.u": "float", "M0.v": "float", "M0.mask": "uint", "M0.valid": "uint"}
    depth = {f"{layer}.{f}": "float" for layer in ("full", "M0") for f in ("depth", "depth1")}
    ch = read_parts("flow.exr", stream=io.BytesIO(corpus.exr_bytes(8, 6, {**base, **depth})), expect=SAMPLE_EXR)[0]
    assert ch["M0.depth1"].dtype == np.float32 and ch["full.depth"].shape == (6, 8)
    for kind in ("uint", "half"):
        bad = corpus.exr_bytes(8, 6, {**base, **depth, "M0.depth1": kind})
        with pytest.raises(InputError, match=f"channel 'M0.depth1' is {kind}, expected float"):
            read_parts("flow.exr", stream=io.BytesIO(bad), expect=SAMPLE_EXR)
    with pytest.raises(InputError, match="not part of this file's format"):
        read_parts("flow.exr", stream=io.BytesIO(corpus.exr_bytes(8, 6, {**base, "M0.depth2": "float"})),
                   expect=SAMPLE_EXR)
