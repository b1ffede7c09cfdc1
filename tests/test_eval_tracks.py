"""Point tracks scored with TAP-Vid's metrics and the amodal position accuracy: the ground truth
as its own prediction, a hand-computed case, a noisy prediction against a direct transcription of
tapnet's formula, and bad predictions."""
from __future__ import annotations

import json

import numpy as np
import pytest

from asdflow_gt.cli import main
from asdflow_gt.eval.tracks import evaluate_tracks, sample_queries, score_video
from asdflow_gt.points import PointTracks, read_tracks


@pytest.fixture(scope="module")
def gt_dir(capture_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("tracks_gt") / "gt"
    assert main(["point-tracks", str(capture_dir), "--out", str(out), "--n", "64"]) == 0
    return out


@pytest.fixture(scope="module")
def videos(gt_dir):
    return {f"{p.parent.parent.name}/{p.parent.name}": read_tracks(p) for p in sorted(gt_dir.rglob("tracks.npz"))}


def first_queries(occluded):
    """tapnet's sample_queries_first: the tracks with a visible frame, and the first one."""
    valid = np.sum(~occluded, axis=1) > 0
    return np.flatnonzero(valid), np.array([np.where(~o)[0][0] for o in occluded[valid]])


def tapnet_metrics(query_points, gt_occluded, gt_tracks, pred_occluded, pred_tracks):
    """compute_tapvid_metrics (query_mode 'first'), transcribed with its batch axis."""
    metrics = {}
    eye = np.eye(gt_tracks.shape[2], dtype=np.int32)
    query_frame_to_eval_frames = np.cumsum(eye, axis=1) - eye
    query_frame = np.round(query_points[..., 0]).astype(np.int32)
    evaluation_points = query_frame_to_eval_frames[query_frame] > 0
    metrics["occlusion_accuracy"] = (np.sum(np.equal(pred_occluded, gt_occluded) & evaluation_points, axis=(1, 2))
                                     / np.sum(evaluation_points, axis=(1, 2)))
    visible, pred_visible = np.logical_not(gt_occluded), np.logical_not(pred_occluded)
    all_frac_within, all_jaccard = [], []
    for thresh in [1, 2, 4, 8, 16]:
        within_dist = np.sum(np.square(pred_tracks - gt_tracks), axis=-1) < np.square(thresh)
        is_correct = np.logical_and(within_dist, visible)
        frac_correct = (np.sum(is_correct & evaluation_points, axis=(1, 2))
                        / np.sum(visible & evaluation_points, axis=(1, 2)))
        metrics[f"pts_within_{thresh}"] = frac_correct
        all_frac_within.append(frac_correct)
        true_positives = np.sum(is_correct & pred_visible & evaluation_points, axis=(1, 2))
        gt_positives = np.sum(visible & evaluation_points, axis=(1, 2))
        false_positives = ((~visible) & pred_visible) | ((~within_dist) & pred_visible)
        false_positives = np.sum(false_positives & evaluation_points, axis=(1, 2))
        jaccard = true_positives / (gt_positives + false_positives)
        metrics[f"jaccard_{thresh}"] = jaccard
        all_jaccard.append(jaccard)
    metrics["average_jaccard"] = np.mean(np.stack(all_jaccard, axis=1), axis=1)
    metrics["average_pts_within_thresh"] = np.mean(np.stack(all_frac_within, axis=1), axis=1)
    return metrics


def write_folder(folder, preds, flat=False):
    for name, (points, occluded) in preds.items():
        seq, cam = name.split("/")
        path = folder / f"{seq}_{cam}.npz" if flat else folder / seq / f"{cam}.npz"
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, points=points, occluded=occluded)
    return folder


def as_prediction(tr, query):
    track, _ = sample_queries(tr.occluded, query)
    return np.nan_to_num(tr.target_points[track]).astype(np.float32), tr.occluded[track].copy()


def test_the_ground_truth_as_prediction_scores_one(gt_dir, videos, tmp_path, capsys):
    pred = write_folder(tmp_path / "pred", {n: as_prediction(tr, "first") for n, tr in videos.items()})
    assert main(["evaluate", "--task", "tracks", "--gt", str(gt_dir), "--pred", str(pred),
                 "--out", str(tmp_path / "r.json")]) == 0
    assert "average" not in capsys.readouterr().err
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["videos"] == 2 and set(report["per_video"]) == set(videos)
    for key in ("average_jaccard", "occlusion_accuracy", "average_pts_within_thresh",
                "average_occluded_pts_within", "average_in_frame_pts_within"):
        assert report["mean"][key] == 1.0, key
    one = {}
    for n, tr in videos.items():
        points, occluded = as_prediction(tr, "strided")
        one[f"{n}/points"], one[f"{n}/occluded"] = points, occluded
    np.savez(tmp_path / "one.npz", **one)
    strided = evaluate_tracks(gt_dir, tmp_path / "one.npz", query="strided")
    assert strided["mean"]["average_jaccard"] == 1.0 and strided["mean"]["average_occluded_pts_within"] == 1.0


