"""``asdflow-gt baseline``: the paper's non-learned baselines, written as predictions."""
from __future__ import annotations

import sys

import click

from ..dataset import iter_samples
from ..eval.baselines import METHODS, run_baseline


@click.command("baseline")
@click.argument("method", type=click.Choice(METHODS))
@click.option("--data", required=True, type=click.Path(), help="ground-truth data set (standard flow and masks)")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="prediction directory to write")
@click.option("--masks", default="gt", show_default=True,
              help="'gt' (ground-truth masks) or a prediction-format directory with M{n}.mask channels")
def baseline(method, data, out, masks):
    """Fill each object's occluded region from its visible standard flow (METHOD: mean | near-boundary)."""
    with click.progressbar(iter_samples(data), label="samples", file=sys.stderr) as samples:
        summary = run_baseline(samples, out, method, masks_root=None if masks == "gt" else masks)
    click.echo(f"{summary.line()} -> {out}")
