"""``asdflow-gt export``: KITTI 2015 or MPI-Sintel layout, .flo files, the AmodalSynthDrive layout, or
amodal instance segmentation in COCO's format with KINS's keys."""
from __future__ import annotations

import click

from ..dataset.asd import SPLITS
from ..dataset.export import FORMATS, MISSING_RGB, export as export_data
from ..dataset.reader import count_samples
from .progress import progress_bar


@click.command("export", short_help="Export samples as KITTI, Sintel, .flo, ASD or KINS files")
@click.argument("data", type=click.Path())
@click.option("--format", "fmt", required=True, type=click.Choice(FORMATS),
              help="output layout (listed above)")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="directory to write (new, empty, or an earlier export of this format, which is replaced)")
@click.option("--split", default="train", show_default=True, type=click.Choice(SPLITS),
              help="asd: split of amsynthdrive.json that lists the sequences")
@click.option("--missing-rgb", default="error", show_default=True, type=click.Choice(MISSING_RGB),
              help="kitti, sintel, asd, kins: samples without RGB frames are an error, or get counted mid-grey placeholders")
@click.option("--polygons", is_flag=True,
              help="kins: masks as polygons (KINS's files) instead of RLE; holes are lost (the report counts the pixels)")
@click.option("--include-invisible", is_flag=True,
              help="kins: also objects with no visible pixel (in samples made with --min-visible-pixels 0), "
                   "with an empty visible mask")
def export(data, fmt, out, split, missing_rgb, polygons, include_invisible):
    """Export the forward samples of DATA (data set or sample directory) to --out.

    \b
    kitti   training/image_2/{n:06d}_10.png and _11.png (frames t, t+1),
            training/flow_occ/{n:06d}_10.png, flow_noc/... (KITTI 16-bit flow),
            index.json (n -> sample key)
    sintel  training/clean/{sequence}_{camera}/frame_{k:04d}.png (k from 1),
            training/flow/.../frame_{k:04d}.flo, occlusions/...png, invalid/...png,
            index.json
    flo     {sequence}_{camera}_{frame}.flo, one per sample
    asd     the AmodalSynthDrive layout of the paper authors' loader
    kins    training/image_2/{n:06d}.png (frame t), annotations/{split}.json
            (COCO instance format with KINS's and aistron's keys), index.json

    RAFT's KITTI and MpiSintel data sets read the kitti and sintel exports (root = --out).
    Frame t+1 is the next sample's RGB, or the sample's own rgb1 at a sequence end."""
    total = count_samples(data, "forward")
    update, close = progress_bar(f"export {fmt}")
    try:
        report = export_data(data, out, fmt, split=split, missing_rgb=missing_rgb, polygons=polygons,
                             include_invisible=include_invisible, progress=lambda n: update(n, max(total, n)))
    finally:
        close()
    click.echo(report.line())


__all__ = ["export"]
