"""Names and numbers both sides of the Blender boundary use: the worker inside Blender (imported
as ``shared``) and the package side (:mod:`asdflow_gt.blender.capture` and :mod:`.runner`, as
``asdflow_gt.blender.inside.shared``). Standard library only: the package side never imports
``bpy``, and Blender's numpy is not the package's.
"""

#: Depth-pass values at or above this are "no surface" (Blender writes 1e10 for the world, 1e11
#: outside a render border)
NO_SURFACE = 1e9
#: the AOV of the calibration render: each pixel's hit point (world = camera coordinates there)
CALIBRATION_AOV = "asdflow_position"
#: the AOVs of per-pixel motion (the surface point at the neighbouring frame, in the participant's
#: frame there): direction -> attribute name = AOV name
MOTION_AOVS = {"next": "asdflow_next", "prev": "asdflow_prev"}

#: the worker's exit codes: the job is refused (bad input), ``bpy`` cannot be imported
EXIT_REFUSED = 2
EXIT_MISSING = 3
#: the worker's last event of a job (``done``, ``refused`` or ``missing``)
FINAL_EVENTS = ("done", "refused", "missing")
#: the argument that makes the worker serve several jobs (paths on stdin, one a line)
SERVE = "--serve"

__all__ = ["CALIBRATION_AOV", "EXIT_MISSING", "EXIT_REFUSED", "FINAL_EVENTS", "MOTION_AOVS", "NO_SURFACE", "SERVE"]
