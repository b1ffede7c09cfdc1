"""Split data sets (shards in ``sequences/{name}/``, as ``build-split`` writes them): verify catches
corruption of nested shards, unlisted shards, disagreeing sequence manifests and duplicated keys;
export and show read them like any other data set."""
from __future__ import annotations

import json
import shutil

import cv2
import pytest

from asdflow_gt.cli import main
from asdflow_gt.dataset import DataSet, iter_samples
from asdflow_gt.dataset.export import export
from asdflow_gt.dataset.reader import count_samples
from asdflow_gt.dataset.manifest import MANIFEST
from asdflow_gt.dataset.verify import verify
from asdflow_gt.errors import InputError
from asdflow_gt.splits import SplitConfig, build_split

CONFIG = {"name": "tiny", "seed": 3, "sequences": 2, "frames": 3, "cameras": ["front"], "resolution": (64, 48),
          "source": "analytic", "shard_size": "40KB", "scene": {"n_objects": 5}}


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    out = tmp_path_factory.mktemp("split") / "data"
    build_split(SplitConfig(**CONFIG), out)
    m = json.loads((out / MANIFEST).read_text())
    assert all(s["name"].startswith("sequences/") for s in m["shards"]) and len(m["shards"]) >= 4
    return out


def _copy(split, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(split, data)
    return data, json.loads((data / MANIFEST).read_text())


def test_split_is_read_by_every_reader(split):
    r = verify(split)
    assert r.ok, [p.line() for p in r.problems]
    assert (r.shards, r.keys, r.samples) == (len(json.loads((split / MANIFEST).read_text())["shards"]), 4, 4)
    keys = [s.key for s in iter_samples(split)]
    assert keys == ["tiny_0000/front/000000", "tiny_0000/front/000001", "tiny_0001/front/000000",
                    "tiny_0001/front/000001"]
    assert count_samples(split) == 4 and DataSet(split).keys == keys
    assert DataSet(split).get(keys[3])[0].key == keys[3]


@pytest.mark.parametrize("where", ["first", "middle", "last"])
def test_flipped_byte_in_a_nested_shard(split, tmp_path, where):
    data, m = _copy(split, tmp_path)
    name = m["shards"][-1]["name"]                       # a shard of the second sequence
    shard = data / name
    raw = bytearray(shard.read_bytes())
    raw[{"first": 0, "middle": len(raw) // 2, "last": len(raw) - 1}[where]] ^= 0x01
    shard.write_bytes(bytes(raw))
    r = verify(data)
    assert any(p.where == str(shard) and "sha256" in p.message for p in r.problems)
    assert all(p.where.startswith(str(shard)) for p in r.problems), [p.line() for p in r.problems]
    assert main(["verify", str(data)]) == 1
    # the shard alone is checked against the manifest that lists it (a flipped padding byte decodes fine)
    alone = verify(shard)
    assert any("sha256" in p.message for p in alone.problems), [p.line() for p in alone.problems]
    assert main(["verify", str(data / name.rsplit("/", 1)[0])]) == 1      # the sequence's own data set


def test_unlisted_nested_shards(split, tmp_path):
    data, m = _copy(split, tmp_path)
    first = data / m["shards"][0]["name"]
    (data / "sequences" / "stray").mkdir()
    shutil.copy(first, data / "sequences" / "stray" / "shard-000000.tar")
    shutil.copy(first, first.with_name("shard-000099.tar"))
    r = verify(data)
    unlisted = sorted(p.where for p in r.problems if p.message == "shard not listed in manifest.json")
    assert unlisted == sorted([str(data / "sequences" / "stray" / "shard-000000.tar"),
                               str(first.with_name("shard-000099.tar"))])
    assert len(r.problems) == 2


def test_sequence_manifest_must_agree(split, tmp_path):
    data, m = _copy(split, tmp_path)
    sub = data / "sequences" / "tiny_0001" / MANIFEST
    sm = json.loads(sub.read_text())
    sm["shards"][0]["sha256"] = "0" * 64
    sub.write_text(json.dumps(sm))
    r = verify(data)
    assert [p.where for p in r.problems] == [str(sub)]
    assert "sha256 differ" in r.problems[0].message


def test_manifest_counts_and_duplicate_keys(split, tmp_path):
    data, m = _copy(split, tmp_path)
    m["counts"]["forward"] += 1
    m["shards"][0]["backward"] = 1
    (data / MANIFEST).write_text(json.dumps(m))
    msgs = [p.line() for p in verify(data).problems]
    assert any("counts disagree with the shards listed: forward 5 (entries give 4), backward 0 (entries give 1)"
               in x for x in msgs), msgs
    assert any("manifest counts disagree with the shard: backward 1 (holds 0)" in x for x in msgs), msgs
    data, m = _copy(split, tmp_path / "b")
    m["shards"].append(dict(m["shards"][0]))              # the same shard (and its keys) listed twice
    for k in ("shards", "keys", "forward", "bytes"):
        m["counts"][k] += 1 if k == "shards" else m["shards"][0]["count" if k == "keys" else k]
    (data / MANIFEST).write_text(json.dumps(m))
    msgs = [p.line() for p in verify(data).problems]
    assert any("listed more than once" in x for x in msgs) and any("key also stored in" in x for x in msgs), msgs
    with pytest.raises(InputError, match="stored"):
        DataSet(data)
    with pytest.raises(InputError, match="stored"):
        list(iter_samples(data))


def test_exports_and_show_read_a_split(split, tmp_path, capsys):
    keys = [s.key.replace("/", "_") for s in iter_samples(split)]
    r = export(split, tmp_path / "k", "kitti", missing_rgb="grey")     # analytic samples have no RGB
    assert r.counts["samples"] == 4
    assert sorted(json.loads((tmp_path / "k" / "index.json").read_text()).values()) == \
        sorted(s.key for s in iter_samples(split))
    export(split, tmp_path / "f", "flo")
    assert sorted(p.stem for p in (tmp_path / "f").glob("*.flo")) == keys
    r = export(split, tmp_path / "a", "asd", missing_rgb="grey")       # analytic samples have no RGB
    assert r.counts["samples"] == 4
    assert json.loads((tmp_path / "a" / "amsynthdrive.json").read_text())["train"] == ["tiny_0000", "tiny_0001"]
    assert (tmp_path / "a" / "full/flow/front/tiny_0001/front_full_0001_flow.png").is_file()
    assert main(["show", str(split), "tiny_0001/front/000001", "--out", str(tmp_path / "p.png")]) == 0
    assert cv2.imread(str(tmp_path / "p.png")) is not None
    assert "tiny_0001/front/000001" in capsys.readouterr().out
