"""The two EXR layouts of a sample (single-part and boxed) and both compressions: exact round
trips, an independent reader, verify's boxed invariants, and data written the old way."""
from __future__ import annotations

import io
import json

import numpy as np
import OpenEXR
import pytest

from asdflow_gt.analytic import AnalyticCapture, default_capture, random_street
from asdflow_gt.cli import main
from asdflow_gt.dataset.verify import verify
from asdflow_gt.flow import compute_sample
from asdflow_gt.io.exr import read_parts, write_parts
from asdflow_gt.pipeline import run_capture
from asdflow_gt.sample import (DEFAULT_COMPRESSION, DEFAULT_LAYOUT, decode_entry, encode_sample, exr_parts,
                               Sample, find_samples, level_box, read_sample, sample_paths)


def samples():
    caps = [default_capture(96, 72, 3), AnalyticCapture(random_street(5, 120, 90, 3, n_objects=12))]
    for cap in caps:
        yield compute_sample(cap, "000000", "000001", "front")
        yield compute_sample(cap, "000002", "000001", "back", direction="backward")


def independent_read(data: bytes) -> dict:
    """Every part of an EXR placed at its data window in the whole image, straight from OpenEXR."""
    f = OpenEXR.File(io.BytesIO(data), separate_channels=True)
    out = {}
    for part in f.parts:
        (x0, y0), (x1, y1) = part.header["dataWindow"]
        (_, _), (wx, wy) = part.header["displayWindow"]
        for name, ch in part.channels.items():
            full = np.zeros((wy + 1, wx + 1), ch.pixels.dtype)
            full[y0:y1 + 1, x0:x1 + 1] = ch.pixels
            out[name] = full
    return out


@pytest.mark.parametrize("layout", ["boxed", "single"])
@pytest.mark.parametrize("compression", ["zip", "zstd"])
def test_round_trip_is_exact_and_an_independent_reader_agrees(layout, compression):
    for s in samples():
        m = encode_sample(s, compression, layout)
        flow_ext = [e for e in m if e.endswith("flow.exr")][0]
        back = decode_entry(s.key, m)[0]
        other = independent_read(m[flow_ext])
        assert sorted(back.channels) == sorted(s.channels) == sorted(other)
        for k, a in s.channels.items():
            assert back.channels[k].dtype == a.dtype and np.array_equal(back.channels[k], a), k
            assert np.array_equal(other[k], a), k
        assert {p.compression for p in back.stored} == {compression}
        if layout == "single":
            assert len(back.stored) == 1 and back.stored[0].name is None
        elif len(s.levels) == 1:                 # no object level: one part over the whole image
            assert [p.name for p in back.stored] == [None]
        else:
            assert [p.name for p in back.stored] == ["full"] + [f"M{n}" for n in s.levels[1:]]
            for p, n in zip(back.stored[1:], s.levels[1:]):
                x0, y0, x1, y1 = level_box(s, n)
                assert p.window == (x0, y0, x1 - 1, y1 - 1)
                outside = np.ones(s.shape, bool)
                outside[y0:y1, x0:x1] = False
                assert all(not back.channels[c][outside].any() for c in p.channels)


def test_boxed_zstd_is_the_default_and_smaller_than_the_old_default():
    """On the flow, mask and id channels. (The analytic street's depth is smooth in every bit, which
    ZIP's predictor compresses as well as ZSTD; a rendered town's depth is not: there the default
    file, depth included, is about a quarter of the old default's, see the benchmark.)"""
    assert (DEFAULT_LAYOUT, DEFAULT_COMPRESSION) == ("boxed", "zstd")
    s = compute_sample(AnalyticCapture(random_street(5, 480, 270, 3, n_objects=12)), "000000", "000001", "front")
    s = Sample(sequence=s.sequence, camera=s.camera, frame=s.frame, meta=s.meta,
               channels={k: a for k, a in s.channels.items() if not k.endswith((".depth", ".depth1"))})
    assert len(encode_sample(s)["flow.exr"]) < 0.85 * len(encode_sample(s, "zip", "single")["flow.exr"])


def _rewrite(path, parts_of):
    """Rewrite a boxed sample's EXR with the parts ``parts_of(parts)`` returns."""
    s = read_sample(path)
    H, W = s.shape
    buf = io.BytesIO()
    write_parts(buf, parts_of(exr_parts(s, "boxed")), "zstd", display_size=(W, H))
    path.write_bytes(buf.getvalue())


def _grow_box(parts):
    name, ch, (x0, y0, x1, y1) = parts[1]
    H, W = parts[0][1]["full.u"].shape
    x1 = min(x1 + 1, W - 1) if x1 + 1 < W else x1
    x0 = x0 - 1 if x1 == W - 1 else x0
    grown = {c: np.zeros((y1 - y0 + 1, x1 - x0 + 1), a.dtype) for c, a in ch.items()}
    for c, a in ch.items():
        off = 1 if x0 < parts[1][2][0] else 0
        grown[c][:, off:off + a.shape[1]] = a
    return [parts[0], (name, grown, (x0, y0, x1, y1))] + parts[2:]


