"""One rendered sequence end to end: scene -> capture -> samples, report and pictures.

``render_sequence`` renders the scene (:func:`.capture.render_capture`), runs the core pipeline on
the in-memory capture in the same process (:func:`asdflow_gt.pipeline.run_capture`), optionally
writes the capture (``asdflow-capture/1``), checks the flow against the renderings
(:mod:`.consistency`) and writes, under ``{out}/{sequence}/``:

* ``report.json``: seconds per stage, objects, levels, render statistics, consistency figures;
* ``pictures/``: per camera one picture of the first frame's passes and one of its first sample
  (``{camera}_000000_flow.png``; ``{camera}_000001_backward_flow.png`` with ``direction='backward'``).

Levels and consistency figures are those of the forward samples, or of the backward samples
where only those are made.

The samples themselves are under ``{out}/{sequence}/{camera}/`` (the sample format's layout).
"""
from __future__ import annotations

import logging
import shutil
import time
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from ..capture import write_capture
from ..io.jsonio import write_json
from ..flow import FlowOptions
from ..io import check_output_dir, first_missing
from ..pipeline import run_capture
from ..sample import read_sample
from ..viz import write_picture
from .capture import RenderOptions, render_capture
from .backend import gl_info
from .consistency import sequence_consistency
from .scene import CLASS_IDS, Scene, scene_hash
from ..io import swap_folder

log = logging.getLogger(__name__)

#: Cityscapes colours of the semantic ids used here (others grey).
SEMANTIC_COLORS = {7: (128, 64, 128), 8: (244, 35, 232), 11: (70, 70, 70), 12: (102, 102, 156),
                   13: (190, 153, 153), 18: (153, 153, 153), 19: (250, 170, 30), 20: (220, 220, 0),
                   21: (107, 142, 35), 22: (152, 251, 152), 23: (70, 130, 180), 24: (220, 20, 60),
                   25: (255, 0, 0), 26: (0, 0, 142), 27: (0, 0, 70), 28: (0, 60, 100), 29: (0, 0, 90),
                   30: (0, 0, 110), 31: (0, 80, 100), 32: (0, 0, 230), 33: (119, 11, 32)}


def _depth_rgb(depth: np.ndarray) -> np.ndarray:
    """Inverse depth in a colour map (near = bright), black where there is no surface."""
    inv = np.where(depth > 0, 1.0 / np.maximum(depth, 1e-6), 0.0)
    top = float(np.quantile(inv[depth > 0], 0.99)) if (depth > 0).any() else 1.0
    g = np.clip(inv / max(top, 1e-9) * 255, 0, 255).astype(np.uint8)
    out = cv2.applyColorMap(g, cv2.COLORMAP_MAGMA)[..., ::-1].copy()
    out[depth <= 0] = 0
    return out


def _ids_rgb(ids: np.ndarray) -> np.ndarray:
    """A fixed pseudo-random colour per id (0 = black)."""
    x = ids.astype(np.uint64) * np.uint64(2654435761)
    rgb = np.stack([(x >> np.uint64(s)) & np.uint64(255) for s in (0, 8, 16)], axis=-1).astype(np.uint8)
    rgb[ids == 0] = 0
    return rgb


