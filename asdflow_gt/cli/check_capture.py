"""``asdflow-gt check-capture``: check a capture directory against every rule of
``asdflow-capture/1`` without writing anything.

Opening the capture checks ``capture.json``; reading a frame's poses checks ``poses.json``;
reading a camera frame checks its files and runs the cross-file rules
(:func:`asdflow_gt.capture.check_camera_frame`); the pairs ``from-capture`` would make with the
same ``--cameras``, ``--frames`` and ``--direction`` must find the per-pixel motion they need. Those
are the reads and pairs ``from-capture`` makes, so a capture that passes here passes them there. The first problem stops the check: exit code 2 and one
line on stderr naming the file (the CLI's ``main`` prints :class:`~asdflow_gt.errors.InputError`).
"""
from __future__ import annotations

import click
import numpy as np

from ..capture import DirectoryCapture
from ..errors import InputError
from ..flow import pair_motion
from ..pipeline import parse_frames, sample_pairs


@click.command("check-capture", short_help="Check a capture against the format; writes nothing")
@click.argument("capture", type=click.Path(file_okay=False))
@click.option("--cameras", default=None, help="comma-separated camera names (default: all)")
@click.option("--frames", default=None, help="A:B, a python slice over frame indices (default: all)")
@click.option("--direction", default="forward", show_default=True,
              type=click.Choice(["forward", "backward", "both"]),
              help="the samples from-capture would make: their pairs must have the per-pixel motion they need")
def check_capture(capture, cameras, frames, direction):
    """Check CAPTURE (asdflow-capture/1) against every rule of the format; writes nothing."""
    source = DirectoryCapture(capture)
    info = source.info
    cams = cameras.split(",") if cameras else list(info.cameras)
    for c in cams:
        if c not in info.cameras:
            raise InputError(f"names unknown camera {c!r}; the capture has {', '.join(info.cameras)}", param="cameras")
    idx = parse_frames(frames, len(info.frames))
    if len(idx) == 0:
        raise InputError(f"{frames!r} selects none of the capture's {len(info.frames)} frames", param="frames")
    objects, pixels, visible, non_rigid = set(), 0, 0, set()
    motion = {}                          # (frame, camera) -> {non-rigid id: the groups its file has}
    for i in idx:
        frame = info.frames[i]
        objects.update(source.poses(frame).objects)
        for cam in cams:
            cf = source.camera_frame(frame, cam)
            pixels += cf.depth.size
            visible += int(np.count_nonzero(cf.instance))
            motion[frame, cam] = {oid: {k for k in ("next", "prev") if od.motion(k) is not None}
                                  for oid, od in cf.objects.items() if not od.rigid}
            non_rigid.update(motion[frame, cam])
    if len(idx) > 1:
        _check_motion_pairs(source, sample_pairs(source, cams, frames, direction), motion)
    moving = f" ({len(non_rigid)} with per-pixel motion)" if non_rigid else ""
    click.echo(f"{info.sequence}: OK: {_count(len(idx), 'frame')}, {_count(len(cams), 'camera')}, "
               f"{_count(len(objects), 'object')}{moving}, {pixels} pixels checked ({visible} visible object "
               f"pixels) in {capture}")


def _check_motion_pairs(source, jobs, motion) -> None:
    """Every pair from-capture would make (``jobs``, :func:`~asdflow_gt.pipeline.sample_pairs`)
    finds the per-pixel motion it needs: ``next.*`` of frame0 when frame1 is the next listed
    frame, ``prev.*`` when it is the previous one, for each non-rigid object posed at frame1."""
    for f0, f1, cam, direction in jobs:
        need = pair_motion(source, f0, f1)
        posed = source.poses(f1).objects
        for oid, groups in motion[f0, cam].items():
            if oid not in posed:
                continue
            path = source.object_files(f0, cam)[oid]
            has = " and ".join(f"{g}.X/Y/Z" for g in sorted(groups))
            if need is None:
                raise InputError(f"object {oid} moves per pixel ({has}), so its flow to frame {f1} (not a neighbour "
                                 f"in the capture's frame list) is undefined; select neighbouring frames", path)
            if need not in groups:
                raise InputError(f"object {oid} moves per pixel (has {has}) but the {direction} flow to frame {f1} "
                                 f"needs its {need}.X/Y/Z; write next.* wherever the next listed frame has its pose "
                                 f"and prev.* wherever the previous one has (or neither: it then moves rigidly)", path)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


__all__ = ["check_capture"]
