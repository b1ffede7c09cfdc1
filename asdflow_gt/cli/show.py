"""``asdflow-gt show``: the picture of one sample."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from ..dataset.reader import DataSet
from ..errors import InputError
from ..sample import read_sample
from ..viz import write_picture
from ..schema import DIRECTIONS


@click.command("show", short_help="Draw a picture of a sample: frames, flow, every level")
@click.argument("target", nargs=-1, required=True)
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="PNG to write")
@click.option("--direction", default="forward", show_default=True, type=click.Choice(DIRECTIONS),
              help="with DATA KEY: which sample of the key")
@click.option("--max-flow", type=click.FloatRange(min=0, min_open=True), default=None,
              help="colour-wheel radius in px shared by every flow panel (default: each panel its own, "
                   "the 99th percentile of its |flow|)")
def show(target, out, direction, max_flow):
    """Draw SAMPLE (a .flow.exr / .meta.json path) or DATA KEY (data set or sample directory and
    {sequence}/{camera}/{frame}) to --out: frames, standard flow, every level, composite, visibility."""
    if len(target) == 1 and (Path(target[0]).is_dir() or Path(target[0]).suffix == ".tar"):
        keys = DataSet(target[0]).keys
        raise InputError(f"a data set needs a KEY: show DATA KEY (its first key: {keys[0] if keys else 'none'})",
                         target[0])
    if len(target) == 1:
        sample = read_sample(target[0])
    elif len(target) == 2:
        samples = DataSet(target[0]).get(target[1], direction)
        if not samples:
            raise InputError(f"key {target[1]!r} has no {direction} sample", target[0])
        sample = samples[0]
        if sample.direction == "backward" or sample.rgb1 is None:
            # both frames, as FlowPairs pairs them: a forward sample's t+1 is the next key's
            # rgb.png; a backward one's are t+1 (its pixels) and t
            from ..dataset.pairs import FlowPairs
            try:
                pairs = FlowPairs(target[0], sample.direction)
                item = pairs[pairs.keys.index(target[1])]
                sample = dataclasses.replace(sample, rgb=item["img1"], rgb1=item["img2"])
            except InputError:
                pass                                  # no RGB: the picture has only what the sample has
    else:
        raise click.UsageError("give SAMPLE_FILE or DATA KEY")
    path = write_picture(sample, Path(out), max_flow=max_flow)
    click.echo(f"show {sample.key} ({sample.direction}, levels {sample.levels}) -> {path}")


__all__ = ["show"]