def frame_picture(cf) -> np.ndarray:
    """(2H, 3W, 3) uint8 RGB: rgb, depth, background depth / instances, semantic, amodal masks."""
    H, W = cf.intrinsics.shape
    sem = np.full((H, W, 3), 128, np.uint8)
    for k, c in SEMANTIC_COLORS.items():
        sem[cf.semantic == k] = c
    amodal = np.zeros((H, W), np.uint32)
    for oid, od in sorted(cf.objects.items(), key=lambda kv: -kv[1].depth[kv[1].mask].mean()):
        x0, y0, x1, y1 = od.window
        win = amodal[y0:y1, x0:x1]
        win[od.mask] = oid
    panels = [("rgb", cf.rgb if cf.rgb is not None else np.zeros((H, W, 3), np.uint8)),
              ("depth", _depth_rgb(cf.depth)), ("empty scene depth", _depth_rgb(cf.background)),
              ("instance", _ids_rgb(cf.instance)), ("semantic", sem), ("amodal masks", _ids_rgb(amodal))]
    grid = np.zeros((2 * H, 3 * W, 3), np.uint8)
    for i, (name, img) in enumerate(panels):
        r, c = divmod(i, 3)
        tile = np.array(img, np.uint8, copy=True)          # never draw on the capture's own arrays
        scale = max(0.4, H / 450)
        cv2.putText(tile, name, (int(4 * scale), int(30 * scale)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    (255, 255, 255), max(1, int(round(scale))), cv2.LINE_AA)
        grid[r * H:(r + 1) * H, c * W:(c + 1) * W] = tile
    return grid


def render_sequence(scene: Scene, out, *, capture_dir=None, direction: str = "forward",
                    flow_options: FlowOptions = FlowOptions(), render_options: RenderOptions = RenderOptions(),
                    pictures: bool = True, render_progress=None, sample_progress=None,
                    extra_seconds: dict | None = None) -> dict:
    """Render ``scene``, write its samples under ``out`` and its report; returns the report dict.

    ``{out}/{sequence}`` is written in full to ``{out}/.{sequence}.partial`` first, then renamed,
    replacing the folder of an earlier run as a whole: a failed run leaves nothing behind, and no
    sample of an earlier, longer or other-camera run stays beside the new report. Folders the run
    had to create for ``out`` are removed again when it fails."""
    out = check_output_dir(out, "sample folder")
    created = first_missing(out)             # removed again if the run fails
    final, stage = out / scene.name, out / f".{scene.name}.partial"
    if stage.exists():
        shutil.rmtree(stage)
    try:
        report = _render_sequence(scene, stage, capture_dir=capture_dir, direction=direction,
                                  flow_options=flow_options, render_options=render_options,
                                  pictures=pictures, render_progress=render_progress,
                                  sample_progress=sample_progress, extra_seconds=extra_seconds)
        swap_folder(stage / scene.name, final)
        stage.rmdir()
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if created is not None:
            shutil.rmtree(created, ignore_errors=True)
        raise
    return report


def _render_sequence(scene: Scene, out: Path, *, capture_dir, direction: str, flow_options: FlowOptions,
                     render_options: RenderOptions, pictures: bool, render_progress, sample_progress,
                     extra_seconds: dict | None) -> dict:
    """:func:`render_sequence` writing straight into ``{out}/{sequence}``."""
    t_start = time.perf_counter()
    seconds = dict(extra_seconds or {})
    t = time.perf_counter()
    rendered = render_capture(scene, options=render_options, progress=render_progress)
    seconds["render"] = time.perf_counter() - t
    summary = run_capture(rendered.capture, out, direction=direction, options=flow_options,
                          progress=sample_progress)
    seconds["flow_and_write_samples"] = summary.seconds
    if capture_dir is not None:
        t = time.perf_counter()
        write_capture(rendered.capture, capture_dir)
        seconds["write_capture"] = time.perf_counter() - t

    seq_dir = out / scene.name
    pic_dir = seq_dir / "pictures"
    (pic_dir if pictures else seq_dir).mkdir(parents=True, exist_ok=True)
    first = scene.frame_name(0)
    levels, deepest = Counter(), Counter()
    t_pictures = 0.0
    checked = "backward" if direction == "backward" else "forward"
    drawn = set()

    def checked_samples():
        """Read the samples of the checked direction (forward unless only backward ones were
        made) back one at a time (a 1920x1080 sample holds ~0.5 GB)."""
        nonlocal t_pictures
        for p in summary.paths:
            if p.name.endswith(".backward.flow.exr") != (checked == "backward"):
                continue
            s = read_sample(p, checked)
            lv = [o["level"] for o in s.meta["objects"] if o["level"] is not None]
            levels.update(lv)
            deepest[max(lv, default=0)] += 1
            if pictures and s.camera not in drawn:
                drawn.add(s.camera)
                t0 = time.perf_counter()
                name = f"{s.camera}_{s.frame}_flow.png" if checked == "forward" else \
                    f"{s.camera}_{s.frame}_backward_flow.png"
                write_picture(s, pic_dir / name)
                t_pictures += time.perf_counter() - t0
            yield s

    t = time.perf_counter()
    consistency = sequence_consistency(rendered, checked_samples(), direction=checked)
    seconds["consistency"] = time.perf_counter() - t - t_pictures
    if pictures:
        t = time.perf_counter()
        for cam in scene.rig.cameras:
            cf = rendered.capture.camera_frame(first, cam.name)
            cv2.imwrite(str(pic_dir / f"{cam.name}_{first}_passes.png"), frame_picture(cf)[..., ::-1])
        seconds["pictures"] = time.perf_counter() - t + t_pictures
    in_view = [len(cf.objects) for cf in rendered.capture.frames_by_camera.values()]
    seconds["total"] = time.perf_counter() - t_start + sum((extra_seconds or {}).values())
    report = {
        "sequence": scene.name, "seed": scene.seed, "scene_hash": scene_hash(scene),
        "frames": scene.n_frames, "cameras": [c.name for c in scene.rig.cameras],
        "resolution": [scene.rig.cameras[0].width, scene.rig.cameras[0].height],    # the first camera's
        "resolution_per_camera": {c.name: [c.width, c.height] for c in scene.rig.cameras},
        "direction": direction, "samples": summary.samples,
        "backend": gl_info(),
        "seconds": {k: round(v, 4) for k, v in seconds.items()},
        "render_seconds": {k: round(v, 4) for k, v in rendered.seconds.items()},
        "render": rendered.stats,
        "objects": {"total": len(scene.objects),
                    "by_class": dict(sorted(Counter(o.class_name for o in scene.objects).items())),
                    "in_view_per_camera_frame_mean": float(np.mean(in_view)) if in_view else 0.0,
                    "in_view_per_camera_frame_max": int(max(in_view, default=0))},
        "levels": {"objects_per_level": {f"M{k}": v for k, v in sorted(levels.items())},
                   f"{checked}_samples_by_deepest_level": {f"M{k}": v for k, v in sorted(deepest.items())},
                   "dropped_objects": summary.dropped, "broken_cycle_edges": summary.broken_edges},
        "consistency": consistency,
        "class_ids": {k: v for k, v in CLASS_IDS.items()},
    }
    write_json(seq_dir / "report.json", report)
    c = consistency["sequence"]
    if not (c["depth_ok"] and c["photometric_ok"]):
        log.warning("%s: consistency below thresholds (depth_ok=%s, photometric_ok=%s)", scene.name,
                    c["depth_ok"], c["photometric_ok"])
    return report
