"""``asdflow-gt evaluate``: AFQ of a prediction directory against a ground-truth data set."""
from __future__ import annotations

import sys

import click

from ..dataset import iter_samples
from ..eval.afq import PROTOCOLS
from ..eval.report import evaluate_predictions, report_dict, report_table, write_report


@click.command("evaluate")
@click.option("--gt", "gt", required=True, type=click.Path(), help="ground-truth data set (sample directory or shards)")
@click.option("--pred", required=True, type=click.Path(), help="prediction directory ({sequence}/{camera}/{frame}.flow.exr)")
@click.option("--protocol", default="reference", show_default=True, type=click.Choice(PROTOCOLS),
              help="reference: the authors' evaluation code (published numbers); paper: Sec. III of the paper")
@click.option("--out", default=None, type=click.Path(dir_okay=False), help="write the JSON report here")
def evaluate(gt, pred, protocol, out):
    """AFQ, mWAUC, mIoU (percent) with per-level WAUC, IoU, EPE, 1/3/5 px, and the standard flow's figures."""
    with click.progressbar(iter_samples(gt), label="samples", file=sys.stderr) as samples:
        ev = evaluate_predictions(samples, pred, protocol=protocol)
    click.echo(report_table(ev))
    if out:
        click.echo(f"report -> {write_report(report_dict(ev), out)}")
