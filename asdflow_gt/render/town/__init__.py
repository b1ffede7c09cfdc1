"""The procedural town: a whole street scene from a seed (the default scene of the renderer).

:mod:`.generate` lays out the streets, districts, buildings, vegetation, parked and moving
participants and the ego drive (:func:`town_scene`; :func:`crossing_scene`, a small fixed scene);
:mod:`.drive` is how the ego car drives (path, speed profile, body pitch and roll);
:mod:`.textures` draws the deterministic procedural textures every scene's materials name.
Everything here produces a :class:`~asdflow_gt.render.scene.Scene`; nothing renders.
"""
from __future__ import annotations

from .generate import DISTRICTS, WEATHER, crossing_scene, default_rig, town_scene

__all__ = ["DISTRICTS", "WEATHER", "crossing_scene", "default_rig", "town_scene"]
