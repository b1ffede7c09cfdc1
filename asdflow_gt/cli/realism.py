"""``asdflow-gt realism``: the town's flow statistics against every KITTI ground-truth file (logic in
:mod:`asdflow_gt.stats.realism`)."""
from __future__ import annotations

import inspect
import logging

import click

from ..errors import InputError
from ..stats.realism import HISTOGRAMS, parse_seeds, realism_report

__all__ = ["realism"]

_DEFAULTS = inspect.signature(realism_report).parameters


@click.command("realism", short_help="Compare the town's flow statistics with KITTI's")
@click.option("--external", required=True, type=click.Path(file_okay=False),
              help="folder of the shared external data (holding kitti/ with KITTI 2012 and 2015 ground truth)")
@click.option("--out", default="out/realism", show_default=True, type=click.Path(file_okay=False),
              help="report folder (realism.json, realism.md, fig4.png, histograms.png)")
@click.option("--seeds", default=None, metavar="A:B",
              help="town seeds A .. B-1, one sequence each (instead of --sequences and --seed0)")
@click.option("--sequences", default=None, type=click.IntRange(1),
              help=f"town sequences, seeds SEED0, SEED0 + 1, ... [default: {_DEFAULTS['sequences'].default}]")
@click.option("--frames", default=_DEFAULTS["frames"].default, show_default=True, type=click.IntRange(2),
              help="frames per sequence (frames - 1 forward samples each)")
@click.option("--seed0", default=None, type=click.IntRange(0),
              help=f"town seed of the first sequence [default: {_DEFAULTS['seed0'].default}]")
@click.option("--jobs", default=_DEFAULTS["n_jobs"].default, show_default=True, type=click.IntRange(1),
              help="parallel workers (joblib), one sequence each; the same counts for any value")
@click.option("--images/--no-images", default=_DEFAULTS["images"].default, show_default=True,
              help="also compare the first frames' RGB with KITTI's pictures (renders RGB of one frame per sequence)")
def realism(external, out, seeds, sequences, frames, seed0, jobs, images):
    """Render the town (rig kitti, front camera) and write the JS divergences of its flow statistics,
    kept where KITTI's lidar could measure (sensor-matched) and dense, to all KITTI ground truth,
    beside KITTI 2015 vs KITTI 2012, with Fig. 4-style plots and the image statistics."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if seeds is not None and (sequences is not None or seed0 is not None):
        raise InputError("give either --seeds or --sequences/--seed0, not both", param="--seeds")
    if seeds is not None:
        chosen = parse_seeds(seeds)
    else:
        first = _DEFAULTS["seed0"].default if seed0 is None else seed0
        chosen = range(first, first + (_DEFAULTS["sequences"].default if sequences is None else sequences))
    doc = realism_report(out, external=external, seeds=chosen, frames=frames, n_jobs=jobs, images=images)
    rows = doc["js_nats"]
    fmt = lambda r: ", ".join(f"{h} {r[h]:.3f}" for h in HISTOGRAMS)
    met = "all met" if all(doc["meets_targets"].values()) else \
        "not met: " + ", ".join(h for h, ok in doc["meets_targets"].items() if not ok)
    click.echo(f"{doc['samples']} samples; JS nats town (sensor-matched) vs KITTI: {fmt(rows['town_vs_kitti'])}; KITTI 2015 vs 2012: "
               f"{fmt(rows['real_2015_vs_2012'])}; targets {met}; {doc['seconds']:.0f} s -> {out}")
