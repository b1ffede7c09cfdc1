"""``asdflow-gt check-capture``: check a capture directory against every rule of
``asdflow-capture/1`` without writing anything.

Opening the capture checks ``capture.json``; reading a frame's poses checks ``poses.json``;
reading a camera frame checks its files and runs the cross-file rules
(:func:`asdflow_gt.capture.check_camera_frame`). Those are the reads ``from-capture`` makes, so a
capture that passes here passes them there. The first problem stops the check: exit code 2 and one
line on stderr naming the file (the CLI's ``main`` prints :class:`~asdflow_gt.errors.InputError`).
"""
from __future__ import annotations

import click
import numpy as np

from ..capture import DirectoryCapture
from ..errors import InputError
from ..pipeline import parse_frames


@click.command("check-capture")
@click.argument("capture", type=click.Path(file_okay=False))
@click.option("--cameras", default=None, help="comma-separated camera names (default: all)")
@click.option("--frames", default=None, help="A:B, a python slice over frame indices (default: all)")
def check_capture(capture, cameras, frames):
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
    for i in idx:
        frame = info.frames[i]
        objects.update(source.poses(frame).objects)
        for cam in cams:
            cf = source.camera_frame(frame, cam)
            pixels += cf.depth.size
            visible += int(np.count_nonzero(cf.instance))
            non_rigid.update(oid for oid, od in cf.objects.items() if not od.rigid)
    moving = f" ({len(non_rigid)} with per-pixel motion)" if non_rigid else ""
    click.echo(f"{info.sequence}: OK: {_count(len(idx), 'frame')}, {_count(len(cams), 'camera')}, "
               f"{_count(len(objects), 'object')}{moving}, {pixels} pixels checked ({visible} visible object "
               f"pixels) in {capture}")


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


__all__ = ["check_capture"]
