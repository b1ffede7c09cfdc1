"""Blender as a capture source: ``blender-capture`` (a user's ``.blend``) and ``render-sequence
--renderer blender`` (the built-in town through Cycles).

Blender runs in an environment of its own (``make blender``: bpy 5.0.1, Python 3.11, numpy < 2);
this package never imports ``bpy``. :mod:`.runner` finds that environment and runs
:mod:`.inside.main` (scripts executed by Blender's Python, :mod:`.inside`) as a child process; :mod:`.capture` turns
what it rendered into an ``asdflow-capture/1`` folder.
"""
from .capture import BLENDER_FILE, REPORT_FILE, blender_capture, check_blend_file, parse_frames
from .runner import BLENDER_ENV_VAR, SETUP_COMMAND, blender_python

__all__ = ["BLENDER_ENV_VAR", "BLENDER_FILE", "REPORT_FILE", "SETUP_COMMAND", "blender_capture",
           "blender_python", "check_blend_file", "parse_frames"]
