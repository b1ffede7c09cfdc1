"""Scene -> capture: every pass the ground truth needs, per camera and frame.

Per camera and frame, with MSAA off (see :mod:`.backend`):

1. *full*: an unlit (FLAT) pass over id-coloured copies of the meshes gives the full-scene z-depth
   and a *plane id* per pixel (every planar face group of every object and background item has
   its own 24-bit id), from which the instance map (0 = background) and the semantic map
   (``scene.CLASS_IDS``; sky = 23 where nothing was hit) are looked up; the plane ids themselves
   tell the consistency check where depth is exactly affine in inverse;
2. *rgb*: the lit, textured meshes;
3. *background*: depth of the empty scene (every traffic participant hidden);
4. *objects*: each participant in view alone, rendered only inside its projected bounding box
   (a scissor window of the full-frame camera, see :mod:`.backend`: bit-identical to the same
   pixels of a full-frame render, at the cost of the window), never a full frame per object. The
   box is the projection of the object's mesh clipped at the near plane, one pixel wider on each
   side; an object mask that reaches an inner edge of its box is a renderer error.

Objects whose box is empty (out of view) are hidden in every pass of that view.

Near plane: the depth-buffer error grows as z^2 / znear, so each view uses the largest znear that
clips nothing in view: ``margin * D * cos(a)``, with D the distance from the camera centre to the
nearest bounding box of any item and a the angle between the optical axis and the image corner
(a point in view at distance >= D has z >= D cos a), clamped to ``[znear_min, znear_max]``. zfar
lies beyond the farthest bounding-box corner. All passes of one view share these planes.
"""
from __future__ import annotations

import logging
import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..capture.records import (CameraFrame, CaptureInfo, FramePoses, InMemoryCapture, ObjectDepth,
                               ObjectPose)
from ..errors import InputError
from ..geometry import invert_pose, project, transform_points
from .backend import NodeSpec, PrimitiveSpec, SceneRenderer, View, id_colors
from .meshes import hull_points, part_material, shape_parts
from .scene import CLASS_IDS, PARTICIPANT_CLASSES, SKY_ID, Scene, scene_hash

log = logging.getLogger(__name__)

#: plane ids are 24-bit colours of the id pass
MAX_PLANES = (1 << 24) - 1


@dataclass(frozen=True)
class RenderOptions:
    """Tuning of the render stage (keyword-only wherever it is taken)."""
    znear_min: float = 0.05       # metres
    znear_max: float = 2.0        # metres
    near_margin: float = 0.9
    compare_full_frame: bool = False   # also render every object of frame 0 at full frame, compare

    def __post_init__(self):
        if not 0 < self.znear_min <= self.znear_max:
            raise ValueError("need 0 < znear_min <= znear_max")
        if not 0 < self.near_margin <= 1:
            raise ValueError("near_margin must be in (0, 1]")


@dataclass
class RenderedSequence:
    """The renderer's output: the capture; the plane-id map (H, W) uint32 of every (frame, camera)
    (0 = sky; one id per planar face group of one item, see :func:`scene_nodes`); seconds per
    pass; render statistics (crops, znear, optional crop vs full-frame comparison)."""
    capture: InMemoryCapture
    surfaces: dict
    seconds: dict
    stats: dict = field(default_factory=dict)


# -- geometry helpers ------------------------------------------------------------------------------

def _box_of(points: np.ndarray) -> np.ndarray:
    return np.stack([points.min(axis=0), points.max(axis=0)])


def _corners(points: np.ndarray) -> np.ndarray:
    lo, hi = points.min(axis=0), points.max(axis=0)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def near_far(boxes: np.ndarray, world_from_camera: np.ndarray, K: np.ndarray, width: int, height: int,
             options: RenderOptions) -> tuple[float, float]:
    """(znear, zfar) of one view from the world bounding boxes (N, 2, 3) of every item in it
    (N = 0, an empty world: ``znear_max`` and twice that; nothing is drawn)."""
    if len(boxes) == 0:
        return options.znear_max, 2 * options.znear_max
    c = world_from_camera[:3, 3]
    gap = np.maximum(np.maximum(boxes[:, 0] - c, 0), c - boxes[:, 1])
    d_min = float(np.linalg.norm(gap, axis=1).min())
    far = np.maximum(np.abs(boxes[:, 0] - c), np.abs(boxes[:, 1] - c))
    d_max = float(np.linalg.norm(far, axis=1).max())
    ex = max(abs(-0.5 - K[0, 2]), abs(width - 0.5 - K[0, 2])) / K[0, 0]
    ey = max(abs(-0.5 - K[1, 2]), abs(height - 0.5 - K[1, 2])) / K[1, 1]
    cos_a = 1.0 / np.sqrt(1.0 + ex * ex + ey * ey)
    safe = options.near_margin * d_min * cos_a
    if safe < options.znear_min:
        log.warning("geometry %.3f m from the camera: znear clamped to %.3f m (it may be clipped)",
                    d_min, options.znear_min)
    znear = float(np.clip(safe, options.znear_min, options.znear_max))
    return znear, max(1.05 * d_max + 1.0, 2 * znear)


