"""Shards + manifest: pack, determinism, size limit, readers over every layout, writer API, CLI."""
from __future__ import annotations

import hashlib
import json
import tarfile

import numpy as np
import pytest

from asdflow_gt.cli import main
from asdflow_gt.dataset import DataSet, ShardWriter, iter_records, iter_samples, pack, write_shards
from asdflow_gt.dataset.manifest import MANIFEST
from asdflow_gt.dataset.shards import parse_size
from asdflow_gt.dataset.tarfiles import split_member
from asdflow_gt.sample import EXTENSIONS
from asdflow_gt.dataset.verify import verify
from asdflow_gt.errors import InputError
from asdflow_gt.io import MARKER

from dataset_helpers import add_rgb, make_samples


@pytest.fixture(scope="module")
def samples_dir(tmp_path_factory):
    return add_rgb(make_samples(tmp_path_factory.mktemp("ds") / "samples"))


def same_sample(a, b) -> bool:
    return (a.key == b.key and a.direction == b.direction and a.meta == b.meta
            and sorted(a.channels) == sorted(b.channels)
            and all(np.array_equal(a.channels[k], b.channels[k]) for k in a.channels)
            and all((x is None and y is None) or np.array_equal(x, y)
                    for x, y in ((a.rgb, b.rgb), (a.rgb1, b.rgb1))))


def test_parse_size():
    assert parse_size("1GB") == 10 ** 9
    assert parse_size("64KiB") == 65536
    assert parse_size("1.5MB") == 1_500_000
    assert parse_size("4096") == 4096
    for bad in ("", "1XB", "-3", "0"):
        with pytest.raises(ValueError):
            parse_size(bad)


def test_split_member_matches_webdataset_convention():
    assert split_member("seq.a/front/000001.backward.flow.exr") == ("seq.a/front/000001", "backward.flow.exr")
    assert split_member("s/c/000000.meta.json") == ("s/c/000000", "meta.json")


def test_pack_verify_and_round_trip(samples_dir, tmp_path):
    m = pack(samples_dir, tmp_path / "data", shard_size="1GB")
    assert m["format"] == "asdflow-shards/1"
    assert m["counts"] == {"shards": 1, "keys": 6, "forward": 4, "backward": 4, "bytes": m["shards"][0]["bytes"]}
    assert m["seed"] == 0 and m["generators"][0]["name"] == "asdflow-gt"
    shard = tmp_path / "data" / m["shards"][0]["name"]
    assert hashlib.sha256(shard.read_bytes()).hexdigest() == m["shards"][0]["sha256"]
    assert shard.stat().st_size == m["shards"][0]["bytes"]
    report = verify(tmp_path / "data")
    assert report.ok, [p.line() for p in report.problems]
    assert (report.shards, report.keys, report.samples) == (1, 6, 8)
    # every member's bytes are the sample directory's file bytes
    with tarfile.open(shard) as tf:
        for info in tf:
            assert (info.mtime, info.uid, info.gid, info.uname, info.gname, info.mode) == (0, 0, 0, "", "", 0o444)
            assert tf.extractfile(info).read() == (samples_dir / info.name).read_bytes()
    for direction in ("forward", "backward"):
        a = list(iter_samples(samples_dir, direction))
        b = list(iter_samples(tmp_path / "data", direction))
        assert len(a) == len(b) == 4
        assert all(same_sample(x, y) for x, y in zip(a, b))
    assert [s.key for s in iter_samples(shard, "both")][:3] == [
        "analytic_0000/back/000000", "analytic_0000/back/000001", "analytic_0000/back/000001"]


def test_pack_twice_identical_bytes(samples_dir, tmp_path):
    m1 = pack(samples_dir, tmp_path / "a", shard_size="150KB")
    m2 = pack(samples_dir, tmp_path / "b", shard_size="150KB")
    assert m1 == m2 and len(m1["shards"]) > 1
    for name in [MANIFEST] + [s["name"] for s in m1["shards"]]:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    # re-sharding a data set gives the same shards as packing the directory
    m3 = pack(tmp_path / "a", tmp_path / "c", shard_size="150KB")
    assert [s["sha256"] for s in m3["shards"]] == [s["sha256"] for s in m1["shards"]]


