"""``asdflow-gt evaluate``: AFQ of a prediction directory against a ground-truth data set
(``--task afq``), or COCO results against a kins export (``--task amodal-segm``)."""
from __future__ import annotations

import inspect
from pathlib import Path

import click
from click.core import ParameterSource

from ..dataset import iter_samples
from ..dataset.reader import count_samples
from ..errors import require_file
from ..eval.afq import PROTOCOLS
from ..schema import DIRECTIONS
from ..eval.report import evaluate_predictions, report_dict, report_table, write_report
from .progress import progress_iter

__all__ = ["evaluate", "sample_count"]

_DEFAULTS = inspect.signature(evaluate_predictions).parameters
#: what evaluate scores: amodal flow (AFQ) or amodal instance segmentation (COCO AP)
TASKS = ("afq", "amodal-segm")


def sample_count(data, direction: str) -> int | None:
    """Length of the progress bar: cheap for a directory (file names or the manifest), else unknown."""
    return count_samples(data, direction) if Path(data).is_dir() else None


@click.command("evaluate", short_help="Score predictions against ground truth (AFQ, mIoU, amodal AP)")
@click.option("--task", default="afq", show_default=True, type=click.Choice(TASKS),
              help="afq: amodal flow against samples; amodal-segm: COCO results against a kins export (AP)")
@click.option("--gt", "gt", required=True, type=click.Path(),
              help="ground truth: a data set (sample directory or shards); amodal-segm: a kins export folder")
@click.option("--pred", required=True, type=click.Path(),
              help="prediction directory ({sequence}/{camera}/{frame}.flow.exr; .backward.flow.exr for backward); "
                   "amodal-segm: a COCO results JSON file")
@click.option("--split", default=None,
              help="amodal-segm: the split of the kins export (annotations/{split}.json; needed where there are several)")
@click.option("--protocol", default=_DEFAULTS["protocol"].default, show_default=True,
              type=click.Choice(PROTOCOLS),
              help="reference: the authors' evaluation code (published numbers); paper: Sec. III of the paper")
@click.option("--direction", default=_DEFAULTS["direction"].default, show_default=True,
              type=click.Choice(DIRECTIONS),
              help="evaluate the forward or the backward samples of GT (one report per direction)")
@click.option("--out", default=None, type=click.Path(dir_okay=False), help="write the JSON report here")
def evaluate(task, gt, pred, split, protocol, direction, out):
    """AFQ, mWAUC, mIoU (percent) with per-level WAUC, IoU, EPE, 1/3/5 px, and the standard flow's figures;
    --task amodal-segm: COCO AP, AP50, AP75 and AP by occlusion rate on the amodal and the visible masks."""
    ctx = click.get_current_context()
    given = [f"--{n}" for n in (("protocol", "direction") if task == "amodal-segm" else ("split",))
             if ctx.get_parameter_source(n) == ParameterSource.COMMANDLINE]
    if given:
        raise click.UsageError(f"{', '.join(given)} does not apply to --task {task}")
    if task == "amodal-segm":
        return _amodal_segm(gt, pred, split, out)
    samples = iter_samples(gt, direction)
    bar = progress_iter(samples, f"{direction} samples", sample_count(gt, direction))
    ev = evaluate_predictions(bar, pred, protocol=protocol, direction=direction, gt=gt)
    click.echo(report_table(ev))
    if out:
        click.echo(f"report -> {write_report(report_dict(ev), out)}")


def _amodal_segm(gt, pred, split, out):
    from ..eval.amodal_segm import amodal_segm_table, evaluate_amodal_segm, write_amodal_segm_report
    report = evaluate_amodal_segm(gt, require_file(pred), split=split)
    click.echo(amodal_segm_table(report))
    if out:
        click.echo(f"report -> {write_amodal_segm_report(report, out)}")


__all__ = ["evaluate", "sample_count"]
