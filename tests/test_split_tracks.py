"""Split files' ``tracks`` key: point tracks per sequence and camera, listed in the sequence manifest."""
import hashlib
import json
from pathlib import Path

import yaml

from asdflow_gt.cli import main
from asdflow_gt.dataset.verify import verify
from asdflow_gt.points import read_tracks
from asdflow_gt.splits import load_split
from asdflow_gt.splits.config import config_digest


def _split(path: Path, **over) -> Path:
    cfg = {"format": "asdflow-split/1", "name": "tiny", "seed": 5, "sequences": 1, "frames": 2,
           "cameras": ["front", "back"], "resolution": "32x24", "source": "analytic", "scene": {"n_objects": 2}}
    path.write_text(yaml.safe_dump({**cfg, **over}))
    return path


def _digest(root: Path, skip=("run",)) -> dict:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))
            if p.is_file() and p.relative_to(root).parts[0] not in skip}


def test_tracks_0_keeps_the_config_hash(tmp_path):
    plain = load_split(_split(tmp_path / "a.yaml"))
    assert config_digest(load_split(_split(tmp_path / "b.yaml", tracks=0))) == config_digest(plain)
    assert config_digest(load_split(_split(tmp_path / "c.yaml", tracks=8))) != config_digest(plain)
    assert "tracks" not in plain.to_dict()


def test_split_with_tracks_writes_listed_files_and_verifies(tmp_path):
    assert main(["build-split", str(_split(tmp_path / "s.yaml", tracks=8)), "--out", str(tmp_path / "d")]) == 0
    seq = tmp_path / "d" / "sequences" / "tiny_0000"
    listed = json.loads((seq / "manifest.json").read_text())["tracks"]
    assert [e["name"] for e in listed] == ["tracks/front.npz", "tracks/back.npz"]
    for e in listed:
        data = (seq / e["name"]).read_bytes()
        assert (hashlib.sha256(data).hexdigest(), len(data)) == (e["sha256"], e["bytes"])
        tracks = read_tracks(seq / e["name"])
        assert (tracks.sequence, tracks.camera, len(tracks.frames)) == ("tiny_0000", e["camera"], 2)
    top = json.loads((tmp_path / "d" / "manifest.json").read_text())["tracks"]
    assert top == [dict(e, name=f"sequences/tiny_0000/{e['name']}") for e in listed]
    assert verify(tmp_path / "d").problems == []
    before = _digest(tmp_path / "d")
    assert main(["build-split", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "d")]) == 0   # done: kept
    assert _digest(tmp_path / "d") == before
    (seq / "tracks" / "back.npz").write_bytes(b"x")
    problems = [p for p in verify(tmp_path / "d").problems if "point tracks" in p.message]
    assert {Path(p.where).name for p in problems} == {"back.npz"} and len(problems) == 2   # both manifests list it


def test_negative_tracks_is_refused(tmp_path, capsys):
    assert main(["build-split", str(_split(tmp_path / "s.yaml", tracks=-1)), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tracks" in err[0]