def projected_bbox(points_obj: np.ndarray, edges: np.ndarray, cam_from_obj: np.ndarray, K: np.ndarray,
                   znear: float, width: int, height: int):
    """Pixel window (x0, y0, x1, y1), exclusive ends, covering every pixel centre that the mesh
    (vertices (N, 3), edges (E, 2), clipped at z = znear) can cover, one pixel wider on each side;
    None when out of view."""
    p = transform_points(cam_from_obj, points_obj)
    z = p[:, 2]
    front = z >= znear
    pts = [p[front]]
    a, b = edges[:, 0], edges[:, 1]
    cross = front[a] != front[b]
    if cross.any():
        a, b = a[cross], b[cross]
        s = (znear - z[a]) / (z[b] - z[a])
        pts.append(p[a] + s[:, None] * (p[b] - p[a]))
    pts = np.concatenate(pts)
    if len(pts) == 0:
        return None
    u, v, _ = project(pts, K)
    x0 = max(0, int(np.floor(u.min())) - 1)
    y0 = max(0, int(np.floor(v.min())) - 1)
    x1 = min(width, int(np.ceil(u.max())) + 2)
    y1 = min(height, int(np.ceil(v.max())) + 2)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


# -- scene -> nodes --------------------------------------------------------------------------------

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
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))      # renumber by first appearance (deterministic)
    return order[inverse.ravel()]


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
    background item. ``hulls``: instance id -> (vertices, edges) of the object's mesh."""
    nodes: tuple
    instance_lut: np.ndarray
    semantic_lut: np.ndarray
    background_boxes: np.ndarray
    hulls: dict


def scene_nodes(scene: Scene) -> SceneNodes:
    by_texture: dict = defaultdict(list)
    id_pieces, boxes, inst, sem = [], [], [0], [SKY_ID]
    next_id = 1

    def take(vertices, instance_id, semantic_id):
        nonlocal next_id
        groups = plane_groups(vertices)
        n = int(groups.max()) + 1
        if next_id + n > MAX_PLANES:
            raise InputError(f"the scene has more than {MAX_PLANES} planar faces; the id pass holds 24 bits")
        inst.extend([instance_id] * n)
        sem.extend([semantic_id] * n)
        colors = id_colors(np.repeat(next_id + groups, 3))
        next_id += n
        return colors

    for item in scene.background:
        item_pts, verts, norms, uvs = [], [], [], []
        for part in shape_parts(item.shape, item.material):
            mat = part_material(part.role, item.material)
            v, n = _transformed(part, item.world_from_item)
            item_pts.append(v)
            col = np.broadcast_to(np.asarray(mat.color, np.float32), (len(v), 3))
            by_texture[(mat.texture, mat.seed)].append((v, n, part.uv, col))
            verts.append(v), norms.append(n), uvs.append(part.uv)
        v = np.concatenate(verts)
        id_pieces.append((v, np.concatenate(norms), np.concatenate(uvs), take(v, 0, CLASS_IDS[item.class_name])))
        boxes.append(_box_of(np.concatenate(item_pts).astype(np.float64)))
    nodes = []
    if scene.background:
        nodes.append(NodeSpec("bg", tuple(_merged(by_texture[k], k) for k in sorted(by_texture)), np.eye(4)))
        nodes.append(NodeSpec("bg_ids", (_merged(id_pieces),), np.eye(4)))
    hulls = {}
    for ob in scene.objects:
        parts = shape_parts(ob.shape, ob.material)
        pose = ob.trajectory.pose(ob.trajectory.waypoints[0].t)
        prims = []
        for part in parts:
            mat = part_material(part.role, ob.material)
            prims.append(PrimitiveSpec(part.vertices, part.normals, part.faces, part.uv,
                                       (mat.texture, mat.seed), None, mat.color))
        nodes.append(NodeSpec(("obj", ob.instance_id), tuple(prims), pose))
        v = np.concatenate([p.vertices for p in parts])
        ids = _merged([(v, np.concatenate([p.normals for p in parts]), np.concatenate([p.uv for p in parts]),
                        take(v, ob.instance_id, ob.class_id))])
        nodes.append(NodeSpec(("obj_ids", ob.instance_id), (ids,), pose))
        hulls[ob.instance_id] = hull_points(parts)
    return SceneNodes(tuple(nodes), np.asarray(inst, np.uint32), np.asarray(sem, np.uint16),
                      np.stack(boxes) if boxes else np.zeros((0, 2, 3)), hulls)


