"""verify: flipped bytes anywhere in a shard, broken data sets, every sample-spec invariant."""
from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from asdflow_gt.cli import main
from asdflow_gt.dataset import iter_samples, pack
from asdflow_gt.dataset.layout import directory_entry, directory_keys
from asdflow_gt.dataset.manifest import MANIFEST
from asdflow_gt.dataset.shards import ShardWriter
from asdflow_gt.errors import InputError
from asdflow_gt.dataset.verify import check_sample, verify
from asdflow_gt.sample import read_sample, sample_paths, write_sample

from dataset_helpers import make_samples

KEY = "analytic_0000/front/000000"     # levels 0..4; objects 10, 20, 30 at level 1


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    root = tmp_path_factory.mktemp("verify")
    samples = make_samples(root / "samples")
    pack(samples, root / "data", shard_size="150KB")
    return root


def test_clean_data_passes(base):
    for data in (base / "samples", base / "data"):
        r = verify(data)
        assert r.ok, [p.line() for p in r.problems]
        assert r.samples == 8
    for s in iter_samples(base / "samples", "both"):
        assert check_sample(s, s.key) == []


@pytest.mark.parametrize("where", ["first", "150", "600", "middle", "last"])
def test_flipped_byte_is_caught(base, tmp_path, where):
    data = tmp_path / "data"
    shutil.copytree(base / "data", data)
    m = json.loads((data / MANIFEST).read_text())
    name = m["shards"][1]["name"]
    raw = bytearray((data / name).read_bytes())
    offset = {"first": 0, "150": 150, "600": 600, "middle": len(raw) // 2, "last": len(raw) - 1}[where]
    raw[offset] ^= 0x01
    (data / name).write_bytes(bytes(raw))
    r = verify(data)
    assert not r.ok
    assert any(p.where == str(data / name) and "sha256" in p.message for p in r.problems)
    assert all(p.where.startswith(str(data / name)) for p in r.problems)       # only that shard is blamed
    assert main(["verify", str(data)]) == 1


def test_broken_data_sets(base, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(base / "data", data)
    m = json.loads((data / MANIFEST).read_text())
    first, last = m["shards"][0]["name"], m["shards"][-1]["name"]
    (data / last).write_bytes((data / last).read_bytes()[:3000])           # truncated
    shutil.copy(data / first, data / "shard-000099.tar")                   # not in the manifest
    r = verify(data)
    msgs = {(p.where, p.message.split(" ")[0]) for p in r.problems}
    assert (str(data / last), "size") in msgs and (str(data / last), "sha256") in msgs
    assert any(p.where == str(data / "shard-000099.tar") and "not listed" in p.message for p in r.problems)
    (data / first).unlink()
    assert any(p.where == str(data / first) and p.message == "shard is missing" for p in verify(data).problems)
    (data / MANIFEST).write_text("{ not json")
    r = verify(data)
    assert not r.ok and r.problems[0].where == str(data / MANIFEST)


def _replace(sample, channels=None, meta=None):
    ch = dict(sample.channels)
    ch.update(channels or {})
    return dataclasses.replace(sample, channels=ch, meta=meta or sample.meta)


def _off_mask(sample, layer):
    """A pixel off the level's mask but inside its box (the boxed layout stores only the box)."""
    from asdflow_gt.sample import level_box
    x0, y0, x1, y1 = level_box(sample, int(layer[1:]))
    ys, xs = np.nonzero(sample.channels[f"{layer}.mask"][y0:y1, x0:x1] == 0)
    return ys[0] + y0, xs[0] + x0


def _first(mask):
    ys, xs = np.nonzero(mask)
    return ys[0], xs[0]


def _set(sample, name, value, at):
    a = sample.channels[name].copy()
    a[at] = value
    return {name: a}


def _merge_level2_into_1(s):
    """Put the level-2 object into M1 on top of the level-1 object it is occluded by: an overlap."""
    ch = {k: v for k, v in s.channels.items() if not k.startswith("M2.")}
    m2 = s.channels["M2.mask"] > 0
    for f in ("u", "v", "mask", "valid", "visible", "instance", "class"):
        a = s.channels[f"M1.{f}"].copy()
        a[m2] = s.channels[f"M2.{f}"][m2]
        ch[f"M1.{f}"] = a
    meta = json.loads(json.dumps(s.meta))
    meta["levels"] = [n for n in meta["levels"] if n != 2]
    for o in meta["objects"]:
        if o["level"] == 2:
            o["level"] = 1
    return dataclasses.replace(s, channels=ch, meta=meta)


CASES = {
    "valid outside mask": (lambda s: _replace(s, _set(s, "M1.valid", 1, _off_mask(s, "M1"))), "M1.valid set at 1"),
    "visible outside mask": (lambda s: _replace(s, _set(s, "M2.visible", 1, _off_mask(s, "M2"))),
                             "M2.visible set at 1"),
    "flow outside valid": (lambda s: _replace(s, _set(s, "M1.u", np.float32(0.25), _off_mask(s, "M1"))),
                           "M1: u, v nonzero at 1 pixels outside valid"),
    "noc outside valid": (lambda s: _replace(s, _set(s, "full.valid", 0, _first(s.channels["full.noc"] > 0))),
                          "full.noc set at 1"),
    "non-binary mask": (lambda s: _replace(s, {"M1.mask": s.channels["M1.mask"] * 2}), "M1.mask must be 0/1"),
    "same-level overlap": (_merge_level2_into_1, "objects of level 1 overlap"),
    "object lost from its level": (lambda s: _replace(s, {"M3.instance": np.where(
        s.channels["M3.instance"] == 12, 99, s.channels["M3.instance"]).astype(np.uint32)}),
        "M3 holds instance(s) [99]"),
    "key differs from meta": (lambda s: _replace(s, meta={**s.meta, "frame": "000005"}),
                              "meta says 'analytic_0000/front/000005'"),
    # per-object invariants (object 11 at level 2: 110 amodal, 71 visible pixels)
    "visible count differs from meta": (lambda s: _replace(s, _set(s, "M2.visible", 1, _first(
        (s.channels["M2.mask"] > 0) & (s.channels["M2.visible"] == 0)))), "M2 object 11: 72 visible pixels, meta visible_pixels 71"),
    "visible is not the modal part": (lambda s: _replace(s, {"M2.visible": _swap_visible(s, "M2")}),
                                      "M2 object 11: M2.visible disagrees with full.instance == 11 at 2 pixels"),
    "valid count differs from meta": (lambda s: _replace(s, {**_set(s, "M1.valid", 0, _first(s.channels["M1.instance"] == 10)),
                                                            **_set(s, "M1.u", 0, _first(s.channels["M1.instance"] == 10)),
                                                            **_set(s, "M1.v", 0, _first(s.channels["M1.instance"] == 10))}),
                                      "M1 object 10: 111 valid pixels, meta valid_pixels 112"),
    "class differs from meta": (lambda s: _replace(s, _set(s, "M1.class", 7, _first(s.channels["M1.instance"] == 10))),
                                "M1 object 10: M1.class holds 1..7, meta class_id 1"),
    "bbox differs from meta": (lambda s: _replace(s, meta=_edit_object(s.meta, 20, bbox=[60, 36, 83, 47])),
                               "M1 object 20: pixels span [x0, y0, x1, y1) [60, 36, 83, 46], meta bbox [60, 36, 83, 47]"),
    "occluded count differs from meta": (lambda s: _replace(s, meta=_edit_object(s.meta, 12, occluded_pixels=62)),
                                         "M3 object 12: meta occluded_pixels 62 != amodal 107 - visible 44"),
    "unknown visible instance": (lambda s: _replace(s, _set(s, "full.instance", 77, _first(s.channels["full.instance"] == 0))),
                                 "full.instance holds instance(s) [77] that meta does not list"),
    "level not from its occluders": (lambda s: _replace(s, meta={**s.meta, "occlusion_edges": [
        e for e in s.meta["occlusion_edges"] if (e["occluder"], e["occluded"]) != (11, 12)]}),
        "object 12 at level 3, but its occluders [10] put it at level 2"),
    "image size differs from meta": (lambda s: _replace(s, meta={**s.meta, "image_size": [72, 96]}),
                                     "meta image_size [72, 96] but the channels are 96x72"),
}


def _swap_visible(s, layer):
    """Move one visible pixel of the level's first object to one of its occluded pixels (counts kept)."""
    a = s.channels[f"{layer}.visible"].copy()
    mask = s.channels[f"{layer}.mask"] > 0
    on, off = _first(mask & (a > 0)), _first(mask & (a == 0))
    a[on], a[off] = 0, 1
    return a


def _edit_object(meta, instance_id, **fields):
    meta = json.loads(json.dumps(meta))
    for o in meta["objects"]:
        if o["instance_id"] == instance_id:
            o.update(fields)
    return meta


@pytest.mark.parametrize("case", sorted(CASES))
def test_invariant_violations(base, tmp_path, case):
    make, message = CASES[case]
    good = read_sample(sample_paths(base / "samples", *KEY.split("/"))["flow"])
    bad = make(good)
    assert any(message in m for m in check_sample(bad, KEY)), check_sample(bad, KEY)
    samples = tmp_path / "samples"
    shutil.copytree(base / "samples", samples)
    write_sample(bad, samples)                      # replaces the good sample of KEY
    datas = [samples, tmp_path / "data"]
    try:
        pack(samples, tmp_path / "data")
    except InputError as exc:                       # a meta that every reader refuses cannot be packed
        assert message in str(exc) and KEY in str(exc)
        datas = [samples]
    for data in datas:
        r = verify(data)
        assert not r.ok
        assert {p.where.rsplit(":", 1)[-1] for p in r.problems} == {KEY}, [p.line() for p in r.problems]
        assert any(message in p.message for p in r.problems)


def test_meta_levels_not_matching_channels(base, tmp_path):
    samples = tmp_path / "samples"
    shutil.copytree(base / "samples", samples)
    meta_path = sample_paths(samples, *KEY.split("/"))["meta"]
    meta = json.loads(meta_path.read_text())
    meta["levels"] = [0, 1, 2, 3]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(InputError, match="not part of the levels listed"):
        pack(samples, tmp_path / "data")          # pack checks every sample
    assert not (tmp_path / "data").exists()
    with ShardWriter(tmp_path / "data") as w:     # a data set written without that check
        for key in directory_keys(samples):
            w.add(key, directory_entry(samples, key))
    for data in (samples, tmp_path / "data"):
        r = verify(data)
        assert [p.where.rsplit(":", 1)[-1] for p in r.problems] == [KEY]
        assert "cannot decode" in r.problems[0].message and "M4" in r.problems[0].message


def test_nothing_to_verify_or_pack_is_an_error(tmp_path, capsys, capture_dir):
    """A folder that is not a data set is bad input (exit 2, one line on stderr); exit 1 is for a
    data set that fails verification."""
    (tmp_path / "empty").mkdir()
    assert main(["verify", str(tmp_path / "empty")]) == 2
    out = capsys.readouterr()
    assert out.out == "" and len(out.err.strip().splitlines()) == 1 and "no samples" in out.err
    assert main(["verify", str(capture_dir)]) == 2                   # a capture is not samples
    out = capsys.readouterr()
    assert "a capture (capture.json), not samples; check it with `asdflow-gt check-capture`" in out.err
    assert out.out == "" and len(out.err.strip().splitlines()) == 1
    assert main(["pack", str(tmp_path / "empty"), "--out", str(tmp_path / "data")]) == 2
    assert not (tmp_path / "data").exists()


def test_a_file_that_is_no_tar_is_bad_input_but_a_broken_tar_fails_verification(base, tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("not a data set")
    assert main(["verify", str(tmp_path / "notes.txt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "notes.txt" in err[0] and "not a shard" in err[0]
    renamed = tmp_path / "shard.data"            # a real shard under another name is still read
    shutil.copy(next((base / "data").glob("*.tar")), renamed)
    r = verify(renamed)
    assert r.keys > 0 and r.ok
    (tmp_path / "broken.tar").write_bytes(b"\x00garbage" * 10)
    assert main(["verify", str(tmp_path / "broken.tar")]) == 1
    assert "tar unreadable" in capsys.readouterr().out


def test_frames_must_be_8_bit_rgb_and_none_missing(tmp_path):
    """A camera whose frames have images needs every one (rgb.png, or the rgb1.png before it at a
    sequence end), and each an 8-bit RGB PNG: readers would convert others silently."""
    import cv2
    from dataset_helpers import add_rgb
    data = add_rgb(make_samples(tmp_path / "s"))
    pack(data, tmp_path / "shards")
    assert verify(data).ok and verify(tmp_path / "shards").ok
    cam = data / "analytic_0000" / "front"
    frames = sorted(p.name.split(".")[0] for p in cam.glob("*.rgb.png"))
    assert len(frames) >= 2 and list(cam.glob("*.rgb1.png"))       # the last frame's image is an rgb1.png
    grey = cam / f"{frames[0]}.rgb.png"
    cv2.imwrite(str(grey), cv2.imread(str(grey), cv2.IMREAD_GRAYSCALE).astype(np.uint16) * 257)
    (cam / f"{frames[1]}.rgb.png").unlink()
    for d in (data, tmp_path / "shards2"):
        if d != data:
            pack(data, d)
        r = verify(d)
        msgs = [p.line() for p in r.problems]
        assert len(msgs) == 2, msgs
        assert any(f"{frames[0]}" in m and "rgb.png is 16-bit grey, the format's frames are 8-bit RGB" in m for m in msgs)
        assert any(f"analytic_0000/front: frames ['{frames[1]}'] have no image" in m for m in msgs)
