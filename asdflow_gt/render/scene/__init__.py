"""The scene description (``asdflow-scene/1``): what the renderer draws, frozen and serialisable.

A scene is static background geometry, traffic participants with trajectories, an ego vehicle
carrying a camera rig, lighting, a frame rate and a number of frames. It is written by
:mod:`asdflow_gt.render.town` from a seed, or by hand as a YAML or JSON file
(:func:`.files.load_scene` / :func:`.files.save_scene`, chosen by the file's extension).
Every record converts to a plain dict with one generic :func:`.files.scene_to_dict` and back
with :func:`.files.scene_from_dict` (the typed reader :func:`.serde.from_dict`), so a saved scene
reloads into an equal record and re-renders byte-identically.

The package: :mod:`.records` (shapes, materials, trajectories, items, cameras, lighting),
:mod:`.description` (the rig and the whole scene), :mod:`.rigs` (rig presets), :mod:`.bend` (the
curved-street warp a background item may carry), :mod:`.files` (files, dict form, hash),
:mod:`.mesh_files` (mesh files of ``mesh`` shapes) and :mod:`.serde` (the typed dict reader).
Every public name is importable from the package itself.

World frame: x forward along the road, y left, z up (right-handed), metres. An object's own frame
has its origin on the ground under its centre, x forward, y left, z up; its pose at time t is
``translation(xyz(t)) @ rot_z(yaw(t))``. Times are seconds, frame i is at ``t = i / frame_rate_hz``.

File layout (every key is listed; ``[]`` = list)::

    format: asdflow-scene/1
    name: town_0007                  # the capture's sequence name
    seed: 7                          # or null for a hand-written scene
    frame_rate_hz: 10.0
    n_frames: 10
    lighting: {sun_direction: [x, y, z], sun_intensity: 3.0, ambient: 0.35, sky_color: [r, g, b]}
    rig:
      trajectory: {waypoints: [{t: 0.0, xyz: [x, y, z], yaw_deg: 0.0}, ...]}   # the ego vehicle
      cameras: [{name: front, xyz: [1.5, 0, 1.6], yaw_deg: 0, pitch_deg: 0, hfov_deg: 90,
                 width: 480, height: 270}, ...]                               # xyz, yaw in the ego frame
      preset: kitti                  # optional: the cameras of a rig preset where `cameras` is left out
      baseline: 0.54                 # optional: a stereo rig, a camera {name}_right per camera (metres)
    background: [{class_name: building, shape: SHAPE, material: MATERIAL, xyz: [x, y, z], yaw_deg: 0}, ...]
    objects: [{instance_id: 1, class_name: car, shape: SHAPE, material: MATERIAL,
               trajectory: {waypoints: [...]}, motion: articulated}, ...]   # motion: see MOTIONS

    SHAPE:    {kind: car, size: [4.4, 1.8, 1.5], mesh: null}   # see SHAPE_SIZES; kind 'mesh' reads
              the file ``mesh`` (any format trimesh reads; relative to the scene file), in the object frame
    MATERIAL: {texture: paint, color: [r, g, b], seed: 3, uv_scale: [1.0, 1.0], uv_offset: [0.0, 0.0]}

Required keys: ``name``, ``rig`` with ``trajectory`` and ``cameras``, each camera's ``name``, each
waypoint's ``t`` and ``xyz``, each item's ``class_name`` and ``shape`` (with ``kind``), each object's
``instance_id`` and ``trajectory``. Every other key may be left out and takes the default of its
record below (``frame_rate_hz`` 10, ``n_frames`` 10, ``seed`` null, lighting as above, a plain grey
material, ``xyz`` 0 and ``yaw_deg`` 0 for background items, cameras at (1.5, 0, 1.6) with 90 degrees
and 480x270). Numbers must be numbers (an integer where one is expected), names strings; an error
names the file and the key path (``key 'rig.cameras[0].width': expected an integer >= 2, got 'abc'``;
every key as :func:`.files.load_scene` checks it, before the records' own rules: ``SCENE_YAML``).
A saved scene writes mesh paths relative to the file.

An object's ``motion`` is ``rigid`` (the default; the key is then left out of written files, so
files and hashes of scenes without articulation are as before) or ``articulated``: the pieces of
its shape that move relative to it (a person's legs and arms, a rider's shins, every vehicle's
wheels; :func:`asdflow_gt.render.shapes.articulated_parts`) turn with the distance it has travelled, and the
renderer writes their per-pixel motion (``next.*`` / ``prev.*``) into the capture.

Keys added later, left out of a file (and of :func:`.files.scene_to_dict`) while at their
defaults, so that files written before them read, hash and render as before: a waypoint's
``pitch_deg`` and ``roll_deg`` (0), a camera's ``fx, fy, cx, cy`` (all four or none; pixels,
OpenCV convention; they replace ``hfov_deg``) and ``rgb_supersampling`` (1: one sample per
pixel; 2..4: the RGB picture anti-aliased from s x s samples per pixel), the rig's ``preset``
(null; ``paper``, ``kitti`` or ``kitti-stereo``, see :mod:`.rigs`) and ``baseline`` (null; metres:
each camera gets a right camera ``{name}_right`` that far along its own +x axis, and a saved scene
lists those cameras instead of the baseline, see :class:`.description.Rig`), the lighting's ``sun_color`` ([1, 1, 1]),
``shadows`` (0; 1: the sun casts shadows), ``fog_density`` (0 per metre) and ``fog_color``, a
camera's ``exposure_ev``, ``vignetting`` and ``noise`` (0: no camera model, :mod:`asdflow_gt.render.finish`),
a background item's ``bend`` (null; ``[x_end, radius, side]``: a slab or box bent with a curved
street, :mod:`.bend`). Shadows, fog, supersampling and the camera model change the RGB pictures
only, never a ground-truth pass.

Class names are those of the Cityscapes-style table of docs/classes.md (``CLASS_IDS``);
objects must be traffic participants, background items must not. An object exists from its first
to its last waypoint time (inclusive); between waypoints position and yaw are interpolated
linearly, yaw the shorter way round (170 -> -170 degrees turns 20 degrees). Camera yaw 0 looks
forward, 90 left, 180 back, -90 right; pitch > 0 looks up.
"""
from __future__ import annotations

