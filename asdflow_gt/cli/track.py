"""``asdflow-gt track``: Modal-MaskProp vs Amodal-MaskProp panoptic tracking on sample data."""
from __future__ import annotations

import re
from pathlib import Path

import click

from ..dataset import iter_samples
from ..errors import InputError
from ..dataset.reader import count_samples
from ..tracking.degrade import DegradeOptions
from ..tracking.run import NoSamplesToTrack, TrackOptions, track_samples, write_report
from .progress import progress_bar

__all__ = ["track"]


@click.command("track", short_help="Track objects by mask propagation (modal vs amodal)")
@click.argument("data", type=click.Path())
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="report JSON to write")
@click.option("--degrade", is_flag=True, help="degrade the ground-truth masks (erosion/dilation, drops, spurious)")
@click.option("--seed", default=TrackOptions.seed, show_default=True, type=click.IntRange(0),
              help="seed of the degradation")
@click.option("--p-drop", default=DegradeOptions.p_drop, show_default=True, type=click.FloatRange(0, 1),
              help="with --degrade: probability a detection is dropped")
@click.option("--spurious-rate", default=DegradeOptions.spurious_rate, show_default=True,
              type=click.FloatRange(0, 100), help="with --degrade: mean spurious detections per frame")
@click.option("--max-radius", default=DegradeOptions.max_radius, show_default=True, type=click.IntRange(0, 64),
              help="with --degrade: erosion/dilation radius drawn from -R..R pixels")
@click.option("--min-iou", default=TrackOptions.min_iou, show_default=True, type=click.FloatRange(0, 1, max_open=True),
              help="tracker: a propagated mask matches a detection when IoU > this")
@click.option("--max-age", default=TrackOptions.max_age, show_default=True, type=click.IntRange(0),
              help="tracker: frames an unmatched track coasts before it ends")
@click.option("--min-pixels", default=TrackOptions.min_pixels, show_default=True, type=click.IntRange(1),
              help="metrics: smaller segments are not scored (the devkit's min_points)")
@click.option("--pictures", default=None, type=click.Path(file_okay=False),
              help="directory for one PNG per sequence and camera (frames x [rgb, GT, modal, amodal] ids)")
def track(data, out, degrade, seed, p_drop, spurious_rate, max_radius, min_iou, max_age, min_pixels, pictures):
    """Track the objects of DATA (a sample directory, shard data set, split or one .tar) by mask
    propagation with the standard flow (modal) and with the amodal layers (amodal); write PQ, TQ
    and PAT (percent) to --out."""
    ctx = click.get_current_context()
    given = [f"--{n.replace('_', '-')}" for n in ("p_drop", "spurious_rate", "max_radius")
             if ctx.get_parameter_source(n) is click.core.ParameterSource.COMMANDLINE]
    if given and not degrade:
        raise click.UsageError(f"{', '.join(given)}: only with --degrade")
    deg = DegradeOptions(p_drop=p_drop, spurious_rate=spurious_rate, max_radius=max_radius) if degrade else None
    opts = TrackOptions(min_iou=min_iou, max_age=max_age, min_pixels=min_pixels, degrade=deg, seed=seed)
    # the total from the manifest (shard data set) or the file names (sample directory); a lone
    # .tar would have to be read twice to count it, so it runs without a bar
    total = count_samples(data) if Path(data).is_dir() else 0
    update, close = progress_bar("frames")
    try:
        report = track_samples(iter_samples(data), options=opts, pictures=pictures,
                               progress=(lambda n: update(n, total)) if total else None)
    except NoSamplesToTrack:
        from ..dataset.reader import no_samples_error
        raise no_samples_error(data, "forward", "no forward samples to track", param=None,
                               reads="track reads forward samples only") from None
    except InputError as exc:
        # a problem of one sample (a gap, an unknown instance) names its key: say in which data
        if exc.path is not None and re.fullmatch(r"[^/]+/[^/]+/[^/]+", exc.path) and not Path(exc.path).exists():
            raise InputError(exc.message, f"{data}:{exc.path}", param=exc.param) from None
        if exc.path is None:
            raise InputError(exc.message, data, param=exc.param) from None
        raise
    finally:
        close()
    write_report(report, out)
    line = " | ".join(f"{m}: PQ {report[m]['PQ']:.2f} TQ {report[m]['TQ']:.2f} PAT {report[m]['PAT']:.2f}"
                      for m in ("modal", "amodal"))
    click.echo(f"{report['frames']} frames, {len(report['scenes'])} sequence/cameras; {line} -> {out}")


__all__ = ["track"]
