"""``asdflow-gt stats``: KITTI-comparison statistics of a data set (logic in :mod:`asdflow_gt.stats`)."""
from __future__ import annotations

import inspect

import click

from ..stats import run_stats
from .progress import progress_iter
from ..schema import DIRECTION_CHOICES

__all__ = ["stats"]

_DEFAULTS = inspect.signature(run_stats).parameters


@click.command("stats", short_help="Flow and occlusion statistics of data (vs KITTI)")
@click.argument("data", type=click.Path())
@click.option("--kitti", "kitti", default=None, type=click.Path(),
              help="KITTI flow ground truth: a folder of flow PNGs or one holding flow_occ/")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="report folder to write")
@click.option("--direction", default=_DEFAULTS["direction"].default, show_default=True,
              type=click.Choice(DIRECTION_CHOICES), help="which samples of DATA to count")
@click.option("--jobs", default=_DEFAULTS["n_jobs"].default, show_default=True, type=click.IntRange(1),
              help="parallel workers (joblib); partial histograms are merged exactly")
def stats(data, kitti, out, direction, jobs):
    """Histograms of DATA's flow (direction, du/dx, du/dy, magnitude; standard and amodal layers),
    occlusion structure and distances to KITTI: writes OUT/stats.json and PNG plots."""
    doc = run_stats(data, out, kitti=kitti, direction=direction, n_jobs=jobs,
                    progress=lambda label, items: progress_iter(items, label))
    full = doc["sources"]["full"]
    line = f"{doc['occlusion']['samples']} samples, {full['pixels']} valid pixels"
    if doc["distances_to_kitti"]:
        k = doc["sources"]["kitti"]
        d = doc["distances_to_kitti"]["full"]
        line += (f"; {len(doc['kitti_files'])} KITTI files, {k['pixels']} valid pixels; standard flow vs KITTI: "
                 + ", ".join(f"{h} JS {v['js']:.3f} nats W1 {v['wasserstein']:.3g}"
                             for h, v in d.items() if v))
    click.echo(f"{line} -> {out}")


__all__ = ["stats"]
