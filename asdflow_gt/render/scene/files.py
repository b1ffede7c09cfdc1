"""Scene files (``asdflow-scene/1``, YAML or JSON), the scene's plain-dict form and its hash.

The file layout is that of :mod:`asdflow_gt.render.scene` (its docstring lists every key). A scene reads
back into an equal record (:func:`save_scene` then :func:`load_scene`); mesh paths are written
relative to the file and read back absolute. :func:`scene_hash` names a scene's content wherever
its files lie.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import yaml

from ...errors import InputError
from ...io import short_hash, to_dict, write_file
from ...io.jsonio import check_nesting, parse_problem, read_text
from ...io.schemas import Absent, Field, Fields, Int, List, Nullable, Number, Str, validate
from .description import SCENE_FORMAT, Scene
from .mesh_files import read_mesh
from .records import CLASS_IDS, MAX_INSTANCE_ID, MOTIONS, PARTICIPANT_CLASSES, SHAPE_SIZES, TEXTURE_NAMES
from .rigs import RIG_PRESETS
from .serde import from_dict

__all__ = ["SCENE_YAML", "load_scene", "save_scene", "scene_from_dict", "scene_hash", "scene_to_dict"]


def _vector(n: int, about: str, item: Number = Number()) -> List:
    return List(item, length=n, about=about)


_STATIC_CLASSES = tuple(c for c in CLASS_IDS if c not in PARTICIPANT_CLASSES + ("sky",))
_WAYPOINT = Fields({
    "t": Field(Number(), doc="time, seconds (strictly increasing along the list)"),
    "xyz": Field(_vector(3, "[x, y, z], 3 finite numbers"), doc="position, metres (world)"),
    "yaw_deg": Field(Number(), 0.0, doc="heading, degrees about +z"),
    "pitch_deg": Field(Number(lo=-90, hi=90), 0.0, doc="degrees, > 0 nose up (strictly within +-90)"),
    "roll_deg": Field(Number(lo=-90, hi=90), 0.0, doc="degrees, > 0 left side up (strictly within +-90)"),
}, extra=False)
_TRAJECTORY = Fields({"waypoints": Field(List(_WAYPOINT, min_len=1), doc="the waypoints, linear in between")},
                     extra=False)
_SHAPE = Fields({
    "kind": Field(Str(choices=tuple(SHAPE_SIZES)), doc="the shape (`SHAPE_SIZES`)"),
    "size": Field(List(Number(positive=True), about="a list of positive finite numbers"), [],
                  doc="metres, as many as the kind has (`SHAPE_SIZES`; none for `mesh`)"),
    "mesh": Field(Nullable(Str()), None, doc="the mesh file of kind `mesh` (relative to the scene file), only there"),
}, extra=False)
_COLOR = _vector(3, "[r, g, b], 3 numbers in 0..1", Number(lo=0, hi=1))
_MATERIAL = Fields({
    "texture": Field(Str(choices=TEXTURE_NAMES), "plain", doc="a procedural texture"),
    "color": Field(_COLOR, [0.6, 0.6, 0.6], doc="linear RGB, times the texture"),
    "seed": Field(Int(integral_float=True), 0, doc="the texture's variant"),
    "uv_scale": Field(_vector(2, "[u, v], 2 finite numbers"), [1.0, 1.0], doc="metres per texture unit (non-zero)"),
    "uv_offset": Field(_vector(2, "[u, v], 2 finite numbers"), [0.0, 0.0], doc="texture offset"),
}, extra=False)
_CAMERA = Fields({
    "name": Field(Str(pattern=r"[\w-]+", meaning="letters, digits, '-' or '_'"), doc="the camera's name (unique)"),
    "xyz": Field(_vector(3, "[x, y, z], 3 finite numbers"), [1.5, 0.0, 1.6], doc="position in the ego frame"),
    "yaw_deg": Field(Number(), 0.0, doc="0 forward, 90 left, 180 back, -90 right"),
    "pitch_deg": Field(Number(), 0.0, doc="> 0 looks up"),
    "hfov_deg": Field(Number(lo=1, hi=170), 90.0, doc="horizontal field of view (not used with fx, fy, cx, cy)"),
    "width": Field(Int(2, integral_float=True), 480, doc="image width, pixels"),
    "height": Field(Int(2, integral_float=True), 270, doc="image height, pixels"),
    **{k: Field(Nullable(Number(positive=k in ("fx", "fy"))), None,
                doc=f"{what}, pixels (OpenCV; all four of fx, fy, cx, cy or none)")
       for k, what in (("fx", "focal length in x"), ("fy", "focal length in y"), ("cx", "principal point x"),
                       ("cy", "principal point y"))},
    "rgb_supersampling": Field(Int(1, 4, integral_float=True), 1, doc="s x s RGB samples per pixel"),
    "exposure_ev": Field(Number(lo=-8, hi=8), 0.0, doc="camera model: RGB exposure, stops"),
    "vignetting": Field(Number(lo=0, hi=1), 0.0, doc="camera model: cos^4 fall-off strength"),
    "noise": Field(Number(lo=0, hi=0.5), 0.0, doc="camera model: sensor noise"),
}, extra=False)
_LIGHTING = Fields({
    "sun_direction": Field(_vector(3, "[x, y, z], 3 finite numbers"), [0.4, 0.3, 0.85],
                       doc="towards the sun (non-zero)"),
    "sun_intensity": Field(Number(), 3.0, doc="the sun's strength"),
    "ambient": Field(Number(), 0.35, doc="ambient light"),
    "sky_color": Field(_vector(3, "[r, g, b], 3 finite numbers"), [0.62, 0.75, 0.92], doc="the sky's colour"),
    "sun_color": Field(_COLOR, [1.0, 1.0, 1.0], doc="the sun's colour"),
    "shadows": Field(Int(0, 1, integral_float=True), 0, doc="1: the sun casts shadows (RGB only)"),
    "fog_density": Field(Number(lo=0, hi=1), 0.0, doc="fog per metre, below 1 (RGB only)"),
    "fog_color": Field(_COLOR, [0.75, 0.78, 0.8], doc="the fog's colour"),
}, extra=False)
_BACKGROUND = Fields({
    "class_name": Field(Str(choices=_STATIC_CLASSES), doc="a static class of docs/classes.md"),
    "shape": Field(_SHAPE, doc="the geometry, in the item's frame"),
    "material": Field(_MATERIAL, Absent("plain grey"), doc="the surface's look"),
    "xyz": Field(_vector(3, "[x, y, z], 3 finite numbers"), [0.0, 0.0, 0.0], doc="position, metres"),
    "yaw_deg": Field(Number(), 0.0, doc="heading, degrees"),
    "bend": Field(Nullable(_vector(3, "[x_end, radius, side], 3 finite numbers")), None,
                  doc="a slab or box bent with a curved street (radius > 0, side 1 or -1)"),
}, extra=False)
_OBJECT = Fields({
    "instance_id": Field(Int(1, MAX_INSTANCE_ID, integral_float=True), doc="the instance id (unique)"),
    "class_name": Field(Str(choices=PARTICIPANT_CLASSES), doc="a traffic participant's class"),
    "shape": Field(_SHAPE, doc="the geometry, in the object's frame"),
    "trajectory": Field(_TRAJECTORY, doc="where it is when; it exists from its first to its last waypoint"),
    "material": Field(_MATERIAL, Absent("plain grey"), doc="the surface's look"),
    "motion": Field(Str(choices=MOTIONS), "rigid", doc="`articulated`: its wheels and limbs move too"),
}, extra=False)

#: every key of a scene file (``asdflow-scene/1``) as :func:`load_scene` checks it, before the
#: records' own rules (a shape's size per kind, waypoint times, unique ids and names, the rig
#: trajectory covering every frame, ...)
SCENE_YAML = Fields({
    "format": Field(Str(choices=(SCENE_FORMAT,)), SCENE_FORMAT, doc="the format"),
    "name": Field(Str(pattern=r"(?!\.)[^/]+", meaning="a plain file name (no '/', not starting with '.')"),
                  doc="the sequence's name"),
    "seed": Field(Nullable(Int(integral_float=True)), None, doc="the town's seed (null: written by hand)"),
    "frame_rate_hz": Field(Number(positive=True), 10.0, doc="frames per second"),
    "n_frames": Field(Int(2, integral_float=True), 10, doc="how many frames"),
    "lighting": Field(_LIGHTING, Absent("the defaults below"), doc="sun, sky, shadows and fog"),
    "rig": Field(Fields({
        "trajectory": Field(_TRAJECTORY, doc="the ego vehicle's, covering every frame"),
        "cameras": Field(List(_CAMERA), Absent("the preset's"), doc="the cameras it carries"),
        "preset": Field(Nullable(Str(choices=tuple(RIG_PRESETS))), None,
                        doc="a rig preset, whose cameras are used where `cameras` is left out"),
        "baseline": Field(Nullable(Number(positive=True)), None,
                          doc="metres: a stereo rig, a camera `{name}_right` this far along each camera's +x axis"),
    }, extra=False), doc="the ego vehicle and its cameras"),
    "background": Field(List(_BACKGROUND), [], doc="static items"),
    "objects": Field(List(_OBJECT), [], doc="traffic participants"),
}, extra=False)


def scene_to_dict(scene: Scene) -> dict:
    """Plain dict (lists, numbers, strings) of a scene: the file layout of :mod:`asdflow_gt.render.scene`. An
    object's ``motion`` is left out where it is the default ('rigid'), so scenes written before
    articulation existed keep their files and hashes."""
    data = to_dict(scene)
    data["objects"] = [{k: v for k, v in o.items() if not (k == "motion" and v == "rigid")}
                       for o in data["objects"]]
    return data


def scene_from_dict(data: dict, where: str = "") -> Scene:
    """Inverse of :func:`scene_to_dict`; raises ``ValueError`` naming the offending key."""
    return from_dict(Scene, data, where)


def scene_hash(scene: Scene) -> str:
    """sha256 (first 16 hex digits) of the scene's canonical JSON, each mesh file path replaced by
    the sha256 of the file's bytes: the same scene gives the same hash wherever its files lie."""
    return short_hash(_map_meshes(scene_to_dict(scene), _file_digest))