def tiny(out_of_frame_last=False):
    """2 tracks, 3 frames, 512 x 128 (x scales by 1/2, y by 2 to 256 x 256)."""
    target = np.array([[[10, 10]] * 3, [[50, 50]] * 3], np.float32)
    occluded = np.array([[False, False, False], [True, False, True]])
    oof = np.zeros((2, 3), bool)
    oof[1, 2] = out_of_frame_last
    return PointTracks(query_points=np.array([[0, 10, 10], [1, 50, 50]], np.float32), target_points=target,
                       occluded=occluded, out_of_frame=oof, behind_camera=np.zeros((2, 3), bool),
                       points_3d=np.zeros((2, 3, 3), np.float32), instance_id=np.zeros(2, np.int32),
                       occluder=np.full((2, 3), -1, np.int32), approximate=np.zeros(2, bool),
                       frames=("a", "b", "c"), camera="c", sequence="s", image_size=(128, 512))


def test_a_hand_computed_case():
    gt = tiny()
    pred = gt.target_points.astype(np.float64).copy()
    pred[0, 1, 0] += 6           # 3 px at 256 x 256 (x halves)
    pred[0, 2, 1] += 0.25        # 0.5 px (y doubles)
    pred[1, 2, 0] += 20          # 10 px, where the ground truth is occluded
    pred[1, 1] += 100            # the query frame: not evaluated
    pred_occ = np.array([[True, False, True], [False, False, False]])
    got = score_video(gt, pred, pred_occ, "first")
    want = {"occlusion_accuracy": 1 / 3,
            "pts_within_1": .5, "pts_within_2": .5, "pts_within_4": 1, "pts_within_8": 1, "pts_within_16": 1,
            "average_pts_within_thresh": .8,
            "jaccard_1": 0, "jaccard_2": 0, "jaccard_4": 1 / 3, "jaccard_8": 1 / 3, "jaccard_16": 1 / 3,
            "average_jaccard": .2,
            **{f"occluded_pts_within_{t}": float(t == 16) for t in (1, 2, 4, 8, 16)},
            "average_occluded_pts_within": .2,
            "in_frame_pts_within_1": 1 / 3, "in_frame_pts_within_2": 1 / 3, "in_frame_pts_within_4": 2 / 3,
            "in_frame_pts_within_8": 2 / 3, "in_frame_pts_within_16": 1, "average_in_frame_pts_within": .6}
    assert got == pytest.approx(want, abs=1e-12)
    away = score_video(tiny(out_of_frame_last=True), pred, pred_occ, "first")
    assert np.isnan(away["occluded_pts_within_16"]) and away["in_frame_pts_within_16"] == 1.0
    track, frame = sample_queries(np.array([[False] * 11, [True] * 5 + [False] * 6]), "strided")
    assert track.tolist() == [0, 0, 1, 0, 1] and frame.tolist() == [0, 5, 5, 10, 10]


def test_a_noisy_prediction_matches_tapnets_formula(gt_dir, videos, tmp_path):
    rng = np.random.default_rng(0)
    preds, want = {}, {}
    for n, tr in videos.items():
        track, frame = first_queries(tr.occluded)
        gt_pts = tr.target_points[track].astype(np.float64)
        points = np.nan_to_num(gt_pts) + rng.normal(0, 3, gt_pts.shape)
        occluded = tr.occluded[track] ^ (rng.random(tr.occluded[track].shape) < 0.15)
        preds[n] = (points, occluded)
        h, w = tr.image_size
        s = np.array([256 / w, 256 / h])
        q = np.stack([frame, gt_pts[np.arange(track.size), frame, 1], gt_pts[np.arange(track.size), frame, 0]], -1)
        with np.errstate(invalid="ignore"):
            want[n] = tapnet_metrics(q[None], tr.occluded[track][None], (gt_pts * s)[None], occluded[None],
                                     (points * s)[None])
    report = evaluate_tracks(gt_dir, write_folder(tmp_path / "p", preds, flat=True))
    assert 0.05 < report["mean"]["average_jaccard"] < 0.95
    for key in want[next(iter(want))]:
        for n in videos:
            assert report["per_video"][n][key] == pytest.approx(float(want[n][key][0]), abs=1e-12), (n, key)
        assert report["mean"][key] == pytest.approx(np.mean([want[n][key][0] for n in videos]), abs=1e-12)


def test_bad_predictions_exit_2_with_one_line(gt_dir, videos, tmp_path, capsys):
    good = {n: as_prediction(tr, "first") for n, tr in videos.items()}
    name = sorted(good)[0]
    points, occluded = good[name]
    cases = {"missing": {n: v for n, v in good.items() if n != name},
             "shape": {**good, name: (points[:, :1], occluded)},
             "nan": {**good, name: (np.where(np.arange(points.shape[0])[:, None, None] == 0, np.nan, points), occluded)},
             "dtype": {**good, name: (points, occluded.astype(np.uint8))}}
    for case, preds in cases.items():
        folder = write_folder(tmp_path / case, preds)
        capsys.readouterr()
        assert main(["evaluate", "--task", "tracks", "--gt", str(gt_dir), "--pred", str(folder)]) == 2, case
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, (case, err)
        assert (name.split("/")[1] in err[0]) and (case == "missing" or "'points'" in err[0] or "'occluded'" in err[0])
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, **{f"{name}/points": np.array([object()], dtype=object), f"{name}/occluded": occluded})
    assert main(["evaluate", "--task", "tracks", "--gt", str(gt_dir), "--pred", str(pickled)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pickled.npz" in err[0] and "pickle" in err[0]
    assert main(["evaluate", "--task", "afq", "--gt", str(gt_dir), "--pred", str(pickled), "--query", "first"]) == 2
    assert "--query does not apply to --task afq" in capsys.readouterr().err
    assert main(["evaluate", "--task", "tracks", "--gt", str(gt_dir), "--pred", str(pickled), "--split", "x"]) == 2