def _rename(parts):
    name, ch, win = parts[1]
    return [parts[0], ("level1", ch, win)] + parts[2:]


def _level_in_first(parts):
    first = dict(parts[0][1])
    name, ch, win = parts[-1]
    H, W = first["full.u"].shape
    x0, y0, x1, y1 = win
    for c, a in ch.items():
        full = np.zeros((H, W), a.dtype)
        full[y0:y1 + 1, x0:x1 + 1] = a
        first[c] = full
    return [("full", first, None)] + parts[1:-1]


def _twice(parts):
    name, ch, win = parts[1]
    dup = dict(ch)
    c = next(iter(parts[0][1]))
    return [parts[0], (name, dict(dup), win), ("extra", {c: parts[0][1][c]}, None)] + parts[2:]


@pytest.mark.parametrize("damage,needle", [(_grow_box, "not the union of its objects' bboxes"),
                                           (_rename, "level parts"),
                                           (_level_in_first, "first part"),
                                           (_twice, "stored in two parts")])
def test_verify_checks_the_boxed_invariants(tmp_path, damage, needle):
    run_capture(default_capture(96, 72, 3), tmp_path / "s", cameras=["front"], frames="0:2")
    assert verify(tmp_path / "s").ok
    path = sample_paths(tmp_path / "s", "analytic_0000", "front", "000000")["flow"]
    _rewrite(path, damage)
    r = verify(tmp_path / "s")
    assert not r.ok and any(needle in p.message for p in r.problems), [p.message for p in r.problems]


def test_data_written_the_old_way_reads_and_verifies(tmp_path, capsys):
    """Single-part ZIP (every sample written before the boxed layout) beside boxed ZSTD, in one
    sample directory, then packed: both read, verify and give the same arrays."""
    cap = default_capture(96, 72, 3)
    run_capture(cap, tmp_path / "mixed", cameras=["front"], layout="single", compression="zip")
    run_capture(cap, tmp_path / "mixed", cameras=["back"])
    layouts = {read_sample(p).camera: len(read_sample(p).stored) for p in find_samples(tmp_path / "mixed")}
    assert layouts["front"] == 1 and layouts["back"] > 1
    assert main(["verify", str(tmp_path / "mixed")]) == 0
    assert main(["pack", str(tmp_path / "mixed"), "--out", str(tmp_path / "data")]) == 0
    assert main(["verify", str(tmp_path / "data")]) == 0
    for p in find_samples(tmp_path / "mixed"):
        s = read_sample(p)
        ref = compute_sample(cap, s.frame, s.meta["frame_target"], s.camera)
        assert all(np.array_equal(s.channels[k], ref.channels[k]) for k in ref.channels)


def test_cli_layout_and_compression(tmp_path, capture_dir):
    assert main(["from-capture", str(capture_dir), "--out", str(tmp_path / "d")]) == 0
    assert main(["from-capture", str(capture_dir), "--out", str(tmp_path / "o"), "--layout", "single",
                 "--compression", "zip"]) == 0
    d = read_parts(sample_paths(tmp_path / "d", "analytic_0000", "front", "000000")["flow"])[2]
    o = read_parts(sample_paths(tmp_path / "o", "analytic_0000", "front", "000000")["flow"])[2]
    assert d[0].name == "full" and {p.compression for p in d} == {"zstd"}
    assert len(o) == 1 and o[0].compression == "zip"
    meta = json.loads(sample_paths(tmp_path / "d", "analytic_0000", "front", "000000")["meta"].read_text())
    assert [p.name for p in d[1:]] == [f"M{n}" for n in meta["levels"][1:]]


def test_a_sample_of_before_the_greedy_rule_still_verifies(tmp_path):
    """Samples written before the boxed layout and the greedy cycle rule: single-part ZIP, meta.json with the
    ``implied_edges`` key of the old cycle rule. They read and verify."""
    import dataclasses

    from asdflow_gt.sample import write_sample
    s = compute_sample(AnalyticCapture(random_street(5, 120, 90, 3, n_objects=12)), "000000", "000001", "front")
    old = dataclasses.replace(s, meta=dict(s.meta, implied_edges=[]))
    write_sample(old, tmp_path / "old", compression="zip", layout="single")
    r = verify(tmp_path / "old")
    assert r.ok and r.samples == 1, [p.message for p in r.problems]
    back = read_sample(sample_paths(tmp_path / "old", s.sequence, s.camera, s.frame)["flow"])
    assert back.meta["implied_edges"] == [] and len(back.stored) == 1
