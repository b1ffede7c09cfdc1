"""Point tracking: predictions scored against ``point-tracks`` ground truth with TAP-Vid's metrics
and the amodal position accuracy (docs/point-tracks.md, Scoring).

TAP-Vid's figures follow tapnet's ``compute_tapvid_metrics`` (google-deepmind/tapnet,
``tapnet/tapvid/evaluation_datasets.py``) line for line, per video; the queries follow its
``sample_queries_first`` and ``sample_queries_strided`` (stride 5). Positions are scaled to
256x256 (``x * 256 / W``, ``y * 256 / H``) before the thresholds (1, 2, 4, 8, 16 px).

Beside them, the amodal figures: the fraction of positions within each threshold over the
evaluation points where the ground truth is occluded yet in frame and in front of the camera
(``occluded_pts_within_*``), and over every evaluation point in frame and in front of the camera,
visible or not (``in_frame_pts_within_*``); the ground-truth position must be finite.

Predictions are ``.npz`` files (never unpickled): ``points`` [Q, T, 2] float (x, y) raster pixels
and ``occluded`` [Q, T] bool for the video's queries in the order :func:`sample_queries` gives.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np

from ..errors import InputError, require_dir
from ..io import write_json
from ..points import TRACKS_FILE, PointTracks, read_tracks

#: how queries are sampled from the ground truth (tapnet's query_mode)
QUERY_MODES = ("first", "strided")
#: tapnet's query_stride for 'strided'
QUERY_STRIDE = 5
#: the pixel thresholds, at TAPVID_SIZE x TAPVID_SIZE
THRESHOLDS = (1, 2, 4, 8, 16)
TAPVID_SIZE = 256
#: the figures of a video, in the report's order
TAPVID_FIGURES = ("average_jaccard", "average_pts_within_thresh", "occlusion_accuracy",
                  *(f"jaccard_{t}" for t in THRESHOLDS), *(f"pts_within_{t}" for t in THRESHOLDS))
AMODAL_FIGURES = ("average_occluded_pts_within", *(f"occluded_pts_within_{t}" for t in THRESHOLDS),
                  "average_in_frame_pts_within", *(f"in_frame_pts_within_{t}" for t in THRESHOLDS))
FIGURES = TAPVID_FIGURES + AMODAL_FIGURES


def sample_queries(occluded: np.ndarray, query: str, stride: int = QUERY_STRIDE) -> tuple[np.ndarray, np.ndarray]:
    """(track index [Q], query frame [Q]) of the queries of a video's tracks, as tapnet samples
    them: ``'first'``: each track's first visible frame (tracks never visible are dropped);
    ``'strided'``: for frames 0, ``stride``, 2 ``stride``, ..., every track visible there (frame
    by frame, tracks in order within a frame)."""
    visible = ~np.asarray(occluded, bool)
    if query == "first":
        track = np.flatnonzero(visible.any(axis=1))
        return track, np.argmax(visible[track], axis=1)
    if query == "strided":
        pairs = [(np.flatnonzero(visible[:, i]), i) for i in range(0, visible.shape[1], stride)]
        track = np.concatenate([p for p, _ in pairs] or [np.zeros(0, np.int64)])
        frame = np.concatenate([np.full(p.size, i) for p, i in pairs] or [np.zeros(0, np.int64)])
        return track.astype(np.int64), frame.astype(np.int64)
    raise InputError(f"must be one of {', '.join(QUERY_MODES)}, got {query!r}", param="query")


def evaluation_points(query_frame: np.ndarray, n_frames: int, query: str) -> np.ndarray:
    """[Q, T] bool: tapnet's ``evaluation_points``: 'first': the frames after the query frame;
    'strided': every frame but the query frame."""
    eye = np.eye(n_frames, dtype=np.int32)
    table = np.cumsum(eye, axis=1) - eye if query == "first" else 1 - eye
    return table[np.round(query_frame).astype(np.int32)] > 0


def _ratio(num, den) -> float:
    return float(num) / float(den) if den else math.nan


def tapvid_metrics(query_frame, gt_occluded, gt_tracks, pred_occluded, pred_tracks, query: str) -> dict:
    """tapnet's ``compute_tapvid_metrics`` for one video (no batch axis): positions [Q, T, 2]
    already scaled to 256x256; NaN where a figure has nothing to count (tapnet divides by 0)."""
    ev = evaluation_points(np.asarray(query_frame), gt_occluded.shape[1], query)
    out = {"occlusion_accuracy": _ratio(np.sum(np.equal(pred_occluded, gt_occluded) & ev), np.sum(ev))}
    visible, pred_visible = ~gt_occluded, ~pred_occluded
    with np.errstate(invalid="ignore"):
        dist2 = np.sum(np.square(pred_tracks - gt_tracks), axis=-1)
    jac, within = [], []
    for t in THRESHOLDS:
        with np.errstate(invalid="ignore"):
            within_dist = dist2 < np.square(t)
        is_correct = within_dist & visible
        frac = _ratio(np.sum(is_correct & ev), np.sum(visible & ev))
        true_positives = np.sum(is_correct & pred_visible & ev)
        gt_positives = np.sum(visible & ev)
        false_positives = np.sum((((~visible) & pred_visible) | ((~within_dist) & pred_visible)) & ev)
        j = _ratio(true_positives, gt_positives + false_positives)
        out[f"pts_within_{t}"], out[f"jaccard_{t}"] = frac, j
        within.append(frac)
        jac.append(j)
    out["average_jaccard"] = float(np.mean(jac))
    out["average_pts_within_thresh"] = float(np.mean(within))
    return out


def amodal_metrics(gt_tracks, pred_tracks, gt_occluded, in_frame, ev) -> dict:
    """The amodal position accuracy of one video (positions scaled to 256x256): within each
    threshold over ``ev & in_frame & gt_occluded`` and over ``ev & in_frame`` (``in_frame``: in
    frame, in front of the camera, a finite ground-truth position)."""
    with np.errstate(invalid="ignore"):
        dist2 = np.sum(np.square(pred_tracks - gt_tracks), axis=-1)
    out = {}
    for name, mask in (("occluded", ev & in_frame & gt_occluded), ("in_frame", ev & in_frame)):
        fracs = []
        for t in THRESHOLDS:
            f = _ratio(np.sum((dist2 < np.square(t)) & mask), np.sum(mask))
            out[f"{name}_pts_within_{t}"] = f
            fracs.append(f)
        out[f"average_{name}_pts_within"] = float(np.mean(fracs))
    return out


def score_video(gt: PointTracks, points: np.ndarray, occluded: np.ndarray, query: str = "first") -> dict:
    """Every figure of one video: ``points`` [Q, T, 2] (x, y) raster pixels and ``occluded``
    [Q, T] for the queries of :func:`sample_queries` (``gt.image_size`` scales to 256x256)."""
    track, frame = sample_queries(gt.occluded, query)
    height, width = gt.image_size
    scale = np.array([TAPVID_SIZE / width, TAPVID_SIZE / height])
    gt_pts = gt.target_points[track].astype(np.float64) * scale
    pred = np.asarray(points, np.float64) * scale
    gt_occ = gt.occluded[track]
    out = tapvid_metrics(frame, gt_occ, gt_pts, np.asarray(occluded, bool), pred, query)
    in_frame = (~gt.out_of_frame[track] & ~gt.behind_camera[track] & np.isfinite(gt_pts).all(axis=-1))
    out.update(amodal_metrics(gt_pts, pred, gt_occ, in_frame, evaluation_points(frame, gt.n_frames, query)))
    return {k: out[k] for k in FIGURES}


def read_ground_truth(gt_dir) -> dict:
    """{``sequence/camera``: tracks} of every ``tracks.npz`` under a point-tracks output folder."""
    folder = require_dir(gt_dir, "point tracks")
    videos = {}
    for path in sorted(folder.rglob(TRACKS_FILE)):
        tr = read_tracks(path)
        if tr.image_size is None:
            raise InputError("has no 'image_size' (needed to scale to 256x256): make it again with "
                             "asdflow-gt point-tracks", path)
        videos[f"{tr.sequence}/{tr.camera}"] = tr
    if not videos:
        raise InputError(f"no {TRACKS_FILE} under it: not a point-tracks output folder", folder)
    return videos


def _load(path: Path, keys: dict) -> dict:
    """{name: array} of the npz ``path`` for ``keys`` {name: key}; one line naming the file."""
    try:
        npz = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise InputError("predictions file is missing", path) from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"not a readable .npz archive without pickled objects ({exc})", path) from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise InputError("not an .npz archive (a single .npy array)", path)
    with npz:
        missing = [k for k in keys.values() if k not in npz.files]
        if missing:
            raise InputError(f"key {missing[0]!r} is missing (keys: {', '.join(npz.files[:8]) or 'none'})", path)
        out = {}
        for name, key in keys.items():
            try:
                out[name] = npz[key]
            except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
                raise InputError(f"key {key!r}: not readable without pickled objects ({exc})", path) from None
        return out


def check_prediction(arrays: dict, keys: dict, shape: tuple[int, int], path) -> tuple[np.ndarray, np.ndarray]:
    """(points float64, occluded bool) checked against ``shape`` (Q, T); one line naming the key."""
    q, t = shape
    points, occluded = arrays["points"], arrays["occluded"]
    if points.shape != (q, t, 2) or points.dtype.kind != "f":
        raise InputError(f"key {keys['points']!r}: expected float (x, y) of shape ({q}, {t}, 2) "
                         f"(queries, frames, 2), got {points.shape} {points.dtype}", path)
    if not np.isfinite(points).all():
        raise InputError(f"key {keys['points']!r}: holds NaN or infinite values", path)
    if occluded.shape != (q, t) or occluded.dtype != np.bool_:
        raise InputError(f"key {keys['occluded']!r}: expected bool of shape ({q}, {t}) (queries, frames), "
                         f"got {occluded.shape} {occluded.dtype}", path)
    return points.astype(np.float64), occluded


def prediction_source(pred, video: str) -> tuple[Path, dict]:
    """(file, {name: key}) of a video's prediction: in a folder ``{sequence}/{camera}.npz``, else
    ``{sequence}_{camera}.npz`` (keys ``points``, ``occluded``); in one ``.npz`` file the keys
    ``{sequence}/{camera}/points`` and ``{sequence}/{camera}/occluded``."""
    pred = Path(pred)
    if pred.is_dir():
        sequence, camera = video.split("/")
        nested, flat = pred / sequence / f"{camera}.npz", pred / f"{sequence}_{camera}.npz"
        if not nested.exists() and not flat.exists():
            raise InputError(f"has no prediction for {video} ({sequence}/{camera}.npz or {sequence}_{camera}.npz)", pred)
        return (nested if nested.exists() else flat), {"points": "points", "occluded": "occluded"}
    return pred, {"points": f"{video}/points", "occluded": f"{video}/occluded"}


def _mean(values: list[float]) -> float | None:
    ok = [v for v in values if not math.isnan(v)]
    return float(np.mean(ok)) if ok else None


def evaluate_tracks(gt_dir, pred, query: str = "first") -> dict:
    """Score the predictions ``pred`` (folder or one ``.npz``) against every video of the
    point-tracks folder ``gt_dir``: per video and the mean over videos of every figure
    (0..1; None where nothing is counted). Bad input: :class:`InputError` naming the file."""
    if query not in QUERY_MODES:
        raise InputError(f"must be one of {', '.join(QUERY_MODES)}, got {query!r}", param="query")
    videos = read_ground_truth(gt_dir)
    if not Path(pred).exists():
        raise InputError("predictions are missing", pred)
    per_video = {}
    for name, gt in videos.items():
        track, _ = sample_queries(gt.occluded, query)
        path, keys = prediction_source(pred, name)
        points, occluded = check_prediction(_load(path, keys), keys, (track.size, gt.n_frames), path)
        scores = score_video(gt, points, occluded, query)
        per_video[name] = {"queries": int(track.size), "frames": gt.n_frames,
                           **{k: (None if math.isnan(v) else v) for k, v in scores.items()}}
    mean = {k: _mean([math.nan if v[k] is None else v[k] for v in per_video.values()]) for k in FIGURES}
    return {"task": "tracks", "query": query, "query_stride": QUERY_STRIDE, "thresholds": list(THRESHOLDS),
            "size": TAPVID_SIZE, "ground_truth": str(gt_dir), "predictions": str(pred),
            "videos": len(per_video), "mean": mean, "per_video": per_video}


def tracks_table(report: dict) -> str:
    """The report's means as a short table (percent)."""
    def pct(v):
        return "    -" if v is None else f"{100 * v:5.1f}"
    m = report["mean"]
    lines = [f"point tracks, query {report['query']}: {report['videos']} videos (mean over videos, percent)",
             f"{'':12} {'avg':>5} " + " ".join(f"{'<' + str(t):>5}" for t in THRESHOLDS),
             f"{'jaccard':12} {pct(m['average_jaccard'])} " + " ".join(pct(m[f'jaccard_{t}']) for t in THRESHOLDS),
             f"{'pts within':12} {pct(m['average_pts_within_thresh'])} "
             + " ".join(pct(m[f'pts_within_{t}']) for t in THRESHOLDS)]
    for key, label in (("occluded", "occluded"), ("in_frame", "in frame")):
        lines.append(f"{label:12} {pct(m[f'average_{key}_pts_within'])} "
                     + " ".join(pct(m[f'{key}_pts_within_{t}']) for t in THRESHOLDS))
    lines.append(f"occlusion accuracy {pct(m['occlusion_accuracy'])}")
    return "\n".join(lines)


def write_tracks_report(report: dict, out) -> Path:
    """Write the report as canonical JSON (through :func:`asdflow_gt.io.write_json`)."""
    return write_json(out, report)


__all__ = ["AMODAL_FIGURES", "FIGURES", "QUERY_MODES", "QUERY_STRIDE", "TAPVID_FIGURES", "TAPVID_SIZE", "THRESHOLDS",
           "amodal_metrics", "check_prediction", "evaluate_tracks", "evaluation_points", "prediction_source",
           "read_ground_truth", "sample_queries", "score_video", "tapvid_metrics", "tracks_table",
           "write_tracks_report"]
