"""``asdflow-gt show``: the picture of one sample, or of point tracks over frames."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import click
import numpy as np

from ..dataset.reader import DataSet
from ..errors import InputError
from ..io import write_png
from ..io.files import read_png
from ..points import read_tracks
from ..sample import read_sample
from ..viz import tracks_coming_back, tracks_strip, write_picture
from ..schema import DIRECTIONS


@click.command("show", short_help="Draw a sample (frames, flow, levels) or point tracks")
@click.argument("target", nargs=-1, required=False)
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="PNG to write")
@click.option("--direction", default="forward", show_default=True, type=click.Choice(DIRECTIONS),
              help="with DATA KEY: which sample of the key")
@click.option("--max-flow", type=click.FloatRange(min=0, min_open=True), default=None,
              help="colour-wheel radius in px shared by every flow panel (default: each panel its own, "
                   "the 99th percentile of its |flow|)")
@click.option("--tracks", "tracks_file", type=click.Path(dir_okay=False), default=None,
              help="a tracks.npz: draw its tracks over frames instead (TARGET: the capture or data set "
                   "whose RGB frames to draw on; none: grey)")
@click.option("--frames", "frame_list", default=None,
              help="with --tracks: frame indices to show, comma-separated (default: first, middle, last)")
@click.option("--max-tracks", type=click.IntRange(min=1), default=60, show_default=True,
              help="with --tracks: how many tracks to draw (those hidden and seen again first)")
def show(target, out, direction, max_flow, tracks_file, frame_list, max_tracks):
    """Draw SAMPLE (a .flow.exr / .meta.json path) or DATA KEY (data set or sample directory and
    {sequence}/{camera}/{frame}) to --out: frames, standard flow, every level, composite, visibility.

    With --tracks TRACKS [TARGET]: a strip of frames with the point tracks drawn, a dot while the
    point is seen, a ring while it is hidden, and its path so far."""
    if tracks_file is not None:
        _show_tracks(tracks_file, target, out, frame_list, max_tracks)
        return
    if not target:
        raise click.UsageError("give SAMPLE_FILE or DATA KEY (or --tracks TRACKS)")
    if len(target) == 1 and (Path(target[0]).is_dir() or Path(target[0]).suffix == ".tar"):
        keys = DataSet(target[0]).keys
        raise InputError(f"a data set needs a KEY: show DATA KEY (its first key: {keys[0] if keys else 'none'})",
                         target[0])
    if len(target) == 1:
        sample = read_sample(target[0])
    elif len(target) == 2:
        samples = DataSet(target[0]).get(target[1], direction)
        if not samples:
            raise InputError(f"key {target[1]!r} has no {direction} sample", target[0])
        sample = samples[0]
        if sample.direction == "backward" or sample.rgb1 is None:
            # both frames, as FlowPairs pairs them: a forward sample's t+1 is the next key's
            # rgb.png; a backward one's are t+1 (its pixels) and t
            from ..dataset.pairs import FlowPairs
            try:
                pairs = FlowPairs(target[0], sample.direction)
                item = pairs[pairs.keys.index(target[1])]
                sample = dataclasses.replace(sample, rgb=item["img1"], rgb1=item["img2"])
            except InputError:
                pass                                  # no RGB: the picture has only what the sample has
    else:
        raise click.UsageError("give SAMPLE_FILE or DATA KEY")
    path = write_picture(sample, Path(out), max_flow=max_flow)
    click.echo(f"show {sample.key} ({sample.direction}, levels {sample.levels}) -> {path}")


def _frame_indices(frame_list, n_frames: int) -> list[int]:
    if frame_list is None:
        return sorted({0, n_frames // 2, n_frames - 1})
    try:
        shown = [int(x) for x in frame_list.split(",")]
    except ValueError:
        raise InputError(f"expected comma-separated frame indices, got {frame_list!r}", param="frame_list") from None
    bad = [t for t in shown if not 0 <= t < n_frames]
    if bad or not shown:
        raise InputError(f"frame indices must be in 0..{n_frames - 1}, got {frame_list!r}", param="frame_list")
    return shown


def _track_images(source, tracks, shown) -> dict:
    """Frame index -> (H, W, 3) uint8 RGB of the tracks' camera, from a capture (its ``rgb.png``)
    or a data set (its samples' frames); None where there is none."""
    images = dict.fromkeys(shown)
    root = Path(source)
    H, W = tracks.image_size
    if (root / "capture.json").is_file():
        for t in shown:
            path = root / "frames" / tracks.frames[t] / tracks.camera / "rgb.png"
            if path.is_file():
                images[t] = read_png(path, shape=(H, W, 3))
        return images
    data = DataSet(source)
    prefix = f"{tracks.sequence}/{tracks.camera}/"
    keys = set(data.keys)
    if not any(k.startswith(prefix) for k in keys):
        raise InputError(f"neither a capture (no capture.json) nor a data set with samples of {prefix}*", source)
    for t in shown:
        key = prefix + tracks.frames[t]
        before = prefix + tracks.frames[t - 1] if t > 0 else None
        if key in keys:
            images[t] = next((s.rgb for s in data.get(key, "both") if s.rgb is not None), None)
        elif before in keys:
            first = data.get(before, "forward")
            images[t] = first[0].rgb1 if first else None
        if images[t] is not None and images[t].shape != (H, W, 3):
            raise InputError(f"the RGB frame of {key} is {images[t].shape}, the tracks' camera is ({H}, {W}, 3)",
                             source)
    return images


def _show_tracks(tracks_file, target, out, frame_list, max_tracks) -> None:
    tracks = read_tracks(tracks_file)
    if tracks.image_size is None:
        raise InputError("has no image_size (written by an older release): rewrite it with point-tracks", tracks_file)
    if len(target) > 1:
        raise click.UsageError("--tracks takes at most one TARGET (the capture or data set of its frames)")
    shown = _frame_indices(frame_list, tracks.n_frames)
    images = _track_images(target[0], tracks, shown) if target else {}
    back = tracks_coming_back(tracks)
    rest = np.setdiff1d(np.flatnonzero(tracks.instance_id > 0), back)
    rng = np.random.default_rng(0)
    picked = np.concatenate([rng.permutation(back), rng.permutation(rest)])[:max_tracks]
    strip = tracks_strip(tracks, images, shown, sorted(picked.tolist()))
    path = write_png(Path(out), strip)
    click.echo(f"show tracks of {tracks.sequence}/{tracks.camera}: {len(picked)} of {tracks.n_tracks} "
               f"({len(back)} hidden and seen again), frames {', '.join(map(str, shown))} -> {path}")


__all__ = ["show"]