def capture_info(scene: Scene) -> CaptureInfo:
    """``capture.json`` of a rendered scene (classes = the participant rows of the table)."""
    cams = {c.name: c.intrinsics for c in scene.rig.cameras}
    return CaptureInfo(sequence=scene.name, cameras=cams,
                       frames=[scene.frame_name(i) for i in range(scene.n_frames)],
                       classes={CLASS_IDS[c]: c for c in PARTICIPANT_CLASSES}, depth="z",
                       frame_rate_hz=scene.frame_rate_hz,
                       extra={"generator": f"asdflow-gt {__version__} render", "seed": scene.seed,
                              "config_hash": scene_hash(scene)})


class _Timer:
    def __init__(self):
        self.seconds = defaultdict(float)
        self.calls = defaultdict(int)

    def __call__(self, stage, fn, *args):
        t = time.perf_counter()
        out = fn(*args)
        self.seconds[stage] += time.perf_counter() - t
        self.calls[stage] += 1
        return out

    def mean(self, stage: str) -> float:
        return self.seconds[stage] / max(self.calls[stage], 1)


# -- rendering -------------------------------------------------------------------------------------

def render_capture(scene: Scene, *, options: RenderOptions = RenderOptions(), progress=None) -> RenderedSequence:
    """Render every pass of every camera and frame of ``scene`` into an in-memory capture.

    ``progress(done, total)`` is called after each (frame, camera)."""
    timer = _Timer()
    t0 = time.perf_counter()
    sn = scene_nodes(scene)
    renderer = SceneRenderer(sn.nodes, sky_color=scene.lighting.sky_color, ambient=scene.lighting.ambient,
                             sun_direction=scene.lighting.sun_direction,
                             sun_intensity=scene.lighting.sun_intensity)
    obj_corners = {k: _corners(v[0]) for k, v in sn.hulls.items()}
    class_of = {ob.instance_id: ob.class_id for ob in scene.objects}
    bg_vis, bg_ids = (["bg"], ["bg_ids"]) if scene.background else ([], [])
    timer.seconds["build_scene"] = time.perf_counter() - t0

    capture = InMemoryCapture(info=capture_info(scene))
    surfaces = {}
    stats = {"crops": 0, "crop_pixels": 0, "object_crops_kept": 0}
    znears, comparison = [], []
    total, done = scene.n_frames * len(scene.rig.cameras), 0
    warm = True     # the first passes build GL objects (shaders, buffers, textures): timed apart
    for i in range(scene.n_frames):
        t = scene.time(i)
        frame = scene.frame_name(i)
        obj_poses = {}
        for ob in scene.objects:
            pose = ob.trajectory.pose(t)
            if pose is not None:
                obj_poses[ob.instance_id] = pose
                renderer.set_pose(("obj", ob.instance_id), pose)
                renderer.set_pose(("obj_ids", ob.instance_id), pose)
        boxes = np.concatenate([sn.background_boxes] +
                               [_box_of(transform_points(p, obj_corners[k]))[None] for k, p in obj_poses.items()])
        world_from_camera = {c.name: scene.world_from_camera(c.name, i) for c in scene.rig.cameras}
        capture.frame_poses[frame] = FramePoses(
            world_from_camera, {k: ObjectPose(p, class_of[k]) for k, p in obj_poses.items()})
        for cam in scene.rig.cameras:
            intr = cam.intrinsics
            K, W, H = intr.K, intr.width, intr.height
            wc = world_from_camera[cam.name]
            znear, zfar = near_far(boxes, wc, K, W, H, options)
            znears.append(znear)
            view = View(K, wc, W, H, znear, zfar)
            cam_from_world = invert_pose(wc)
            in_view = {}
            for oid, pose in obj_poses.items():
                pts, edges = sn.hulls[oid]
                box = projected_bbox(pts, edges, cam_from_world @ pose, K, znear, W, H)
                if box is not None:
                    in_view[oid] = box
            id_keys = bg_ids + [("obj_ids", k) for k in in_view]
            vis_keys = bg_vis + [("obj", k) for k in in_view]
            if warm:
                renderer.show(id_keys)
                timer("warm_up", renderer.ids, view)
                renderer.show(vis_keys)
                timer("warm_up", renderer.rgb, view)
                warm = False
            renderer.show(id_keys)
            sid, depth = timer("full", renderer.ids, view)
            renderer.show(vis_keys)
            rgb = timer("rgb", renderer.rgb, view)
            renderer.show(bg_ids)
            background = timer("background", renderer.depth, view)
            objects = {}
            for oid, box in in_view.items():
                renderer.show([("obj_ids", oid)])
                crop = timer("objects", renderer.depth, view.crop(*box))
                stats["crops"] += 1
                stats["crop_pixels"] += crop.size
                od = ObjectDepth(oid, box[0], box[1], crop).tight()
                if od is None:
                    continue
                _check_inside(od, box, W, H, f"{scene.name}/{frame}/{cam.name}")
                objects[oid] = od
                if options.compare_full_frame and i == 0:
                    comparison.append(_compare(timer("objects_full_frame", renderer.depth, view), od))
            if sid.max() >= len(sn.instance_lut):
                raise RuntimeError(f"{scene.name}/{frame}/{cam.name}: the id pass returned an unknown plane id")
            stats["object_crops_kept"] += len(objects)
            surfaces[(frame, cam.name)] = sid
            capture.frames_by_camera[(frame, cam.name)] = CameraFrame(
                cam.name, frame, intr, depth, sn.instance_lut[sid], background, objects,
                sn.semantic_lut[sid], rgb)
            done += 1
            if progress:
                progress(done, total)
    z = np.asarray(znears)
    stats["znear_m"] = {"min": float(z.min()), "median": float(np.median(z)), "max": float(z.max())}
    stats["passes"] = dict(timer.calls)
    stats["mean_ms"] = {k: round(1000 * timer.mean(k), 3) for k in timer.calls}
    stats["mean_crop_pixels"] = stats["crop_pixels"] / max(stats["crops"], 1)
    stats["full_frame_comparison"] = None
    if comparison:
        stats["full_frame_comparison"] = {
            "objects": len(comparison),
            "mask_mismatch_pixels": int(sum(c[0] for c in comparison)),
            "max_depth_difference_m": float(max(c[1] for c in comparison)),
            "max_relative_depth_difference": float(max(c[2] for c in comparison)),
            "pixels_compared": int(sum(c[4] for c in comparison)),
            "pixels_over_1e-4_relative": int(sum(c[3] for c in comparison)),
            "crop_ms_per_object": round(1000 * timer.mean("objects"), 3),
            "full_frame_ms_per_object": round(1000 * timer.mean("objects_full_frame"), 3)}
    return RenderedSequence(capture, surfaces, dict(timer.seconds), stats)