def test_shard_size_limit(samples_dir, tmp_path):
    size = 120_000
    m = pack(samples_dir, tmp_path / "d", shard_size=size)
    keys = [k for s in m["shards"] for k in s["keys"]]
    assert keys == sorted(keys) and len(keys) == 6
    for s in m["shards"]:
        assert s["bytes"] <= size or s["count"] == 1
    # forward and backward members of one key always share a shard
    for s in m["shards"]:
        with tarfile.open(tmp_path / "d" / s["name"]) as tf:
            names = tf.getnames()
        assert sorted({split_member(n)[0] for n in names}) == sorted(s["keys"])
        for key in s["keys"]:
            exts = [split_member(n)[1] for n in names if split_member(n)[0] == key]
            assert exts == [e for e in EXTENSIONS if e in exts]


def test_writer_api_in_memory(samples_dir, tmp_path):
    samples = list(iter_samples(samples_dir, "both"))
    samples.sort(key=lambda s: s.key)
    cfg = {"split": "mini", "n": 2}
    m1 = write_shards(samples, tmp_path / "w1", shard_size="100KB", config=cfg, seed=7)
    m2 = write_shards(samples, tmp_path / "w2", shard_size="100KB", config=cfg, seed=7)
    assert m1 == m2 and m1["config"] == cfg and m1["seed"] == 7
    assert (tmp_path / "w1" / MANIFEST).read_bytes() == (tmp_path / "w2" / MANIFEST).read_bytes()
    assert verify(tmp_path / "w1").ok
    back = list(iter_samples(tmp_path / "w1", "both"))
    assert len(back) == len(samples) and all(same_sample(a, b) for a, b in zip(samples, back))


