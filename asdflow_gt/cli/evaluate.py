"""``asdflow-gt evaluate``: AFQ of a prediction directory against a ground-truth data set
(``--task afq``), COCO results against a kins export (``--task amodal-segm``), point tracks
against a point-tracks folder (``--task tracks``), or scene flow against a kitti-sceneflow export
(``--task sceneflow``)."""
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
#: what evaluate scores: amodal flow (AFQ), amodal instance segmentation (COCO AP), point tracks (TAP-Vid),
#: scene flow (KITTI 2015)
TASKS = ("afq", "amodal-segm", "tracks", "sceneflow")
#: the options that belong to one task only
TASK_OPTIONS = {"afq": ("protocol", "direction"), "amodal-segm": ("split",), "tracks": ("query",), "sceneflow": ()}


def sample_count(data, direction: str) -> int | None:
    """Length of the progress bar: cheap for a directory (file names or the manifest), else unknown."""
    return count_samples(data, direction) if Path(data).is_dir() else None


@click.command("evaluate", short_help="Score predictions against ground truth (AFQ, mIoU, amodal AP)")
@click.option("--task", default="afq", show_default=True, type=click.Choice(TASKS),
              help="afq: amodal flow against samples; amodal-segm: COCO results against a kins export (AP); "
                   "tracks: point tracks against a point-tracks folder (TAP-Vid metrics); sceneflow: KITTI's "
                   "D1, D2, Fl, SF against a kitti-sceneflow export")
@click.option("--gt", "gt", required=True, type=click.Path(),
              help="ground truth: a data set (sample directory or shards); amodal-segm: a kins export folder; "
                   "tracks: a point-tracks output folder; sceneflow: a kitti-sceneflow export")
@click.option("--pred", required=True, type=click.Path(),
              help="prediction directory ({sequence}/{camera}/{frame}.flow.exr; .backward.flow.exr for backward); "
                   "amodal-segm: a COCO results JSON file; tracks: a folder of {sequence}/{camera}.npz or "
                   "{sequence}_{camera}.npz, or one .npz with {sequence}/{camera}/points and .../occluded; sceneflow: "
                   "a folder of disp_0/, disp_1/, flow/ (and disp_0_M{k}/, ... per level) in KITTI's PNGs")
@click.option("--split", default=None,
              help="amodal-segm: the split of the kins export (annotations/{split}.json; needed where there are several)")
@click.option("--protocol", default=_DEFAULTS["protocol"].default, show_default=True,
              type=click.Choice(PROTOCOLS),
              help="reference: the authors' evaluation code (published numbers); paper: Sec. III of the paper")
@click.option("--direction", default=_DEFAULTS["direction"].default, show_default=True,
              type=click.Choice(DIRECTIONS),
              help="evaluate the forward or the backward samples of GT (one report per direction)")
@click.option("--query", default="first", show_default=True, type=click.Choice(("first", "strided")),
              help="tracks: TAP-Vid's query sampling (first visible frame, or every 5th frame where visible)")
@click.option("--out", default=None, type=click.Path(dir_okay=False), help="write the JSON report here")
def evaluate(task, gt, pred, split, protocol, direction, query, out):
    """AFQ, mWAUC, mIoU (percent) with per-level WAUC, IoU, EPE, 1/3/5 px, and the standard flow's figures;
    --task amodal-segm: COCO AP, AP50, AP75 and AP by occlusion rate on the amodal and the visible masks;
    --task tracks: TAP-Vid's average Jaccard, position and occlusion accuracy, and the amodal position accuracy;
    --task sceneflow: KITTI 2015's D1, D2, Fl and SF outlier rates, and the same per level on its hidden pixels."""
    ctx = click.get_current_context()
    others = [n for t, names in TASK_OPTIONS.items() if t != task for n in names]
    given = [f"--{n}" for n in others if ctx.get_parameter_source(n) == ParameterSource.COMMANDLINE]
    if given:
        raise click.UsageError(f"{', '.join(given)} does not apply to --task {task}")
    if task == "amodal-segm":
        return _amodal_segm(gt, pred, split, out)
    if task == "tracks":
        return _tracks(gt, pred, query, out)
    if task == "sceneflow":
        return _sceneflow(gt, pred, out)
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


def _tracks(gt, pred, query, out):
    from ..eval.tracks import evaluate_tracks, tracks_table, write_tracks_report
    report = evaluate_tracks(gt, pred, query=query)
    click.echo(tracks_table(report))
    if out:
        click.echo(f"report -> {write_tracks_report(report, out)}")


def _sceneflow(gt, pred, out):
    from ..eval.sceneflow import evaluate_sceneflow, sceneflow_table
    from ..io.jsonio import write_json
    report = evaluate_sceneflow(gt, pred)
    click.echo(sceneflow_table(report))
    if out:
        click.echo(f"report -> {write_json(Path(out), report)}")


__all__ = ["evaluate", "sample_count"]
