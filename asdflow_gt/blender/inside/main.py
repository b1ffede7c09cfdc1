"""The entry point inside Blender's Python: a job in, raw passes out.

:mod:`asdflow_gt.blender.runner` starts ``BLENDER_PYTHON main.py JOB.json`` (one job) or
``BLENDER_PYTHON main.py --serve`` (job files on stdin, one path a line, each answered before the
next is read: many jobs, one Blender start). It renders raw passes into the job's folder; the
package side reads them, converts them and writes the capture, so every check and file format
stays on that side.

Events go to the file descriptor ``job["events_fd"]``, one JSON object per line:
``{"event": "progress", "done": i, "total": n}``, ``{"event": "warning", "message": ...}``, and
one final event per job: ``{"event": "done"}``, ``{"event": "refused", "message": ..., "path":
...}`` (bad input) or ``{"event": "missing", "message": ...}`` (no ``bpy``). Blender's own chatter
goes to stdout/stderr.

What it writes into ``job["raw"]``: ``info.json`` (cameras, frames, participants, poses, boxes,
timings), ``calibration.exr`` and per camera-frame what :mod:`passes` lists.
"""
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from checks import Refusal, check_visibility
from geometry import GEOMETRY_TYPES, intrinsics, participant_points, rigid, world_from_camera
from motion import Motion, Neighbours, prepare_nonrigid, set_neighbour_positions
from passes import Renders, render_calibration, render_camera_frame
from prepare import prepare
from shared import EXIT_MISSING, EXIT_REFUSED, SERVE

__all__ = ["main", "run"]

STAGES = ("passes", "background", "objects", "rgb", "scene")


def main(argv):
    if len(argv) > 1 and argv[1] == SERVE:
        code = 0
        for line in sys.stdin:
            if line.strip():
                code = one_job(line.strip())
                if code == EXIT_MISSING:
                    return code
        return code
    return one_job(argv[1])


def one_job(job_path):
    """Run the job of ``job_path``; its final event, and the exit code a single job would have."""
    job = json.loads(Path(job_path).read_text())
    events = os.fdopen(os.dup(int(job["events_fd"])), "w", buffering=1)

    def emit(event, **kw):
        events.write(json.dumps(dict(event=event, **kw)) + "\n")

    with events:
        try:
            __import__("bpy")
        except ImportError as exc:
            emit("missing", message=f"bpy cannot be imported ({exc})")
            return EXIT_MISSING
        try:
            run(job, emit)
        except Refusal as r:
            emit("refused", message=r.message, path=r.path)
            return EXIT_REFUSED
        emit("done")
        return 0


def run(job, emit):
    """The whole job: the scene prepared and checked, its motion found, then every camera-frame
    rendered; ``info.json`` last."""
    s = prepare(job, emit)
    raw = Path(job["raw"])
    seconds = dict.fromkeys(STAGES, 0.0)
    renders = Renders(s.scene, s.view_layer, s.width, s.height, int(job["samples"]))
    t = time.perf_counter()
    motion = find_motion(s)
    info = new_info(s)
    info["calibration"] = render_calibration(s.scene, s.view_layer, renders, s.renderable, raw / "calibration.exr")
    nonrigid = sorted(motion.nonrigid)
    prepare_nonrigid(s.scene, s.view_layer, s.participants, nonrigid, s.objects, s.where)
    info["nonrigid"] = {str(oid): motion.nonrigid[oid] for oid in nonrigid}
    info["motion_files"] = {}
    neighbours = Neighbours(s, nonrigid, lambda f: object_poses(s, f))
    seconds["scene"] += time.perf_counter() - t
    total, done = len(s.frames) * len(s.cameras), 0
    emit("progress", done=0, total=total)

    def rendered():
        nonlocal done
        done += 1
        emit("progress", done=done, total=total)

    for i in range(len(s.frames)):
        render_frame(s, job, renders, raw, info, seconds, neighbours, nonrigid, i, rendered)
    info["seconds"] = seconds
    (raw / "info.json").write_text(json.dumps(info, indent=1))


def present_at(s, f):
    """{id: participant} of the participants present at frame ``f``."""
    return {oid: p for oid, p in s.participants.items() if f not in p["absent"]}


