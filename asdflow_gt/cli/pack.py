"""``asdflow-gt pack``: shards + manifest from a sample directory (or re-shard a data set)."""
from __future__ import annotations

import click

from ..dataset.shards import DEFAULT_SHARD_SIZE, pack as pack_data, parse_size
from .progress import progress_bar


@click.command("pack", short_help="Pack samples into tar shards with a manifest")
@click.argument("data", type=click.Path())
@click.option("--out", required=True, type=click.Path(file_okay=False), help="data set directory to write")
@click.option("--shard-size", default="1GB", show_default=True,
              help="largest shard in bytes (1GB = 10^9, 1GiB = 2^30); a key is never split")
def pack(data, out, shard_size):
    """Write DATA (a sample directory or a data set) as tar shards + manifest.json under --out."""
    size = parse_size(shard_size or DEFAULT_SHARD_SIZE)
    update, close = progress_bar("packing")
    try:
        m = pack_data(data, out, shard_size=size, progress=update)
    finally:
        close()
    c = m["counts"]
    click.echo(f"pack: {c['keys']} keys ({c['forward']} forward, {c['backward']} backward samples) in "
               f"{c['shards']} shards, {c['bytes']} bytes -> {out}")


__all__ = ["pack"]
