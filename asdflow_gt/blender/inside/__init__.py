"""What runs *inside* Blender's Python (``bpy`` 5.0.1, numpy < 2).

These files are scripts, not modules of the package's environment: :mod:`asdflow_gt.blender.runner`
starts ``BLENDER_PYTHON main.py ...`` and they import one another as top-level modules (the
script's folder is on ``sys.path``), besides ``bpy``, numpy and the standard library. In import
order (each imports only those above it):

- :mod:`.shared`: the names and numbers both sides of the boundary use (no ``bpy``, no numpy);
  the package side imports it as ``asdflow_gt.blender.inside.shared``;
- :mod:`.checks`: :class:`~.checks.Refusal` and the scene refusals;
- :mod:`.geometry`: poses, intrinsics, evaluated vertices and boxes, pixel boxes;
- :mod:`.scene`: the town's scene built from a description (``render_capture_blender``);
- :mod:`.prepare`: the scene opened (or built), its view layer, cameras, frames, participants;
- :mod:`.motion`: non-rigid participants and the still background;
- :mod:`.passes`: the renders (ground-truth passes, the sample-offset calibration, RGB);
- :mod:`.main`: the entry point, job in, passes out.

This ``__init__`` exists for the package side only; Blender's Python never imports it.
"""

__all__: list[str] = []
