"""``asdflow-gt render-sequence``: render a synthetic driving sequence and its ground truth."""
from __future__ import annotations

import logging
import time
from pathlib import Path

import click

from ..errors import InputError
from ..flow import FlowOptions
from ..io.exr import COMPRESSION
from ..sample import DEFAULT_COMPRESSION, DEFAULT_LAYOUT, LAYOUTS
from .progress import progress_bar
from ..schema import DIRECTION_CHOICES, NUM_LEVELS


def _resolution(value: str | None):
    if value is None:
        return None
    try:
        w, h = (int(x) for x in value.lower().split("x"))
    except ValueError:
        raise InputError(f"--resolution must look like WIDTHxHEIGHT (e.g. 960x540), got {value!r}") from None
    if not (2 <= w <= 8192 and 2 <= h <= 8192):
        raise InputError(f"--resolution must be between 2x2 and 8192x8192, got {value!r}")
    return w, h


@click.command("render-sequence", short_help="Render a town or scene file into ground-truth samples")
@click.option("--seed", type=click.IntRange(0), default=None, help="procedural town seed (default 0 unless --scene)")
@click.option("--scene", "scene_file", type=click.Path(dir_okay=False), default=None,
              help="scene file (YAML or JSON, asdflow-scene/1) instead of a generated town")
@click.option("--frames", type=click.IntRange(2), default=None, help="number of frames [default: 10, or the scene's]")
@click.option("--rig", "rig", default=None, type=click.Choice(["paper", "kitti", "kitti-stereo"]),
              help="camera rig preset: paper (four cameras, the default), kitti (KITTI's left colour camera, "
                   "1242x375, 10 Hz, named front) or kitti-stereo (kitti and KITTI's right colour camera, "
                   "front_right, 0.54 m to the right); with --scene it replaces the scene's cameras")
@click.option("--cameras", default=None, help="comma-separated camera names [default: all of the rig]")
@click.option("--resolution", default=None, help="WIDTHxHEIGHT of every camera [default: 480x270, or the scene's]")
@click.option("--out", default="out/render", show_default=True, type=click.Path(file_okay=False),
              help="sample directory (samples, {sequence}/report.json, {sequence}/pictures)")
@click.option("--capture-dir", default=None, type=click.Path(file_okay=False),
              help="also write the capture (asdflow-capture/1) here")
@click.option("--save-scene", default=None, type=click.Path(dir_okay=False),
              help="write the scene that is rendered to this YAML/JSON file")
@click.option("--direction", default="forward", show_default=True, type=click.Choice(DIRECTION_CHOICES),
              help="forward (t -> t+1), backward (t+1 -> t, {frame}.backward.*) or both samples of every pair")
@click.option("--levels", default=FlowOptions.levels, show_default=True, type=click.IntRange(2, NUM_LEVELS),
              help="number of occlusion levels: M0 (background) .. M{levels-1}; objects beyond are dropped")
@click.option("--min-visible-pixels", default=FlowOptions.min_visible_pixels, show_default=True, type=click.IntRange(0),
              help="an object with fewer visible pixels at t gets no level (listed as excluded in meta.json)")
@click.option("--compare-full-frame", is_flag=True,
              help="also render every object of frame 0 at full frame and report the comparison with its crop")
@click.option("--no-pictures", is_flag=True, help="skip the PNG pictures")
@click.option("--max-flow", type=click.FloatRange(min=0, min_open=True), default=None,
              help="colour-wheel radius in px shared by every flow panel of the pictures (default: each "
                   "panel its own)")
@click.option("--compression", default=DEFAULT_COMPRESSION, show_default=True, type=click.Choice(sorted(COMPRESSION)),
              help="lossless EXR compression of the samples (zstd: smaller and faster; zip: every OpenEXR reader)")
@click.option("--layout", default=DEFAULT_LAYOUT, show_default=True, type=click.Choice(LAYOUTS),
              help="boxed: each level in its objects' box; single: one part, every channel full frame")
@click.option("--renderer", default="pyrender", show_default=True, type=click.Choice(("pyrender", "blender")),
              help="pyrender: the built-in GL backend; blender: Cycles, the same scene with sun shadows "
                   "(needs `make blender`)")
@click.option("--samples", default=16, show_default=True, type=click.IntRange(1),
              help="--renderer blender: Cycles samples per RGB pixel (denoised)")
@click.option("--exposure", type=click.FloatRange(-8, 8), default=None,
              help="camera model, every camera: RGB exposure in stops (linear light x 2^EV)")
@click.option("--vignetting", type=click.FloatRange(0, 1), default=None,
              help="camera model, every camera: strength 0..1 of the cos^4 fall-off towards the corners")
