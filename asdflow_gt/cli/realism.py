"""``asdflow-gt realism``: the town's flow statistics against every KITTI ground-truth file (logic in
:mod:`asdflow_gt.stats.realism`)."""
from __future__ import annotations

import inspect
import logging

import click

from ..stats.realism import HISTOGRAMS, realism_report

__all__ = ["realism"]

_DEFAULTS = inspect.signature(realism_report).parameters


@click.command("realism", short_help="Compare the town's flow statistics with KITTI's")
@click.option("--external", required=True, type=click.Path(file_okay=False),
              help="folder of the shared external data (holding kitti/ with KITTI 2012 and 2015 ground truth)")
@click.option("--out", default="out/realism", show_default=True, type=click.Path(file_okay=False),
              help="report folder (realism.json, realism.md, fig4.png, histograms.png)")
@click.option("--sequences", default=_DEFAULTS["sequences"].default, show_default=True, type=click.IntRange(1),
              help="town sequences (seeds SEED0, SEED0 + 1, ...)")
@click.option("--frames", default=_DEFAULTS["frames"].default, show_default=True, type=click.IntRange(2),
              help="frames per sequence (frames - 1 forward samples each)")
@click.option("--seed0", default=_DEFAULTS["seed0"].default, show_default=True, type=click.IntRange(0),
              help="town seed of the first sequence")
@click.option("--jobs", default=_DEFAULTS["n_jobs"].default, show_default=True, type=click.IntRange(1),
              help="parallel workers (joblib), one sequence each; the same counts for any value")
def realism(external, out, sequences, frames, seed0, jobs):
    """Render the town (rig kitti, front camera) and write the JS divergences of its flow statistics
    to all KITTI ground truth, beside KITTI 2015 vs KITTI 2012, with Fig. 4-style plots."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    doc = realism_report(out, external=external, sequences=sequences, frames=frames, seed0=seed0, n_jobs=jobs)
    rows = doc["js_nats"]
    fmt = lambda r: ", ".join(f"{h} {r[h]:.3f}" for h in HISTOGRAMS)
    met = "all met" if all(doc["meets_targets"].values()) else \
        "not met: " + ", ".join(h for h, ok in doc["meets_targets"].items() if not ok)
    click.echo(f"{doc['samples']} samples; JS nats town vs KITTI: {fmt(rows['town_vs_kitti'])}; KITTI 2015 vs 2012: "
               f"{fmt(rows['real_2015_vs_2012'])}; targets {met}; {doc['seconds']:.0f} s -> {out}")
