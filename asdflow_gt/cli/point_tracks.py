"""``asdflow-gt point-tracks``: amodal point tracks of a capture (rigid motion)."""
from __future__ import annotations

import click

from ..capture import DirectoryCapture
from ..errors import InputError
from ..io import staged_output
from ..points import QUERY_MODES, point_tracks
from ..points.layouts import LAYOUTS, write_layout


@click.command("point-tracks", short_help="Amodal point tracks of a capture (rigid motion)")
@click.argument("capture", type=click.Path(file_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="folder for {sequence}/{camera}/tracks.npz (other files in it are kept)")
@click.option("--cameras", default=None, help="comma-separated camera names (default: all)")
@click.option("--n", "n", default=1024, show_default=True, type=click.IntRange(1), help="query points per camera")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0), help="seed of the query points")
@click.option("--query", default="first", show_default=True, type=click.Choice(QUERY_MODES),
              help="first: every query at the first frame; strided: at frames 0, stride, 2*stride, ...")
@click.option("--stride", default=5, show_default=True, type=click.IntRange(1),
              help="with --query strided: frames between query frames")
@click.option("--format", "layout", default="ours", show_default=True, type=click.Choice(LAYOUTS),
              help="ours: tracks.npz; or the files of TAP-Vid (DAVIS pickle), TAPVid-3D, PointOdyssey or "
                   "CoTracker (Kubric); frames without RGB become grey placeholders")
def point_tracks_command(capture, out, cameras, n, seed, query, stride, layout):
    """Track N points of the visible surface of CAPTURE (asdflow-capture/1) through every frame,
    through occlusions and out of frame, by the capture's poses; write one tracks.npz per camera
    under --out, or the files of another tracker's layout (--format; layouts and keys:
    docs/point-tracks.md)."""
    source = DirectoryCapture(capture)
    names = cameras.split(",") if cameras else list(source.info.cameras)
    unknown = [c for c in names if c not in source.info.cameras]
    if unknown:
        raise InputError(f"no camera {unknown[0]!r} in the capture (it has {', '.join(source.info.cameras)})",
                         capture, param="cameras")
    tracks = [point_tracks(source, c, n=n, seed=seed, query=query, stride=stride) for c in names]
    with staged_output(out) as stage:
        counts = write_layout(layout, source, tracks, stage)
    for tr in tracks:
        hidden = float(tr.occluded.mean()) * 100 if tr.occluded.size else 0.0
        grey = counts[tr.camera]["placeholder_images"]
        note = f", {grey} of {tr.n_frames} frames without RGB: grey placeholders" if grey else ""
        click.echo(f"{tr.sequence}/{tr.camera}: {tr.n_tracks} tracks x {tr.n_frames} frames, "
                   f"{hidden:.1f}% occluded -> {out} ({layout}{note})")


__all__ = ["point_tracks_command"]