@click.option("--noise", type=click.FloatRange(0, 0.5), default=None,
              help="camera model, every camera: sensor noise, std = NOISE * sqrt(I + 0.01) in linear light")
@click.option("--tracks", default=0, show_default=True, type=click.IntRange(0),
              help="also write this many amodal point tracks per camera ({out}/{sequence}/{camera}/tracks.npz, "
                   "queries at the first frame, the sequence's seed); 0: none")
def render_sequence(seed, scene_file, frames, rig, cameras, resolution, out, capture_dir, save_scene, direction,
                    levels, min_visible_pixels, compare_full_frame, no_pictures, compression, layout, max_flow, renderer, samples,
                    exposure, vignetting, noise, tracks):
    """Render a driving sequence (procedural town or scene file) and write its ground-truth samples."""
    from ..render.gl.capture import RenderOptions
    from ..render.scene import load_scene, save_scene as write_scene
    from ..render.sequence import render_sequence as run
    from ..render.town import town_scene

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if seed is not None and scene_file is not None:
        raise InputError("give --seed or --scene, not both")
    res = _resolution(resolution)
    cams = None
    if cameras is not None:
        cams = [c.strip() for c in cameras.split(",") if c.strip()]
        if not cams:
            raise InputError(f"--cameras needs comma-separated camera names, got {cameras!r}")
    t = time.perf_counter()
    if scene_file is not None:
        scene = load_scene(scene_file)
        if rig is not None:
            import dataclasses
            from ..render.scene.rigs import preset_cameras
            scene = dataclasses.replace(scene, rig=dataclasses.replace(
                scene.rig, cameras=preset_cameras(rig), preset=None if rig == "paper" else rig))
    else:
        size = {"width": res[0], "height": res[1]} if res else {}
        scene = town_scene(seed or 0, **({"n_frames": frames} if frames else {}), **size, rig=rig or "paper")
    rig_names = [c.name for c in scene.rig.cameras]
    for c in cams or ():
        if c not in rig_names:
            raise InputError(f"--cameras names unknown camera {c!r}; the rig has {', '.join(rig_names)}")
    try:
        model = {k: v for k, v in (("exposure_ev", exposure), ("vignetting", vignetting), ("noise", noise))
                 if v is not None}
        scene = scene.with_overrides(n_frames=frames, cameras=cams, resolution=res, camera_model=model)
    except ValueError as exc:
        raise InputError(str(exc), scene_file) from None
    seconds = {"scene": time.perf_counter() - t}
    if save_scene:
        try:
            write_scene(scene, save_scene)
        except (OSError, InputError) as exc:  # a folder that cannot be made, a file in the way, no permission
            blocker = next((q for q in Path(save_scene).parents if q.exists() and not q.is_dir()), None)
            if blocker is not None:
                why = f"{blocker} is a file, not a folder"
            elif isinstance(exc, InputError):       # the io layer's words: "cannot write here (reason)"
                why = exc.message.removeprefix("cannot write here (").removesuffix(")")
            else:
                why = exc.strerror or str(exc)
            raise InputError(f"cannot write the scene file ({why})", save_scene, param="save_scene") from None
    render_update, render_close = progress_bar(f"render {scene.name}")
    sample_update, sample_close = progress_bar("samples")
    open_bars = {"render": render_close, "samples": sample_close}

    def close(name):
        if name in open_bars:
            open_bars.pop(name)()

    def on_render(done, total):
        render_update(done, total)
        if done == total:
            close("render")
    try:
        report = run(scene, out, capture_dir=capture_dir, direction=direction,
                     flow_options=FlowOptions(levels=levels, min_visible_pixels=min_visible_pixels),
                     render_options=RenderOptions(compare_full_frame=compare_full_frame),
                     pictures=not no_pictures, extra_seconds=seconds, compression=compression, layout=layout,
                     max_flow=max_flow, renderer=renderer, samples=samples, tracks=tracks,
                     render_progress=on_render, sample_progress=sample_update)
    finally:
        close("render")
        close("samples")
    c = report["consistency"]["sequence"]
    lv = " ".join(f"{k}:{v}" for k, v in report["levels"]["objects_per_level"].items()) or "none"
    photo = c.get("photometric", {})
    click.echo(f"{scene.name}: {report['samples']} samples, {report['objects']['total']} objects, "
               f"objects per level {lv}; depth within 1e-3: {c.get('fraction_within_1e-3', 0):.4f}, "
               f"photometric warped/unwarped {photo.get('warped_mae', 0):.2f}/{photo.get('unwarped_mae', 0):.2f}; "
               f"{report['seconds']['total']:.1f} s -> {out}/{scene.name}/report.json")


__all__ = ["render_sequence"]