def _check_inside(od: ObjectDepth, box, W: int, H: int, where: str) -> None:
    x0, y0, x1, y1 = od.window
    bx0, by0, bx1, by1 = box
    if (x0 == bx0 and bx0 > 0) or (y0 == by0 and by0 > 0) or (x1 == bx1 and bx1 < W) or (y1 == by1 and by1 < H):
        raise RuntimeError(f"{where}: object {od.instance_id} reaches an inner edge of its crop {box}: "
                           f"the projected bounding box is too small")


def _compare(full: np.ndarray, od: ObjectDepth) -> tuple:
    """A full-frame render of one object against its crop: (mask mismatch pixels, max |depth
    difference| m, max relative difference, pixels over 1e-4 relative, pixels compared)."""
    x0, y0, x1, y1 = od.window
    placed = np.zeros_like(full)
    placed[y0:y1, x0:x1] = od.depth
    mismatch = int(np.count_nonzero((full > 0) != (placed > 0)))
    both = (full > 0) & (placed > 0)
    if not both.any():
        return mismatch, 0.0, 0.0, 0, 0
    diff = np.abs(full[both] - placed[both])
    rel = diff / full[both]
    return mismatch, float(diff.max()), float(rel.max()), int(np.count_nonzero(rel > 1e-4)), int(both.sum())
