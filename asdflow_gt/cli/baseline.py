"""``asdflow-gt baseline``: the paper's non-learned baselines, and the static-world scene-flow
baseline, written as predictions."""
from __future__ import annotations

import inspect

import click

from ..dataset import iter_samples
from ..eval.baselines import METHODS, run_baseline
from ..schema import DIRECTIONS
from .evaluate import sample_count
from .progress import progress_iter

__all__ = ["baseline"]

_DEFAULTS = inspect.signature(run_baseline).parameters


#: the scene-flow baseline (its --data is a kitti-sceneflow export)
SCENE_FLOW_METHODS = ("static-world",)


@click.command("baseline", short_help="Non-learned baselines as predictions (flow, scene flow)")
@click.argument("method", type=click.Choice(METHODS + SCENE_FLOW_METHODS))
@click.option("--data", required=True, type=click.Path(),
              help="ground-truth data set (standard flow and masks); static-world: a kitti-sceneflow export")
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="prediction directory to write (new, empty, or an earlier baseline output, which is replaced)")
@click.option("--masks", default="gt", show_default=True,
              help="'gt' (ground-truth masks) or a prediction-format directory with M{n}.mask channels")
@click.option("--direction", default=_DEFAULTS["direction"].default, show_default=True,
              type=click.Choice(DIRECTIONS),
              help="which samples of DATA (backward ones are written as {frame}.backward.flow.exr)")
def baseline(method, data, out, masks, direction):
    """Fill each object's occluded region from its visible standard flow (METHOD: mean | near-boundary);
    static-world: scene flow of the true depth at t moved by the ego-motion alone, every level."""
    if method in SCENE_FLOW_METHODS:
        ctx = click.get_current_context()
        from click.core import ParameterSource
        given = [f"--{n}" for n in ("masks", "direction") if ctx.get_parameter_source(n) == ParameterSource.COMMANDLINE]
        if given:
            raise click.UsageError(f"{', '.join(given)} does not apply to static-world")
        from ..eval.sceneflow import static_world_baseline
        counts = static_world_baseline(data, out)
        click.echo(f"baseline static-world: {counts['pairs']} pairs, full and M0..M{counts['levels'] - 1} -> {out}")
        return
    samples = iter_samples(data, direction)
    bar = progress_iter(samples, f"{direction} samples", sample_count(data, direction))
    summary = run_baseline(bar, out, method, masks_root=None if masks == "gt" else masks,
                           direction=direction, data=data)
    click.echo(f"{summary.line()} -> {out}")


__all__ = ["baseline"]
