"""``asdflow-gt build-split``: regenerate a split's data set (resumable, parallel, distributed)."""
from __future__ import annotations

import inspect
import logging

import click

from ..splits import build_split as run_split, load_split
from .progress import progress_bar

__all__ = ["build_split"]

_DEFAULTS = inspect.signature(run_split).parameters


@click.command("build-split", short_help="Build a split's data set from its YAML definition")
@click.argument("split", type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False), help="data set directory")
@click.option("--jobs", default=_DEFAULTS["jobs"].default, show_default=True, type=click.IntRange(1),
              help="parallel sequences")
@click.option("--scheduler", default=None, help="address of a running dask.distributed scheduler")
@click.option("--cluster", default=None, type=click.Choice(["local"]),
              help="start a dask LocalCluster with --jobs workers")
@click.option("--sequences", "only", default=None,
              help="only these sequence indices (e.g. 0,3,7); the split manifest is then not written")
@click.option("-q", "--quiet", is_flag=True, help="no line per finished sequence")
def build_split(split, out, jobs, scheduler, cluster, only, quiet):
    """Build the data set of SPLIT (a pipelines/splits/*.yaml file) under --out."""
    if scheduler and cluster:
        raise click.UsageError("give --scheduler or --cluster, not both")
    import sys
    # on a terminal a line starts by clearing the progress bar's line (the bar is drawn again after it)
    logging.basicConfig(level=logging.WARNING if quiet else logging.INFO,
                        format=("\r\x1b[K" if sys.stderr.isatty() else "") + "%(message)s")
    logging.getLogger("OpenGL").setLevel(logging.WARNING)     # not "No OpenGL_accelerate module loaded"
    if cluster or scheduler:
        # dask.distributed's own start-up chatter (scheduler, workers, plugins): its warnings only
        from ..extras import require
        dask = require("dask")
        dask.config.set({"logging.distributed": "error"})
    cfg = load_split(split)
    indices = None
    if only:
        try:
            indices = [int(x) for x in only.split(",")]
        except ValueError:
            raise click.UsageError(f"--sequences takes comma-separated indices, got {only!r}") from None
        bad = [i for i in indices if not 0 <= i < cfg.sequences]
        if bad:
            raise click.UsageError(f"--sequences {bad} outside 0..{cfg.sequences - 1}")
    update, close = progress_bar(f"{cfg.name}: sequences")
    try:
        summary = run_split(cfg, out, jobs=jobs, scheduler=scheduler, cluster=cluster, progress=update,
                            only=indices)
    finally:
        close()
    click.echo(f"{cfg.name}: {summary.line()} -> {out}")


__all__ = ["build_split"]