def object_poses(s, f):
    """{id: world_from_object} of the participants present at frame ``f`` (the current frame)."""
    return {oid: rigid(s.objects[p["object"]].matrix_world, f"participant {p['object']!r}", s.where, mirror_ok=True)
            for oid, p in present_at(s, f).items()}


def find_motion(s):
    """Step through the frames once: which participants move non-rigidly, whether the background
    is still and no object's render visibility is animated (:class:`Motion`)."""
    import bpy
    motion = Motion(s.scene, s.participants, s.background, s.where, s.made_real)
    geometry = [o for o in s.scene.objects if o.type in GEOMETRY_TYPES]
    shown = {o.name: (o.hide_render, o.visible_camera) for o in geometry}
    for f in s.frames:
        s.scene.frame_set(f)
        check_visibility(geometry, shown, f, s.where)
        motion.observe(bpy.context.evaluated_depsgraph_get(), s.objects, object_poses(s, f), present_at(s, f))
    return motion


def new_info(s):
    """``info.json`` before the renders: what the scene is (the renders fill in the rest)."""
    import bpy
    r = s.scene.render
    return {"blender": bpy.app.version_string, "scene": s.scene.name, "frames": s.frames,
            "frame_rate_hz": r.fps / r.fps_base, "width": s.width, "height": s.height,
            "cameras": {}, "participants": {str(k): v for k, v in s.participants.items()},
            "background": s.background, "poses": {}, "boxes": {}, "object_files": {}, "seconds": {}}


def render_frame(s, job, renders, raw, info, seconds, neighbours, nonrigid, i, rendered):
    """Frame ``s.frames[i]``: absent participants hidden, the neighbouring positions of the
    non-rigid ones set, then every camera rendered (:func:`passes.render_camera_frame`),
    ``rendered()`` called after each."""
    import bpy
    f = s.frames[i]
    t = time.perf_counter()
    around = neighbours.around(s.frames, i)
    s.scene.frame_set(f)
    present = present_at(s, f)
    present_members = {m for p in present.values() for m in p["members"]}
    for p in s.participants.values():          # absent: not even a shadow in the RGB frame
        for m in p["members"]:
            if s.objects[m].hide_render != (m not in present_members):
                s.objects[m].hide_render = m not in present_members
    poses = {"cameras": {}, "objects": {str(k): v.tolist() for k, v in object_poses(s, f).items()}}
    moving = set_neighbour_positions(s, nonrigid, present, around)
    world_pts = participant_points(present, s.objects, bpy.context.evaluated_depsgraph_get())
    seconds["scene"] += time.perf_counter() - t
    for cam in s.cameras:
        K = camera_intrinsics(s, job, info, cam)
        wc = world_from_camera(cam, s.where)
        poses["cameras"][cam.name] = wc.tolist()
        s.scene.camera = cam
        key = f"{f:06d}/{cam.name}"
        boxes, files = render_camera_frame(s, renders, raw / f"{f:06d}" / cam.name, K, wc, cam, present, world_pts,
                                           seconds)
        info["boxes"][key] = boxes
        for oid, name in files.items():
            info["object_files"][f"{key}/{oid}"] = name
            if int(oid) in moving:
                info["motion_files"][f"{key}/{oid}"] = moving[int(oid)]
        rendered()
    info["poses"][f"{f:06d}"] = poses


def camera_intrinsics(s, job, info, cam):
    """K of ``cam`` at the current frame: the one of its first frame (animated intrinsics are
    refused) and, for a scene built from a description, the description's own."""
    K = intrinsics(cam, s.scene, s.width, s.height)
    wanted = job.get("intrinsics", {}).get(cam.name)
    if wanted is not None and not np.allclose(K, wanted, rtol=1e-6, atol=1e-5):
        raise RuntimeError(f"camera {cam.name}: built with K {K}, the description has {wanted}")
    first = info["cameras"].setdefault(cam.name, K)
    if not np.allclose(first, K, rtol=1e-9, atol=1e-9):
        raise Refusal(f"camera {cam.name!r} changes its intrinsics between frames (lens, sensor or shift "
                      f"animated); the capture has one K per camera", s.where)
    return K


if __name__ == "__main__":
    sys.exit(main(sys.argv))
