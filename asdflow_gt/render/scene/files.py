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
from ...io.jsonio import read_text
from .description import Scene
from .mesh_files import read_mesh
from .serde import from_dict

__all__ = ["load_scene", "save_scene", "scene_from_dict", "scene_hash", "scene_to_dict"]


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
    try:
        data = json.loads(text) if kind == "JSON" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"not valid {kind} ({first})", path) from None
    except RecursionError:
        raise InputError(f"not valid {kind} here (nested too deeply)", path) from None
    if data is None:
        raise InputError("the scene file is empty (expected a mapping of scene settings: name, rig, "
                         "objects, ...)", path)
    if not isinstance(data, dict):
        raise InputError(f"expected a mapping at the top level, got {type(data).__name__}", path)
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
