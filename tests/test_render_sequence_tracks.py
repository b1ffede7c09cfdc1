"""render-sequence --tracks: point tracks per camera beside the samples, the samples unchanged."""
from pathlib import Path

import numpy as np

from asdflow_gt.cli import main
from asdflow_gt.dataset.verify import verify
from asdflow_gt.io import MARKER
from asdflow_gt.points import TRACKS_FILE, read_tracks
from asdflow_gt.sample import find_samples

CAMERAS = ("front", "left")
SCENE = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "by_hand.yaml"     # two objects: quick
ARGS = ["render-sequence", "--scene", str(SCENE), "--frames", "2", "--resolution", "32x18", "--no-pictures",
        "--rig", "paper", "--cameras", ",".join(CAMERAS)]


def _files(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in ("report.json", MARKER)}


def test_tracks_beside_the_samples_leave_the_samples_byte_identical(tmp_path):
    assert main([*ARGS, "--out", str(tmp_path / "plain")]) == 0
    assert main([*ARGS, "--out", str(tmp_path / "tracks"), "--tracks", "16"]) == 0
    plain, with_tracks = _files(tmp_path / "plain"), _files(tmp_path / "tracks")
    extra = sorted(set(with_tracks) - set(plain))
    assert extra == [f"by_hand/{cam}/{TRACKS_FILE}" for cam in CAMERAS]
    assert {k: v for k, v in with_tracks.items() if k not in extra} == plain
    for cam in CAMERAS:
        tracks = read_tracks(tmp_path / "tracks" / "by_hand" / cam / TRACKS_FILE)
        assert (tracks.sequence, tracks.camera, tracks.frames) == ("by_hand", cam, ("000000", "000001"))
        assert tracks.query_points.shape[0] >= 16 and tracks.image_size == (18, 32)
        assert np.all(tracks.query_points[:, 0] == 0)           # queries at the first frame
    report = verify(tmp_path / "tracks")
    assert report.problems == [] and report.samples == len(find_samples(tmp_path / "plain")) > 0
    assert main([*ARGS, "--out", str(tmp_path / "tracks"), "--tracks", "16"]) == 0    # a rerun replaces it
    assert _files(tmp_path / "tracks") == with_tracks


def test_a_failure_while_tracking_leaves_nothing(tmp_path, monkeypatch):
    from asdflow_gt.render import sequence

    def broken(*a, **k):
        raise RuntimeError("tracking failed")
    monkeypatch.setattr(sequence, "point_tracks", broken)
    out = tmp_path / "new" / "out"
    try:
        main([*ARGS, "--out", str(out), "--tracks", "4"])
    except RuntimeError:
        pass
    assert not (tmp_path / "new").exists()


def test_negative_tracks_is_bad_input(tmp_path, capsys):
    assert main([*ARGS, "--out", str(tmp_path), "--tracks", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--tracks" in err[0]
    assert not any(tmp_path.iterdir())
