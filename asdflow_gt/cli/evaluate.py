"""``asdflow-gt evaluate``: AFQ of a prediction directory against a ground-truth data set."""
from __future__ import annotations

import inspect
from pathlib import Path

import click

from ..dataset import iter_samples
from ..dataset.reader import count_samples
from ..eval.afq import PROTOCOLS
from ..schema import DIRECTIONS
from ..eval.report import evaluate_predictions, report_dict, report_table, write_report
from .progress import progress_iter

__all__ = ["evaluate", "sample_count"]

_DEFAULTS = inspect.signature(evaluate_predictions).parameters


def sample_count(data, direction: str) -> int | None:
    """Length of the progress bar: cheap for a directory (file names or the manifest), else unknown."""
    return count_samples(data, direction) if Path(data).is_dir() else None


@click.command("evaluate", short_help="Score predictions against ground truth (AFQ, mIoU)")
@click.option("--gt", "gt", required=True, type=click.Path(), help="ground-truth data set (sample directory or shards)")
@click.option("--pred", required=True, type=click.Path(),
              help="prediction directory ({sequence}/{camera}/{frame}.flow.exr; .backward.flow.exr for backward)")
@click.option("--protocol", default=_DEFAULTS["protocol"].default, show_default=True,
              type=click.Choice(PROTOCOLS),
              help="reference: the authors' evaluation code (published numbers); paper: Sec. III of the paper")
@click.option("--direction", default=_DEFAULTS["direction"].default, show_default=True,
              type=click.Choice(DIRECTIONS),
              help="evaluate the forward or the backward samples of GT (one report per direction)")
@click.option("--out", default=None, type=click.Path(dir_okay=False), help="write the JSON report here")
def evaluate(gt, pred, protocol, direction, out):
    """AFQ, mWAUC, mIoU (percent) with per-level WAUC, IoU, EPE, 1/3/5 px, and the standard flow's figures."""
    samples = iter_samples(gt, direction)
    bar = progress_iter(samples, f"{direction} samples", sample_count(gt, direction))
    ev = evaluate_predictions(bar, pred, protocol=protocol, direction=direction, gt=gt)
    click.echo(report_table(ev))
    if out:
        click.echo(f"report -> {write_report(report_dict(ev), out)}")


__all__ = ["evaluate", "sample_count"]
