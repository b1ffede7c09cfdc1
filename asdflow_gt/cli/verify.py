"""``asdflow-gt verify``: sha256, decoding and sample-spec invariants of a data set."""
from __future__ import annotations

import json

import click

from ..dataset.verify import report_dict, verify as verify_data
from . import step_words
from .progress import progress_bar


@click.command("verify", short_help="Check a data set, shard or samples (exit 1 if bad)")
@click.argument("data", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="print the report as JSON instead of lines")
def verify(data, as_json):
    """Check DATA (a data set, a shard .tar or a sample directory); exit 1 naming every bad shard/sample."""
    update, close = progress_bar("verifying")
    try:
        report = verify_data(data, progress=update)
    finally:
        close()
    if as_json:
        click.echo(json.dumps(report_dict(report), indent=1, sort_keys=True))
    else:
        for p in report.problems:
            click.echo(p.line(step_words))
        click.echo(report.summary())
    if not report.ok:
        click.get_current_context().exit(1)


__all__ = ["verify"]
