"""Scene -> geometry: the one place both renderers take what they draw from.

:func:`scene_nodes` turns a :class:`~asdflow_gt.render.scene.Scene` into nodes of triangles
(:class:`NodeSpec` of :class:`PrimitiveSpec`) in the item's frame, with a *plane id* for every
planar face group of every item (background items first, then the objects in scene order) and the
look-up tables plane id -> instance / semantic id / moving piece. The pyrender backend
(:mod:`.gl`) draws these nodes; the Blender bridge (:mod:`asdflow_gt.blender.town`) writes the
same triangles into its scene description, so both renderers see one geometry. Plane ids travel
as 24-bit colours of an unlit pass (:func:`id_colors` / :func:`decode_ids`).

Articulated objects: each moving piece (a limb, a wheel: :func:`.shapes.articulated_parts`) is a
node of its own, its vertices relative to its pivot; :func:`item_from_piece` places it after a
distance travelled, :func:`moved_points` moves points of the object's pieces between two
distances.

:func:`capture_info` is the ``capture.json`` both renderers write for a scene, and
:class:`RenderedSequence` what either returns.
"""
from __future__ import annotations

import dataclasses
from collections import defaultdict
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .. import __version__
from ..capture.records import CaptureInfo, InMemoryCapture
from ..errors import InputError
from ..geometry import invert_pose, transform_points
from .scene import CLASS_IDS, PARTICIPANT_CLASSES, SKY_ID, Scene
from .scene.bend import Bend
from .scene.files import scene_hash
from .shapes import articulated_parts, bent_parts, hull_points, part_material, shape_parts, unique_rows

__all__ = ["MAX_PLANES", "NodeSpec", "PrimitiveSpec", "RenderedSequence", "SceneNodes", "bounding_box", "capture_info", "decode_ids",
           "id_colors", "item_from_piece", "moved_points", "plane_groups", "scene_nodes"]

class _Items(NamedTuple):
    """What :func:`scene_nodes` reads of a scene."""
    background: tuple
    objects: tuple


#: plane ids are 24-bit colours of the id pass
MAX_PLANES = (1 << 24) - 1



@dataclass(frozen=True)
class PrimitiveSpec:
    """Triangles of one material: vertices/normals (N, 3) float32, faces (M, 3) uint32, texture
    coordinates uv (N, 2) float32 and the procedural ``texture`` (name, seed) or None, per-vertex
    ``colors`` (N, 3) float32 0..1 or None, and a ``color`` factor (3,) multiplying both."""
    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    texture: tuple | None = None
    colors: np.ndarray | None = None
    color: tuple = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class NodeSpec:
    """One node of the scene: ``key`` (hashable), its primitives, initial pose (4, 4)."""
    key: object
    primitives: tuple
    pose: np.ndarray


def id_colors(ids) -> np.ndarray:
    """Per-vertex colours (n, 3) float32 of the 24-bit ids (n,) that a FLAT pass writes back
    exactly (8-bit channels: c / 255 rounds to c)."""
    i = np.asarray(ids, np.int64)
    if i.size and (i.min() <= 0 or i.max() >= 1 << 24):
        raise ValueError(f"ids must be 1 .. 2^24 - 1, got {i.min()} .. {i.max()}")
    c = np.stack([i & 255, (i >> 8) & 255, (i >> 16) & 255], axis=-1).astype(np.float32)
    return c / np.float32(255)


def decode_ids(color: np.ndarray) -> np.ndarray:
    """(h, w) uint32 ids of a FLAT pass over id-coloured nodes (0 = nothing)."""
    c = color[..., :3].astype(np.uint32)
    return c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16)


@dataclass
class RenderedSequence:
    """The renderer's output: the capture; the plane-id map (H, W) uint32 of every (frame, camera)
    (0 = sky; one id per planar face group of one item, see :func:`scene_nodes`); seconds per
    pass; render statistics (crops, znear, optional crop vs full-frame comparison); ``scene_rgb``:
    the RGB (H, W, 3) uint8 of every (frame, camera) whose camera has a camera model
    (:mod:`.finish`), as rendered, before the model (what the photometric check warps)."""
    capture: InMemoryCapture
    surfaces: dict
    seconds: dict
    stats: dict = field(default_factory=dict)
    scene_rgb: dict = field(default_factory=dict)


