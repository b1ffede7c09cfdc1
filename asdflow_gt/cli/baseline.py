"""``asdflow-gt baseline``: the paper's non-learned baselines, written as predictions."""
from __future__ import annotations

import inspect

import click

from ..dataset import iter_samples
from ..eval.baselines import METHODS, run_baseline
from ..schema import DIRECTIONS
from .evaluate import sample_count
from .progress import progress_iter

__all__ = ["baseline"]

_DEFAULTS = inspect.signature(run_baseline).parameters


@click.command("baseline", short_help="Fill each object's occluded flow from its visible flow")
@click.argument("method", type=click.Choice(METHODS))
@click.option("--data", required=True, type=click.Path(), help="ground-truth data set (standard flow and masks)")
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="prediction directory to write (new, empty, or an earlier baseline output, which is replaced)")
@click.option("--masks", default="gt", show_default=True,
              help="'gt' (ground-truth masks) or a prediction-format directory with M{n}.mask channels")
@click.option("--direction", default=_DEFAULTS["direction"].default, show_default=True,
              type=click.Choice(DIRECTIONS),
              help="which samples of DATA (backward ones are written as {frame}.backward.flow.exr)")
def baseline(method, data, out, masks, direction):
    """Fill each object's occluded region from its visible standard flow (METHOD: mean | near-boundary)."""
    samples = iter_samples(data, direction)
    bar = progress_iter(samples, f"{direction} samples", sample_count(data, direction))
    summary = run_baseline(bar, out, method, masks_root=None if masks == "gt" else masks,
                           direction=direction, data=data)
    click.echo(f"{summary.line()} -> {out}")


__all__ = ["baseline"]
