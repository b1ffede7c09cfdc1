"""One rendered sequence end to end: scene -> capture -> samples, report and pictures.

``render_sequence`` renders the scene (:func:`.gl.capture.render_capture`), runs the core pipeline on
the in-memory capture in the same process (:func:`asdflow_gt.pipeline.run_capture`), optionally
writes the capture (``asdflow-capture/1``), checks the flow against the renderings
(:mod:`.consistency`) and writes, under ``{out}/{sequence}/``:

* ``report.json``: seconds per stage, objects, levels, render statistics, consistency figures;
* ``pictures/``: per camera one picture of the first frame's passes and one of its first sample
  (``{camera}_000000_flow.png``; ``{camera}_000001_backward_flow.png`` with ``direction='backward'``).

With ``tracks=N`` (N > 0) every camera also gets N amodal point tracks of the same capture
(:func:`asdflow_gt.points.point_tracks`, seed = the scene's seed or 0, queries at the first
frame) in ``{out}/{sequence}/{camera}/tracks.npz``, beside its samples.

Levels and consistency figures are those of the forward samples, or of the backward samples
where only those are made.

The samples themselves are under ``{out}/{sequence}/{camera}/`` (the sample format's layout).
"""
from __future__ import annotations

import logging
import shutil
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..capture import write_capture
from ..capture.writer import check_capture_target
from ..errors import InputError
from ..flow import FlowOptions
from ..io import (check_output_dir, check_replaceable, check_writable, first_missing, make_folder, swap_folder,
                  write_marker, write_png)
from ..io.jsonio import write_json
from ..pipeline import run_capture
from ..points import TRACKS_FILE, point_tracks, write_tracks
from ..sample import DEFAULT_COMPRESSION, DEFAULT_LAYOUT, EXTENSIONS, read_sample
from ..viz import frame_picture, write_picture
from .gl.backend import gl_info
from .gl.capture import RenderOptions, render_capture
from .finish import CAMERA_MODEL_KEYS, has_camera_model
from .consistency import sequence_consistency
from .scene import CLASS_IDS, Scene
from .scene.files import scene_hash

log = logging.getLogger(__name__)

__all__ = ["RENDERERS", "render_sequence"]

#: the renderers of :func:`render_sequence`
RENDERERS = ("pyrender", "blender")


@dataclass(frozen=True)
class _Job:
    """The keyword arguments of one :func:`render_sequence` run."""
    capture_dir: object
    direction: str
    flow_options: FlowOptions
    render_options: RenderOptions
    pictures: bool
    render_progress: object
    sample_progress: object
    extra_seconds: dict | None
    compression: str = DEFAULT_COMPRESSION
    layout: str = DEFAULT_LAYOUT
    max_flow: float | None = None
    renderer: str = "pyrender"
    samples: int = 16
    tracks: int = 0

    @property
    def checked(self) -> str:
        """The direction whose samples are checked: forward unless only backward ones are made."""
        return "backward" if self.direction == "backward" else "forward"


def render_sequence(scene: Scene, out, *, capture_dir=None, direction: str = "forward",
                    flow_options: FlowOptions = FlowOptions(), render_options: RenderOptions = RenderOptions(),
                    pictures: bool = True, render_progress=None, sample_progress=None,
                    extra_seconds: dict | None = None, compression: str = DEFAULT_COMPRESSION,
                    layout: str = DEFAULT_LAYOUT, max_flow: float | None = None, renderer: str = "pyrender",
                    samples: int = 16, tracks: int = 0) -> dict:
    """Render ``scene``, write its samples under ``out`` and its report; returns the report dict.

    ``renderer``: ``'pyrender'`` (the built-in GL backend) or ``'blender'`` (Cycles in Blender's own
    environment, see :mod:`asdflow_gt.blender.town`: the same geometry and poses, with sun shadows;
    ``samples`` Cycles samples per RGB pixel, denoised).

    ``tracks``: N > 0 writes N point tracks per camera, ``{out}/{sequence}/{camera}/tracks.npz``
    (see the module doc); 0, the default, none.

    ``{out}/{sequence}`` is written in full to ``{out}/.{sequence}.partial`` first, then renamed,
    replacing the folder of an earlier run as a whole: a failed run leaves nothing behind, and no
    sample of an earlier, longer or other-camera run stays beside the new report. Folders the run
    had to create for ``out`` are removed again when it fails."""
    if renderer not in RENDERERS:
        raise ValueError(f"renderer must be one of {', '.join(RENDERERS)}, got {renderer!r}")
    if not isinstance(tracks, int) or isinstance(tracks, bool) or tracks < 0:
        raise ValueError(f"tracks must be an integer >= 0, got {tracks!r}")
    job = _Job(capture_dir, direction, flow_options, render_options, pictures, render_progress,
               sample_progress, extra_seconds, compression, layout, max_flow, renderer, samples, tracks)
    out = check_output_dir(out, "sample folder")
    final, stage = out / scene.name, out / f".{scene.name}.partial"
    if capture_dir is not None:
        _check_apart(Path(capture_dir), out, final, stage)
        check_capture_target(capture_dir)    # before rendering: a folder of someone else's files is refused
        check_writable(capture_dir, "capture folder")                # and one that cannot be written
    check_replaceable(final, SEQUENCE_KIND, _sequence_layout, "sequence folder",
                      "an earlier render of this sequence")      # before rendering, like the capture folder
    created = first_missing(out)             # removed again if the run fails
    if stage.exists():
        shutil.rmtree(stage)
    make_folder(stage, out)                  # a place that may not be written: one line, before rendering
    try:
        report = _render_sequence(scene, stage, job)
        write_marker(stage / scene.name, SEQUENCE_KIND)
        check_replaceable(final, SEQUENCE_KIND, _sequence_layout, "sequence folder",
                          "an earlier render of this sequence")
        swap_folder(stage / scene.name, final)
        stage.rmdir()
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if created is not None:
            shutil.rmtree(created, ignore_errors=True)
        raise
    return report