def test_writer_rejects_bad_order_and_cleans_up(samples_dir, tmp_path):
    samples = sorted(iter_samples(samples_dir), key=lambda s: s.key)
    with pytest.raises(ValueError, match="increasing order"):
        with ShardWriter(tmp_path / "x") as w:
            w.add_sample(samples[1])
            w.add_sample(samples[0])
    assert not (tmp_path / "x" / MANIFEST).exists()
    assert [p.name for p in (tmp_path / "x").iterdir()] == []      # no temporary or partial shard
    with pytest.raises(ValueError, match="unknown member"):
        ShardWriter(tmp_path / "y").add("s/c/0", {"flow.png": b""})
    (tmp_path / "z").mkdir()
    (tmp_path / "z" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty"):
        ShardWriter(tmp_path / "z")


def test_stale_shards_removed_on_rewrite(samples_dir, tmp_path):
    pack(samples_dir, tmp_path / "d", shard_size=1)            # one key per shard: 6 shards
    m = pack(samples_dir, tmp_path / "d", shard_size="1GB")    # rewrite in place: 1 shard
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == [MARKER, MANIFEST, "shard-000000.tar"]
    assert m["counts"]["shards"] == 1 and verify(tmp_path / "d").ok


def test_dataset_random_access_and_records(samples_dir, tmp_path):
    pack(samples_dir, tmp_path / "d", shard_size="100KB")
    for data in (tmp_path / "d", samples_dir):
        ds = DataSet(data)
        assert len(ds) == 6
        fwd_bwd = ds.get("analytic_0000/front/000001")
        assert [s.direction for s in fwd_bwd] == ["forward", "backward"]
        with pytest.raises(InputError, match="no key"):
            ds.get("analytic_0000/front/000009")
    recs = list(iter_records(tmp_path / "d"))
    assert len(recs) == 4
    r = next(x for x in recs if x["key"] == "analytic_0000/front/000000")
    assert sorted(r["layers"]) == r["meta"]["levels"]
    assert r["full"]["flow"].shape == (72, 96, 2) and r["full"]["flow"].dtype == np.float32
    assert r["layers"][1]["visible"].dtype == bool and r["rgb"].shape == (72, 96, 3)
    assert not r["full"]["flow"][~r["full"]["valid"]].any()


def test_reader_errors(tmp_path):
    with pytest.raises(InputError, match="missing"):
        list(iter_samples(tmp_path / "nothing"))
    bad = tmp_path / "bad.tar"
    bad.write_bytes(b"not a tar at all" * 100)
    with pytest.raises(InputError, match="bad.tar"):
        list(iter_samples(bad))


def test_a_shard_cut_at_a_member_boundary_is_refused_by_every_reader(samples_dir, tmp_path, capsys):
    """A copy cut short just before a member's header is still a valid tar with fewer samples:
    the readers compare each shard's size (and keys) with its manifest entry instead of losing
    those samples without a word."""
    import shutil
    from asdflow_gt.dataset import FlowPairs
    data = tmp_path / "data"
    pack(samples_dir, data, shard_size="150KB")
    shard = data / json.loads((data / MANIFEST).read_text())["shards"][0]["name"]
    with tarfile.open(shard) as tf:
        last = tf.getmembers()[-1]
    shard.write_bytes(shard.read_bytes()[:last.offset])          # the last member's header and on
    with tarfile.open(shard) as tf:                               # still a readable tar
        assert len(tf.getmembers()) > 1
    for read in (lambda: list(iter_samples(data, "both")), lambda: DataSet(data),
                 lambda: FlowPairs(data, "backward"), lambda: list(iter_samples(shard, "both"))):
        with pytest.raises(InputError, match=r"the manifest says .*; verify the data set \(asdflow_gt.verify") as exc:
            read()
        assert "asdflow-gt" not in str(exc.value)          # the library's words; the command line names its command
    capsys.readouterr()
    assert main(["export", str(data), "--format", "flo", "--out", str(tmp_path / "flo")]) == 2
    err = capsys.readouterr().err
    assert "truncated or replaced?); run asdflow-gt verify on it" in err and not (tmp_path / "flo").exists()
    # same size, other keys (a shard replaced by another one): caught once it is read
    shard2 = data / json.loads((data / MANIFEST).read_text())["shards"][-1]["name"]
    manifest = json.loads((data / MANIFEST).read_text())
    assert shard2 != shard
    shutil.copy(shard2, shard)
    manifest["shards"][0]["bytes"] = shard.stat().st_size
    (data / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(InputError, match="the manifest lists"):
        list(iter_samples(data, "both"))


def test_flow_pairs_refuses_half_a_sample(samples_dir, tmp_path):
    """A key with meta.json but no flow.exr is an error in FlowPairs as in iter_samples (it was
    left out without a word)."""
    import shutil
    from asdflow_gt.dataset import FlowPairs
    from asdflow_gt.sample import find_samples
    copy = tmp_path / "samples"
    shutil.copytree(samples_dir, copy)
    victim = find_samples(copy, "forward")[0]
    victim.unlink()
    with pytest.raises(InputError, match="member is missing") as e:
        FlowPairs(copy)
    assert str(victim) in str(e.value)


def test_cli_pack_verify(samples_dir, tmp_path, capsys):
    assert main(["pack", str(samples_dir), "--out", str(tmp_path / "d"), "--shard-size", "100KB"]) == 0
    out = capsys.readouterr().out
    assert "6 keys (4 forward, 4 backward samples)" in out
    assert main(["verify", str(tmp_path / "d")]) == 0
    assert "OK" in capsys.readouterr().out
    assert main(["verify", str(tmp_path / "d"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    assert main(["pack", str(tmp_path / "missing"), "--out", str(tmp_path / "e")]) == 2
    assert main(["pack", str(samples_dir), "--out", str(tmp_path / "f"), "--shard-size", "lots"]) == 2