def bounding_box(points: np.ndarray) -> np.ndarray:
    """(2, 3): the min and max corner of points (N, 3)."""
    return np.stack([points.min(axis=0), points.max(axis=0)])


def _transformed(part, world_from_item: np.ndarray):
    R, t = world_from_item[:3, :3], world_from_item[:3, 3]
    v = (part.vertices.astype(np.float64) @ R.T + t).astype(np.float32)
    n = (part.normals.astype(np.float64) @ R.T).astype(np.float32)
    return v, n


def _merged(pieces, texture=None) -> PrimitiveSpec:
    """One primitive from (vertices, normals, uv, colors) pieces."""
    verts, norms, uvs, cols, faces = [], [], [], [], []
    off = 0
    for v, n, uv, c in pieces:
        verts.append(v)
        norms.append(n)
        uvs.append(uv)
        cols.append(c)
        faces.append(np.arange(off, off + len(v), dtype=np.uint32).reshape(-1, 3))
        off += len(v)
    return PrimitiveSpec(np.concatenate(verts), np.concatenate(norms), np.concatenate(faces),
                         np.concatenate(uvs), texture, np.concatenate(cols))


def plane_groups(vertices: np.ndarray) -> np.ndarray:
    """Index (M,) of the plane of each triangle of flat-shaded ``vertices`` (3 M, 3): triangles
    whose unit normal and offset agree to 1e-5 share an index (0 .. P-1, in order of appearance)."""
    tri = vertices.astype(np.float64).reshape(-1, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    d = np.einsum("ij,ij->i", n, tri[:, 0])
    key = np.round(np.column_stack([n, d]) * 1e5).astype(np.int64)
    _, first, inverse = unique_rows(key)
    order = np.argsort(np.argsort(first))      # renumber by first appearance (deterministic)
    return order[inverse]


@dataclass(frozen=True)
class SceneNodes:
    """What the renderer holds for a scene.

    ``nodes``: ``"bg"`` (every background item merged in world coordinates, one primitive per
    texture, material colours as vertex colours) and ``"bg_ids"`` (the same triangles coloured by
    plane id), and per object ``("obj", id)`` (one primitive per material role) and
    ``("obj_ids", id)`` (one primitive coloured by plane id). Plane ids number the planar face
    groups of each item (1, 2, ...; background items first, then objects in scene order).
    ``instance_lut``/``semantic_lut``: plane id -> instance id (uint32, 0 = background) / semantic
    id (uint16, index 0 = sky). ``background_boxes`` (N, 2, 3): world bounding box of each
    background item. ``hulls``: instance id -> (vertices, edges) of the object's mesh (of its
    static pieces, for an articulated object).

    Articulated objects also have ``("obj", id, k)`` / ``("obj_ids", id, k)`` for their moving
    piece k = 1, 2, ...: ``joints`` (id -> the pieces' :class:`~.shapes.Joint`), ``part_hulls``
    (id -> (vertices, edges) per piece, relative to its pivot, as its nodes' vertices) and ``part_lut`` (plane id -> piece, 0 = a
    static piece). ``object_keys``: id -> (visible node keys, id node keys) of every object."""
    nodes: tuple
    instance_lut: np.ndarray
    semantic_lut: np.ndarray
    background_boxes: np.ndarray
    hulls: dict
    object_keys: dict = field(default_factory=dict)
    joints: dict = field(default_factory=dict)
    part_hulls: dict = field(default_factory=dict)
    part_lut: np.ndarray | None = None


class _PlaneIds:
    """Numbers the planar face groups of one item after another (1, 2, ...) and records the
    instance and semantic id of each (index 0: sky)."""

    def __init__(self):
        self.instance, self.semantic, self.part = [0], [SKY_ID], [0]
        self.next_id = 1

    def colors(self, vertices: np.ndarray, instance_id: int, semantic_id: int, part: int = 0) -> np.ndarray:
        """Per-vertex id colours (3 M, 3) float32 of an item's flat-shaded ``vertices`` (3 M, 3);
        ``part``: the moving piece of an articulated object they belong to (0 = none)."""
        groups = plane_groups(vertices)
        n = int(groups.max()) + 1
        if self.next_id + n > MAX_PLANES:
            raise InputError(f"the scene has more than {MAX_PLANES} planar faces; the id pass holds 24 bits")
        self.instance.extend([instance_id] * n)
        self.semantic.extend([semantic_id] * n)
        self.part.extend([part] * n)
        colors = id_colors(np.repeat(self.next_id + groups, 3))
        self.next_id += n
        return colors


def _background_nodes(scene: Scene, planes: _PlaneIds) -> tuple[list, list]:
    """The ``"bg"`` and ``"bg_ids"`` nodes (none without background) and the world bounding box
    (2, 3) of each background item."""
    by_texture: dict = defaultdict(list)
    id_pieces, boxes = [], []
    for item in scene.background:
        item_pts, verts, norms, uvs = [], [], [], []
        if item.bend is None:
            parts = [(p, *_transformed(p, item.world_from_item)) for p in shape_parts(item.shape, item.material)]
        else:       # a bent slab: world coordinates already
            parts = [(p, p.vertices, p.normals) for p in bent_parts(item.shape, item.material, item.world_from_item,
                                                                    Bend(*item.bend))]
        for part, v, n in parts:
            mat = part_material(part.role, item.material)
            item_pts.append(v)
            col = np.broadcast_to(np.asarray(mat.color, np.float32), (len(v), 3))
            by_texture[(mat.texture, mat.seed)].append((v, n, part.uv, col))
            verts.append(v), norms.append(n), uvs.append(part.uv)
        v = np.concatenate(verts)
        id_pieces.append((v, np.concatenate(norms), np.concatenate(uvs),
                          planes.colors(v, 0, CLASS_IDS[item.class_name])))
        boxes.append(bounding_box(np.concatenate(item_pts).astype(np.float64)))
    nodes = []
    if scene.background:
        nodes.append(NodeSpec("bg", tuple(_merged(by_texture[k], k) for k in sorted(by_texture)), np.eye(4)))
        nodes.append(NodeSpec("bg_ids", (_merged(id_pieces),), np.eye(4)))
    return nodes, boxes


def _piece_nodes(key: tuple, parts, ob, pose, planes: _PlaneIds, part: int = 0) -> tuple[NodeSpec, NodeSpec]:
    """The visible and id nodes (keys ``("obj", *key)``, ``("obj_ids", *key)``) of mesh ``parts``."""
    prims = []
    for p in parts:
        mat = part_material(p.role, ob.material)
        prims.append(PrimitiveSpec(p.vertices, p.normals, p.faces, p.uv, (mat.texture, mat.seed), None, mat.color))
    v = np.concatenate([p.vertices for p in parts])
    ids = _merged([(v, np.concatenate([p.normals for p in parts]), np.concatenate([p.uv for p in parts]),
                    planes.colors(v, ob.instance_id, ob.class_id, part))])
    return NodeSpec(("obj",) + key, tuple(prims), pose), NodeSpec(("obj_ids",) + key, (ids,), pose)


def _object_nodes(ob, planes: _PlaneIds) -> tuple[list, tuple, tuple]:
    """The nodes of one object at its first pose (``("obj", id)``, ``("obj_ids", id)``, and those
    of each moving piece of an articulated object), its hull and its moving pieces
    ((Joint, hull) each; none for a rigid object)."""
    traj = ob.trajectory
    pose = traj.pose(traj.waypoints[0].t)
    # an articulated object that never moves (a parked car, a person standing) keeps its rest
    # pose throughout: it is drawn, and captured, exactly as a rigid one
    moves = ob.motion == "articulated" and traj.distance(traj.waypoints[-1].t) > 0
    static, moving = (articulated_parts(ob.shape, ob.material) if moves
                      else (shape_parts(ob.shape, ob.material), ()))
    nodes = list(_piece_nodes((ob.instance_id,), static, ob, pose, planes))
    pieces = []
    for k, (joint, parts) in enumerate(moving, start=1):
        # a piece's vertices relative to its pivot: its node then sits at the pivot, and the draw
        # order (far to near by node position) never ties it with the object's other nodes, which
        # would leave the winner of an exact depth tie (where pieces meet) to chance
        pivot = np.asarray(joint.pivot, np.float32)
        local = tuple(dataclasses.replace(p, vertices=p.vertices - pivot) for p in parts)
        nodes += _piece_nodes((ob.instance_id, k), local, ob, pose, planes, part=k)
        pieces.append((joint, hull_points(local)))
    return nodes, hull_points(static), tuple(pieces)


def moved_points(points_obj: np.ndarray, part: np.ndarray, joints: tuple, distance0: float,
                 distance1: float) -> np.ndarray:
    """Points (N, 3) float64 of an articulated object, in its frame, at distance0 (travelled) ->
    where the same points of its pieces are at distance1: piece ``part[i]`` (0 = static, k = the
    k-th of ``joints``) turns by ``item_from_part(distance1) @ part_from_item(distance0)``."""
    out = np.array(points_obj, np.float64)
    for k, joint in enumerate(joints, start=1):
        sel = part == k
        if sel.any():
            move = joint.item_from_part(distance1) @ invert_pose(joint.item_from_part(distance0))
            out[sel] = transform_points(move, out[sel])
    return out


def scene_nodes(scene: Scene) -> SceneNodes:
    """Everything the renderer draws of ``scene`` (see :class:`SceneNodes`); plane ids number the
    background items first, then the objects in scene order. They depend on the scene's items
    only (not on its cameras, frames or lighting), and the last scene's are kept: rendering the
    same town again in a process (another camera set, both renderers) builds them once. The
    result is shared: treat it as read-only. A new scene's are built after the last one's are let
    go, so that two towns' geometry is never held at once."""
    key = _Items(scene.background, scene.objects)
    if _LAST and _LAST[0] == key:
        return _LAST[1]
    _LAST.clear()
    nodes = _scene_nodes(key)
    _LAST[:] = [key, nodes]
    return nodes


#: [the items, their SceneNodes] of the last scene_nodes call (empty before the first)
_LAST: list = []


def _scene_nodes(scene: "_Items") -> SceneNodes:
    planes = _PlaneIds()
    nodes, boxes = _background_nodes(scene, planes)
    hulls, keys, joints, part_hulls = {}, {}, {}, {}
    for ob in scene.objects:
        obj_nodes, hulls[ob.instance_id], pieces = _object_nodes(ob, planes)
        nodes += obj_nodes
        keys[ob.instance_id] = (tuple(n.key for n in obj_nodes[0::2]), tuple(n.key for n in obj_nodes[1::2]))
        if pieces:
            joints[ob.instance_id] = tuple(j for j, _ in pieces)
            part_hulls[ob.instance_id] = tuple(h for _, h in pieces)
    return SceneNodes(tuple(nodes), np.asarray(planes.instance, np.uint32), np.asarray(planes.semantic, np.uint16),
                      np.stack(boxes) if boxes else np.zeros((0, 2, 3)), hulls, keys, joints, part_hulls,
                      np.asarray(planes.part, np.uint16))


def capture_info(scene: Scene) -> CaptureInfo:
    """``capture.json`` of a rendered scene (classes = the participant rows of the table)."""
    cams = {c.name: c.intrinsics for c in scene.rig.cameras}
    return CaptureInfo(sequence=scene.name, cameras=cams,
                       frames=[scene.frame_name(i) for i in range(scene.n_frames)],
                       classes={CLASS_IDS[c]: c for c in PARTICIPANT_CLASSES}, depth="z",
                       frame_rate_hz=scene.frame_rate_hz,
                       extra={"generator": f"asdflow-gt {__version__} render", "seed": scene.seed,
                              "config_hash": scene_hash(scene)})


def item_from_piece(joint, distance: float) -> np.ndarray:
    """(4, 4): a moving piece's node coordinates (relative to its pivot) -> the item's, after
    ``distance`` metres travelled."""
    m = joint.item_from_part(distance).copy()
    m[:3, 3] += m[:3, :3] @ np.asarray(joint.pivot, np.float64)
    return m
