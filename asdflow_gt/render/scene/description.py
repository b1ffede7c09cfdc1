"""The whole scene: the ego vehicle's rig and the :class:`Scene` record (``asdflow-scene/1``; the
file layout is in the package's docstring, :mod:`asdflow_gt.render.scene`)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ...errors import InputError
from .records import (LATER, CAMERA_MODEL_KEYS, CameraSpec, Lighting, SceneObject, StaticItem, Trajectory,
                      coerce_record)
from .rigs import preset_cameras, stereo_cameras

__all__ = ["SCENE_FORMAT", "Rig", "Scene"]

SCENE_FORMAT = "asdflow-scene/1"


@dataclass(frozen=True)
class Rig:
    """The ego vehicle's trajectory and the cameras it carries: ``cameras`` as listed, or, where the
    list is left out (empty), those of ``preset`` (a name of :data:`.rigs.RIG_PRESETS`: ``paper``,
    ``kitti``, ``kitti-stereo``). A rig made from a preset keeps its name; a listed camera set wins
    over the preset.

    ``baseline`` (metres, > 0) makes the rig a stereo rig: each of those cameras gets a right camera
    ``{name}_right`` that far along its own +x axis (:func:`.rigs.stereo_cameras`). It is applied
    once, when the record is made: the rig then lists the right cameras among its ``cameras`` and
    its ``baseline`` is None, so a saved scene lists every camera and reads back into an equal rig."""
    trajectory: Trajectory
    cameras: tuple = field(default=(), metadata={"items": CameraSpec})
    preset: str | None = field(default=None, metadata=LATER)
    baseline: float | None = field(default=None, metadata=LATER)

    def __post_init__(self):
        coerce_record(self, "trajectory", Trajectory)
        cams = tuple(c if isinstance(c, CameraSpec) else CameraSpec(**c) for c in self.cameras)
        if self.preset is not None:
            if not cams:
                cams = preset_cameras(self.preset)
            else:
                preset_cameras(self.preset)      # the name is checked even where cameras are listed
        if not cams:
            raise ValueError("the rig needs at least one camera (or a preset)")
        if self.baseline is not None:
            cams = stereo_cameras(cams, self.baseline)
            object.__setattr__(self, "baseline", None)
        names = [c.name for c in cams]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be unique, got {names}")
        object.__setattr__(self, "cameras", cams)

    def camera(self, name: str) -> CameraSpec:
        for c in self.cameras:
            if c.name == name:
                return c
        raise InputError(f"unknown camera {name!r}; the rig has {', '.join(c.name for c in self.cameras)}")


@dataclass(frozen=True)
class Scene:
    """A whole sequence to render (see the module docstring for the file layout)."""
    name: str
    rig: Rig
    background: tuple = field(default=(), metadata={"items": StaticItem})
    objects: tuple = field(default=(), metadata={"items": SceneObject})
    frame_rate_hz: float = 10.0
    n_frames: int = 10
    lighting: Lighting = Lighting()
    seed: int | None = None
    format: str = field(default=SCENE_FORMAT)

    def __post_init__(self):
        if self.format != SCENE_FORMAT:
            raise ValueError(f"format must be {SCENE_FORMAT!r}, got {self.format!r}")
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise ValueError(f"scene name must be a plain file name, got {self.name!r}")
        coerce_record(self, "rig", Rig)
        coerce_record(self, "lighting", Lighting)
        bg = tuple(b if isinstance(b, StaticItem) else StaticItem(**b) for b in self.background)
        objs = tuple(o if isinstance(o, SceneObject) else SceneObject(**o) for o in self.objects)
        ids = [o.instance_id for o in objs]
        if len(set(ids)) != len(ids):
            raise ValueError("instance ids must be unique")
        object.__setattr__(self, "background", bg)
        object.__setattr__(self, "objects", objs)
        if not self.frame_rate_hz > 0:
            raise ValueError(f"frame_rate_hz must be positive, got {self.frame_rate_hz}")
        object.__setattr__(self, "frame_rate_hz", float(self.frame_rate_hz))
        if int(self.n_frames) < 2:
            raise ValueError(f"n_frames must be at least 2, got {self.n_frames}")
        object.__setattr__(self, "n_frames", int(self.n_frames))
        if self.seed is not None:
            object.__setattr__(self, "seed", int(self.seed))
        t_last = (self.n_frames - 1) / self.frame_rate_hz
        if not (self.rig.trajectory.exists(0.0) and self.rig.trajectory.exists(t_last)):
            raise ValueError(f"the rig trajectory must cover t = 0 .. {t_last} s (all frames)")

    def time(self, frame: int) -> float:
        return frame / self.frame_rate_hz

    @staticmethod
    def frame_name(frame: int) -> str:
        return f"{frame:06d}"

    def world_from_camera(self, camera: str, frame: int) -> np.ndarray:
        return self.rig.trajectory.pose(self.time(frame)) @ self.rig.camera(camera).ego_from_camera

    def with_overrides(self, *, n_frames: int | None = None, cameras=None,
                       resolution: tuple[int, int] | None = None, camera_model: dict | None = None,
                       baseline: float | None = None) -> "Scene":
        """The same scene with fewer/more frames, a subset of cameras, every camera resized, or
        every camera's model set (``camera_model``: some of ``exposure_ev``, ``vignetting``, ``noise``);
        ``baseline`` first adds a right camera to each camera (:class:`Rig`), so that ``cameras``
        may name them."""
        rig = self.rig
        if baseline is not None:
            rig = dataclasses.replace(rig, baseline=baseline)
        if cameras:
            rig = dataclasses.replace(rig, cameras=tuple(rig.camera(c) for c in cameras))
        if resolution:
            w, h = resolution
            rig = dataclasses.replace(rig, cameras=tuple(c.resized(w, h) for c in rig.cameras))
        if camera_model:
            unknown = sorted(set(camera_model) - set(CAMERA_MODEL_KEYS))
            if unknown:
                raise ValueError(f"camera model: unknown keys {unknown}; known: {', '.join(CAMERA_MODEL_KEYS)}")
            rig = dataclasses.replace(rig, cameras=tuple(dataclasses.replace(c, **camera_model) for c in rig.cameras))
        return dataclasses.replace(self, rig=rig, n_frames=self.n_frames if n_frames is None else n_frames)