def _file_digest(path: str) -> str:
    p = Path(path)
    return "sha256:" + hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else path


def _map_meshes(data: dict, fn) -> dict:
    """``data`` (a scene dict) with ``fn(path)`` for the mesh of every item whose shape has one."""
    def item(x):
        if x["shape"].get("mesh") is None:
            return x
        return {**x, "shape": {**x["shape"], "mesh": fn(x["shape"]["mesh"])}}
    return {**data, "background": [item(x) for x in data["background"]],
            "objects": [item(x) for x in data["objects"]]}


def load_scene(path) -> Scene:
    """Read a scene file (``.yaml``/``.yml`` or ``.json``); mesh paths become absolute (relative
    to the file). Raises :class:`InputError` naming the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise InputError("scene file is missing", path)
    kind = "JSON" if path.suffix.lower() == ".json" else "YAML"
    text = read_text(path, kind)
    if kind == "YAML":
        check_nesting(text, path)
    try:
        data = json.loads(text) if kind == "JSON" else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError) as exc:        # ValueError: JSON's errors, an integer of too many digits
        first = parse_problem(exc) if isinstance(exc, ValueError) else (str(exc).splitlines()[0] if str(exc)
                                                                         else type(exc).__name__)
        raise InputError(f"not valid {kind} ({first})", path) from None
    except RecursionError:
        raise InputError(f"not valid {kind} here (nested too deeply)", path) from None
    if data is None:
        raise InputError("the scene file is empty (expected a mapping of scene settings: name, rig, "
                         "objects, ...)", path)
    if not isinstance(data, dict):
        raise InputError(f"expected a mapping at the top level, got {type(data).__name__}", path)
    validate(data, SCENE_YAML, path, what="a mapping of scene settings")
    try:
        scene = scene_from_dict(data)
    except ValueError as exc:
        raise InputError(str(exc), path) from None
    return _resolve_meshes(scene, path)


def _resolve_meshes(scene: Scene, path: Path) -> Scene:
    """Mesh paths made absolute (relative to the scene file ``path``) and each mesh read once (its
    triangles are cached for the render): a missing or unreadable mesh names the scene file and key."""

    def fix(x, key):
        if x.shape.kind != "mesh":
            return x
        p = Path(x.shape.mesh)
        p = p if p.is_absolute() else (path.parent / p).resolve()
        if not p.is_file():
            raise InputError(f"{key}: mesh file {x.shape.mesh!r} is missing (looked for {p})", path)
        x = dataclasses.replace(x, shape=dataclasses.replace(x.shape, mesh=str(p)))
        try:
            read_mesh(p)
        except InputError as exc:
            raise InputError(f"{key}: {exc.message} ({p})", path) from None
        return x
    return dataclasses.replace(
        scene, background=tuple(fix(b, f"background[{i}].shape.mesh") for i, b in enumerate(scene.background)),
        objects=tuple(fix(o, f"objects[{i}].shape.mesh") for i, o in enumerate(scene.objects)))


def save_scene(scene: Scene, path) -> Path:
    """Write a scene file (YAML unless the extension is ``.json``), atomically. Mesh paths are
    written relative to the file's folder, so the file and its meshes can move together."""
    path = Path(path)
    base = path.parent.resolve()
    body = _map_meshes(scene_to_dict(scene), lambda m: Path(os.path.relpath(Path(m).resolve(), base)).as_posix())
    data = {"format": body.pop("format"), **body}
    if path.suffix.lower() == ".json":
        text = json.dumps(data, indent=1, sort_keys=False) + "\n"
    else:
        text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120)
    return write_file(path, text)