#: the kind of output a rendered sequence folder is (its ``.asdflow-output`` marker)
SEQUENCE_KIND = "rendered sequence"


def _sequence_layout(folder: Path) -> list[str]:
    """What a sequence folder written before the marker existed does not account for: anything
    but ``report.json``, ``pictures/`` and camera folders of sample files."""
    def ours(p: Path) -> bool:
        if p.name in ("report.json", "pictures"):
            return True
        return p.is_dir() and not p.is_symlink() and all(
            q.is_file() and q.parent == p and (q.name == TRACKS_FILE or q.name.split(".", 1)[-1] in EXTENSIONS)
            for q in p.rglob("*"))
    return [p.name for p in sorted(folder.iterdir()) if not ours(p)]


def _check_apart(capture_dir: Path, out: Path, final: Path, stage: Path) -> None:
    """The capture folder must not hold the sample folder, nor lie in the sequence folder (or its
    staging folder): each is replaced as a whole when written, and the other with it."""
    cap = capture_dir.resolve()
    inside = lambda a, b: a == b or b in a.parents          # a within b
    if inside(out.resolve(), cap):
        raise InputError(f"holds the sample folder {out}; the capture is written as a whole folder, "
                         f"which would replace it: give them separate folders", capture_dir, param="capture_dir")
    for folder in (final, stage):
        if inside(cap, folder.resolve()):
            raise InputError(f"lies in the sequence folder {final}, which the run replaces as a whole: "
                             f"give a folder outside it", capture_dir, param="capture_dir")


def _render_sequence(scene: Scene, out: Path, job: _Job) -> dict:
    """:func:`render_sequence` writing straight into ``{out}/{sequence}``."""
    t_start = time.perf_counter()
    seconds = dict(job.extra_seconds or {})
    rendered, summary = _render_and_write(scene, out, job, seconds)
    seq_dir = out / scene.name
    pic_dir = seq_dir / "pictures"
    (pic_dir if job.pictures else seq_dir).mkdir(parents=True, exist_ok=True)
    samples = _CheckedSamples(summary.paths, job.checked, pic_dir if job.pictures else None, job.max_flow)
    t = time.perf_counter()
    consistency = sequence_consistency(rendered, samples, direction=job.checked)
    seconds["consistency"] = time.perf_counter() - t - samples.seconds_pictures
    if job.pictures:
        t = time.perf_counter()
        _write_pass_pictures(scene, rendered, pic_dir)
        seconds["pictures"] = time.perf_counter() - t + samples.seconds_pictures
    seconds["total"] = time.perf_counter() - t_start + sum((job.extra_seconds or {}).values())
    report = _report(scene, job, rendered, summary, samples, consistency, seconds)
    write_json(seq_dir / "report.json", report)
    c = consistency["sequence"]
    if not (c["depth_ok"] and c["photometric_ok"]):
        log.warning("%s: consistency below thresholds (depth_ok=%s, photometric_ok=%s)", scene.name,
                    c["depth_ok"], c["photometric_ok"])
    return report


def _render_and_write(scene: Scene, out: Path, job: _Job, seconds: dict):
    """Render the scene, write its samples under ``out`` (and the capture to ``job.capture_dir``);
    returns the :class:`~.nodes.RenderedSequence` and the pipeline's summary, ``seconds`` updated."""
    t = time.perf_counter()
    if job.renderer == "blender":
        from ..blender.town import render_capture_blender
        rendered = render_capture_blender(scene, samples=job.samples, progress=job.render_progress)
    else:
        rendered = render_capture(scene, options=job.render_options, progress=job.render_progress)
    seconds["render"] = time.perf_counter() - t
    summary = run_capture(rendered.capture, out, direction=job.direction, options=job.flow_options,
                          compression=job.compression, layout=job.layout,
                          progress=job.sample_progress)
    seconds["flow_and_write_samples"] = summary.seconds
    if job.tracks:
        t = time.perf_counter()
        _write_tracks(scene, rendered.capture, out, job.tracks)
        seconds["tracks"] = time.perf_counter() - t
    if job.capture_dir is not None:
        t = time.perf_counter()
        write_capture(rendered.capture, job.capture_dir)
        seconds["write_capture"] = time.perf_counter() - t
    return rendered, summary


