"""``asdflow-gt export``: KITTI PNG, .flo or the AmodalSynthDrive layout."""
from __future__ import annotations

import click

from ..dataset.asd import SPLITS
from ..dataset.export import FORMATS, export as export_data
from ..dataset.reader import count_samples
from .progress import progress_bar


@click.command("export")
@click.argument("data", type=click.Path())
@click.option("--format", "fmt", required=True, type=click.Choice(FORMATS), help="output format")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="directory to write (new or empty)")
@click.option("--split", default="train", show_default=True, type=click.Choice(SPLITS),
              help="asd: split of amsynthdrive.json that lists the sequences")
@click.option("--missing-rgb", default="error", show_default=True, type=click.Choice(["error", "grey"]),
              help="asd: samples without RGB frames are an error, or get counted mid-grey placeholders")
def export(data, fmt, out, split, missing_rgb):
    """Export the forward samples of DATA (data set or sample directory) to --out."""
    total = count_samples(data, "forward")
    update, close = progress_bar(f"export {fmt}")
    try:
        report = export_data(data, out, fmt, split=split, missing_rgb=missing_rgb,
                             progress=lambda n: update(n, max(total, n)))
    finally:
        close()
    click.echo(report.line())


__all__ = ["export"]
