"""``asdflow-gt from-capture``: samples from a capture directory."""
from __future__ import annotations

import click

from ..capture import DirectoryCapture
from ..io.exr import COMPRESSION
from ..flow import FlowOptions
from ..pipeline import run_capture
from ..sample import DEFAULT_COMPRESSION, DEFAULT_LAYOUT, LAYOUTS
from .progress import progress_bar
from ..schema import DIRECTION_CHOICES, NUM_LEVELS, OVERFLOW_POLICIES


@click.command("from-capture", short_help="Turn a capture into ground-truth samples")
@click.argument("capture", type=click.Path(file_okay=False))
@click.option("--out", required=True, type=click.Path(), help="sample directory to write")
@click.option("--cameras", default=None, help="comma-separated camera names (default: all)")
@click.option("--frames", default=None, help="A:B, a python slice over frame indices (default: all)")
@click.option("--levels", default=FlowOptions.levels, show_default=True, type=click.IntRange(2, NUM_LEVELS),
              help="number of occlusion levels: M0 (background) .. M{levels-1}")
@click.option("--overflow", default=FlowOptions.overflow, show_default=True, type=click.Choice(OVERFLOW_POLICIES),
              help="objects beyond the last level: drop them and record them in meta.json, or stop the run (error)")
@click.option("--min-visible-pixels", default=FlowOptions.min_visible_pixels, show_default=True, type=click.IntRange(0),
              help="an object with fewer visible pixels at t gets no level (listed as excluded in meta.json)")
@click.option("--direction", default="forward", show_default=True,
              type=click.Choice(DIRECTION_CHOICES),
              help="forward (t -> t+1), backward (t+1 -> t, {frame}.backward.*) or both samples of every pair")
@click.option("--compression", default=DEFAULT_COMPRESSION, show_default=True, type=click.Choice(sorted(COMPRESSION)),
              help="lossless EXR compression (zstd: smaller and faster; zip: every OpenEXR reader)")
@click.option("--layout", default=DEFAULT_LAYOUT, show_default=True, type=click.Choice(LAYOUTS),
              help="boxed: each level in its objects' box (small); single: one part, every channel full frame")
def from_capture(capture, out, cameras, frames, levels, overflow, min_visible_pixels, direction, compression, layout):
    """Turn CAPTURE (asdflow-capture/1) into ground-truth samples under --out."""
    source = DirectoryCapture(capture)
    opts = FlowOptions(levels=levels, overflow=overflow, min_visible_pixels=min_visible_pixels)
    update, close = progress_bar("samples")
    try:
        summary = run_capture(source, out, cameras=cameras.split(",") if cameras else None,
                              frames=frames, options=opts, direction=direction, progress=update,
                              compression=compression, layout=layout)
    finally:
        close()
    click.echo(f"{source.info.sequence}: {summary.line()} -> {out}")


__all__ = ["from_capture"]