def _write_tracks(scene: Scene, capture, out: Path, n: int) -> None:
    """``n`` point tracks of every camera of ``capture`` into ``{out}/{sequence}/{camera}/tracks.npz``."""
    for cam in scene.rig.cameras:
        write_tracks(point_tracks(capture, cam.name, n=n, seed=scene.seed or 0, query="first"), out)


class _CheckedSamples:
    """The written samples of ``direction``, read back one at a time (a 1920x1080 sample holds
    ~0.5 GB) while the consistency check iterates: counts objects per level and samples by their
    deepest level, and writes the picture of each camera's first sample into ``pic_dir`` (None:
    no pictures), timed in ``seconds_pictures``."""

    def __init__(self, paths, direction: str, pic_dir: Path | None, max_flow: float | None = None):
        self.paths, self.direction, self.pic_dir, self.max_flow = paths, direction, pic_dir, max_flow
        self.levels, self.deepest = Counter(), Counter()
        self.seconds_pictures = 0.0
        self._drawn = set()

    def __iter__(self):
        for p in self.paths:
            if p.name.endswith(".backward.flow.exr") != (self.direction == "backward"):
                continue
            s = read_sample(p, self.direction)
            lv = [o["level"] for o in s.meta["objects"] if o["level"] is not None]
            self.levels.update(lv)
            self.deepest[max(lv, default=0)] += 1
            if self.pic_dir is not None and s.camera not in self._drawn:
                self._drawn.add(s.camera)
                t0 = time.perf_counter()
                name = f"{s.camera}_{s.frame}_flow.png" if self.direction == "forward" else \
                    f"{s.camera}_{s.frame}_backward_flow.png"
                write_picture(s, self.pic_dir / name, max_flow=self.max_flow)
                self.seconds_pictures += time.perf_counter() - t0
            yield s


def _write_pass_pictures(scene: Scene, rendered, pic_dir: Path) -> None:
    """``{camera}_{first frame}_passes.png``: :func:`~asdflow_gt.viz.frame_picture` of every camera."""
    first = scene.frame_name(0)
    for cam in scene.rig.cameras:
        cf = rendered.capture.camera_frame(first, cam.name)
        write_png(pic_dir / f"{cam.name}_{first}_passes.png", frame_picture(cf))


def _report(scene: Scene, job: _Job, rendered, summary, samples: _CheckedSamples, consistency: dict,
            seconds: dict) -> dict:
    """The contents of ``report.json`` (see the module doc)."""
    in_view = [len(cf.objects) for cf in rendered.capture.frames_by_camera.values()]
    return {
        "sequence": scene.name, "seed": scene.seed, "scene_hash": scene_hash(scene),
        "frames": scene.n_frames, "cameras": [c.name for c in scene.rig.cameras],
        "resolution": [scene.rig.cameras[0].width, scene.rig.cameras[0].height],    # the first camera's
        "resolution_per_camera": {c.name: [c.width, c.height] for c in scene.rig.cameras},
        "direction": job.direction, "samples": summary.samples,
        "renderer": job.renderer,
        "backend": gl_info() if job.renderer == "pyrender" else rendered.stats,
        "seconds": {k: round(v, 4) for k, v in seconds.items()},
        "render_seconds": {k: round(v, 4) for k, v in rendered.seconds.items()},
        "render": rendered.stats,
        "objects": {"total": len(scene.objects),
                    "by_class": dict(sorted(Counter(o.class_name for o in scene.objects).items())),
                    "in_view_per_camera_frame_mean": float(np.mean(in_view)) if in_view else 0.0,
                    "in_view_per_camera_frame_max": int(max(in_view, default=0))},
        "levels": {"objects_per_level": {f"M{k}": v for k, v in sorted(samples.levels.items())},
                   f"{job.checked}_samples_by_deepest_level": {f"M{k}": v for k, v in sorted(samples.deepest.items())},
                   "dropped_objects": summary.dropped, "broken_cycle_edges": summary.broken_edges},
        "consistency": consistency,
        "camera_model": {c.name: {k: getattr(c, k) for k in CAMERA_MODEL_KEYS}
                         for c in scene.rig.cameras if has_camera_model(c)},
        "class_ids": {k: v for k, v in CLASS_IDS.items()},
    }