from .bend import SEGMENT_M, Bend, BentPath
from .description import SCENE_FORMAT, Rig, Scene
from .files import SCENE_YAML, load_scene, save_scene, scene_from_dict, scene_hash, scene_to_dict
from .mesh_files import read_mesh
from .records import (CAMERA_MODEL_KEYS, CLASS_IDS, MAX_INSTANCE_ID, MOTIONS, PARTICIPANT_CLASSES, SHAPE_SIZES, SKY_ID,
                      TEXTURE_NAMES, CameraSpec, Lighting, Material, SceneObject, Shape, StaticItem, Trajectory,
                      Waypoint, placement)
from .rigs import DEFAULT_RIG, RIG_PRESETS, preset_cameras, stereo_cameras

__all__ = ["CAMERA_MODEL_KEYS", "CLASS_IDS", "DEFAULT_RIG", "MAX_INSTANCE_ID", "MOTIONS", "PARTICIPANT_CLASSES",
           "RIG_PRESETS", "SCENE_FORMAT", "SCENE_YAML", "SEGMENT_M", "SHAPE_SIZES", "SKY_ID", "TEXTURE_NAMES", "Bend", "BentPath",
           "CameraSpec", "Lighting", "Material", "Rig", "Scene", "SceneObject", "Shape", "StaticItem", "Trajectory",
           "Waypoint", "load_scene", "placement", "preset_cameras", "read_mesh", "save_scene", "scene_from_dict",
           "scene_hash", "scene_to_dict", "stereo_cameras"]
