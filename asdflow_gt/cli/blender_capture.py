"""``asdflow-gt blender-capture``: a capture (asdflow-capture/1) from an animated ``.blend``."""
from __future__ import annotations

import click

from ..errors import InputError
from .progress import progress_bar
from .render_sequence import _resolution


@click.command("blender-capture", short_help="Render an animated .blend into a capture with Cycles")
@click.argument("scene", type=click.Path(dir_okay=True))
@click.option("--out", required=True, type=click.Path(), help="capture folder to write (replaced as a whole)")
@click.option("--cameras", default=None, help="comma-separated camera object names [default: every camera]")
@click.option("--frames", default=None, help="A:B, first and last Blender frame, both included "
                                             "[default: the scene's frame range]")
@click.option("--resolution", default=None, help="WIDTHxHEIGHT [default: the scene's, times its percentage]")
@click.option("--samples", default=16, show_default=True, type=click.IntRange(0),
              help="Cycles samples of the RGB render, denoised (0: no rgb.png)")
def blender_capture(scene, out, cameras, frames, resolution, samples):
    """Render SCENE (an animated .blend) with Cycles into a capture for `from-capture`.

    Traffic participants are the objects with a custom property asdflow_class (a class name of the
    table, e.g. car, person) and their child meshes without one; every other visible mesh is static
    background. Needs Blender's environment (`make blender`)."""
    from ..blender import blender_capture as run, parse_frames

    cams = None
    if cameras is not None:
        cams = [c.strip() for c in cameras.split(",") if c.strip()]
        if not cams:
            raise InputError(f"--cameras needs comma-separated camera names, got {cameras!r}")
    update, close = progress_bar("blender")
    try:
        report = run(scene, out, cameras=cams, frames=parse_frames(frames), resolution=_resolution(resolution),
                     samples=samples, progress=update)
    finally:
        close()
    flow = report["standard_flow_vs_vector_pass"]["worst_within_1e-3"]
    depth = report["depth_vs_depth_pass"]["worst_within_1e-4_relative"]
    per = report["seconds_per_camera_frame"]["capture_total"]
    click.echo(f"{out}: standard flow within 1e-3 px of Blender's Vector pass on "
               f"{'-' if flow is None else f'{flow:.4f}'} of interior pixels (worst pair), depth within 1e-4 of its "
               f"Depth pass on {'-' if depth is None else f'{depth:.4f}'}; {per:.2f} s per camera-frame -> "
               f"{out}/blender_report.json")


__all__ = ["blender_capture"]
