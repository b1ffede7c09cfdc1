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

Articulated objects (``SceneObject.motion == 'articulated'``): each piece that turns relative to
the object (:func:`asdflow_gt.render.shapes.articulated_parts`: limbs, wheels) is a node of its own, posed at
``world_from_object @ item_from_part(distance)``, and every piece has plane ids of its own. Their
object pass is an id pass of the object alone (same shader, so the same depth), whose plane ids
tell the piece at every pixel: the pixel's point, unprojected and taken into the object's frame, is
moved with its piece's transform to the previous and next frame, which gives the capture's
``prev.*`` / ``next.*`` exactly (the piece is rigid), with no separate attribute pass.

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
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ...capture.records import CameraFrame, FramePoses, InMemoryCapture, ObjectDepth, ObjectPose
from ...geometry import invert_pose, project, transform_points, unproject
from ..finish import apply_camera_model, has_camera_model
from ..nodes import RenderedSequence, SceneNodes, bounding_box, capture_info, item_from_piece, moved_points, scene_nodes
from ..scene import Scene
from .backend import SceneRenderer, View

log = logging.getLogger(__name__)

__all__ = ["CropComparison", "RenderOptions", "compare_crop", "near_far", "projected_bbox", "render_capture"]

@dataclass(frozen=True)
class RenderOptions:
    """Tuning of the render stage (keyword-only wherever it is taken)."""
    znear_min: float = 0.05       # metres
    znear_max: float = 2.0        # metres
    near_margin: float = 0.9
    compare_full_frame: bool = False   # also render every object of frame 0 at full frame, compare
    rgb: bool = True              # False: the ground-truth passes only (frames without rgb), for flow statistics
    rgb_frames: int | None = None  # with rgb: only the first this many frames get RGB (None: every frame)

    def __post_init__(self):
        if not 0 < self.znear_min <= self.znear_max:
            raise ValueError("need 0 < znear_min <= znear_max")
        if not 0 < self.near_margin <= 1:
            raise ValueError("near_margin must be in (0, 1]")
        if self.rgb_frames is not None and self.rgb_frames < 1:
            raise ValueError("rgb_frames must be at least 1 (or None: every frame)")


# -- geometry helpers ------------------------------------------------------------------------------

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

class CropComparison(NamedTuple):
    """A full-frame render of one object against its crop (``RenderOptions.compare_full_frame``)."""
    mask_mismatch_pixels: int          # pixels covered in one and not the other
    max_depth_difference_m: float      # max |depth difference| where both are covered, metres
    max_relative_depth_difference: float
    pixels_over_1e4_relative: int      # pixels whose relative difference exceeds 1e-4
    pixels_compared: int               # pixels covered in both


def compare_crop(full: np.ndarray, od: ObjectDepth) -> CropComparison:
    """Compare a full-frame depth (H, W) float32 of one object with its crop ``od``."""
    x0, y0, x1, y1 = od.window
    placed = np.zeros_like(full)
    placed[y0:y1, x0:x1] = od.depth
    mismatch = int(np.count_nonzero((full > 0) != (placed > 0)))
    both = (full > 0) & (placed > 0)
    if not both.any():
        return CropComparison(mismatch, 0.0, 0.0, 0, 0)
    diff = np.abs(full[both] - placed[both])
    rel = diff / full[both]
    return CropComparison(mismatch, float(diff.max()), float(rel.max()), int(np.count_nonzero(rel > 1e-4)),
                          int(both.sum()))


def _comparison_summary(comparison: list, timer: _Timer) -> dict | None:
    """``stats["full_frame_comparison"]`` of the crops compared (None when none was)."""
    if not comparison:
        return None
    return {"objects": len(comparison),
            "mask_mismatch_pixels": int(sum(c.mask_mismatch_pixels for c in comparison)),
            "max_depth_difference_m": float(max(c.max_depth_difference_m for c in comparison)),
            "max_relative_depth_difference": float(max(c.max_relative_depth_difference for c in comparison)),
            "pixels_compared": int(sum(c.pixels_compared for c in comparison)),
            "pixels_over_1e-4_relative": int(sum(c.pixels_over_1e4_relative for c in comparison)),
            "crop_ms_per_object": round(1000 * timer.mean("objects"), 3),
            "full_frame_ms_per_object": round(1000 * timer.mean("objects_full_frame"), 3)}


def _check_inside(od: ObjectDepth, box, W: int, H: int, where: str) -> None:
    x0, y0, x1, y1 = od.window
    bx0, by0, bx1, by1 = box
    if (x0 == bx0 and bx0 > 0) or (y0 == by0 and by0 > 0) or (x1 == bx1 and bx1 < W) or (y1 == by1 and by1 < H):
        raise RuntimeError(f"{where}: object {od.instance_id} reaches an inner edge of its crop {box}: "
                           f"the projected bounding box is too small")


def _swept(nodes: SceneNodes, oid: int) -> list:
    """Corners of the box that each moving piece of an articulated object stays in, whatever its
    angle (the ball about its pivot through its farthest vertex); none for a rigid object."""
    out = []
    for joint, (pts, _) in zip(nodes.joints.get(oid, ()), nodes.part_hulls.get(oid, ())):
        c = np.asarray(joint.pivot)
        r = float(np.linalg.norm(pts, axis=1).max())
        out.append(_corners(np.stack([c - r, c + r])))
    return out


class _CaptureRun:
    """One :func:`render_capture`: the scene's renderer, the capture being filled and the
    statistics, with one method per step (scene setup, a frame's poses, a view's passes)."""

    def __init__(self, scene: Scene, options: RenderOptions):
        self.scene, self.options = scene, options
        self.timer = _Timer()
        t0 = time.perf_counter()
        self.nodes = sn = scene_nodes(scene)
        light = scene.lighting
        self.renderer = SceneRenderer(sn.nodes, sky_color=light.sky_color, ambient=light.ambient,
                                      sun_direction=light.sun_direction, sun_intensity=light.sun_intensity,
                                      sun_color=light.sun_color, shadows=bool(light.shadows),
                                      fog_density=light.fog_density, fog_color=light.fog_color)
        self.obj_corners = {k: _corners(np.concatenate([v[0]] + _swept(sn, k))) for k, v in sn.hulls.items()}
        self.objects = {ob.instance_id: ob for ob in scene.objects}
        self.part_poses: dict = {}     # articulated id -> item_from_piece of each piece at the current frame
        self.object_parts: dict = {}   # articulated id -> object_from_part of each piece (its rest pose -> now)
        self.class_of = {ob.instance_id: ob.class_id for ob in scene.objects}
        self.bg_vis, self.bg_ids = (["bg"], ["bg_ids"]) if scene.background else ([], [])
        self.timer.seconds["build_scene"] = time.perf_counter() - t0
        self.capture = InMemoryCapture(info=capture_info(scene))
        self.surfaces = {}
        self.scene_rgb = {}
        self.stats = {"crops": 0, "crop_pixels": 0, "object_crops_kept": 0}
        self.znears, self.comparison = [], []
        self.warm = True     # the first passes build GL objects (shaders, buffers, textures): timed apart

    # -- per frame -------------------------------------------------------------------------------
    def place_objects(self, t: float) -> dict:
        """Move every object existing at time ``t`` (all its nodes, each moving piece turned by
        the distance travelled); their ``world_from_object``."""
        obj_poses = {}
        self.part_poses, self.object_parts = {}, {}
        for ob in self.scene.objects:
            pose = ob.trajectory.pose(t)
            if pose is not None:
                oid = ob.instance_id
                obj_poses[oid] = pose
                self.renderer.set_pose(("obj", oid), pose)
                self.renderer.set_pose(("obj_ids", oid), pose)
                joints = self.nodes.joints.get(oid, ())
                if joints:
                    d = ob.trajectory.distance(t)
                    self.part_poses[oid] = [item_from_piece(j, d) for j in joints]
                    self.object_parts[oid] = tuple(j.item_from_part(d) for j in joints)
                    for k, m in enumerate(self.part_poses[oid], start=1):
                        self.renderer.set_pose(("obj", oid, k), pose @ m)
                        self.renderer.set_pose(("obj_ids", oid, k), pose @ m)
        return obj_poses

    def world_boxes(self, obj_poses: dict) -> np.ndarray:
        """World bounding boxes (N, 2, 3) of the background items and the placed objects."""
        return np.concatenate([self.nodes.background_boxes] +
                              [bounding_box(transform_points(p, self.obj_corners[k]))[None] for k, p in obj_poses.items()])

    def record_poses(self, frame: str, world_from_camera: dict, obj_poses: dict) -> None:
        self.capture.frame_poses[frame] = FramePoses(
            world_from_camera, {k: ObjectPose(p, self.class_of[k], self.object_parts.get(k, ()))
                                for k, p in obj_poses.items()})

    # -- per view --------------------------------------------------------------------------------
    def view(self, intr, wc: np.ndarray, boxes: np.ndarray) -> View:
        """The full-frame view of a camera (``Intrinsics``) at ``world_from_camera`` ``wc``, its
        near and far planes from the world ``boxes``."""
        znear, zfar = near_far(boxes, wc, intr.K, intr.width, intr.height, self.options)
        self.znears.append(znear)
        return View(intr.K, wc, intr.width, intr.height, znear, zfar)

    def in_view(self, view: View, obj_poses: dict) -> dict:
        """Instance id -> pixel box (x0, y0, x1, y1) of every object the view can see."""
        cam_from_world = invert_pose(view.world_from_camera)
        boxes = {}
        for oid, pose in obj_poses.items():
            pieces = [(self.nodes.hulls[oid], pose)]
            pieces += [(h, pose @ m) for h, m in zip(self.nodes.part_hulls.get(oid, ()), self.part_poses.get(oid, ()))]
            found = [b for (pts, edges), p in pieces if (b := projected_bbox(pts, edges, cam_from_world @ p, view.K,
                                                                               view.znear, view.width, view.height))]
            if found:
                boxes[oid] = (min(b[0] for b in found), min(b[1] for b in found), max(b[2] for b in found),
                              max(b[3] for b in found))
        return boxes

    def scene_passes(self, view: View, in_view: dict, supersampling: int = 1, with_rgb: bool = True) -> tuple:
        """Plane ids (H, W) uint32 and depth of the id pass, rgb (None unless ``options.rgb`` and
        ``with_rgb``), empty-scene depth (the objects out of view hidden in all)."""
        r, timer = self.renderer, self.timer
        keys = self.nodes.object_keys
        id_keys = self.bg_ids + [key for k in in_view for key in keys[k][1]]
        vis_keys = self.bg_vis + [key for k in in_view for key in keys[k][0]]
        if self.warm:
            r.show(id_keys)
            timer("warm_up", r.ids, view)
            if self.options.rgb:
                r.show(vis_keys)
                timer("warm_up", r.rgb, view)
            self.warm = False
        r.show(id_keys)
        sid, depth = timer("full", r.ids, view)
        rgb = None
        if self.options.rgb and with_rgb:
            r.show(vis_keys)
            rgb = timer("rgb", lambda v: r.rgb(v, supersampling=supersampling), view)
        r.show(self.bg_ids)
        background = timer("background", r.depth, view)
        return sid, depth, rgb, background

    def object_passes(self, view: View, in_view: dict, where: str, *, compare: bool, frame: int = 0,
                      obj_poses: dict | None = None) -> dict:
        """Instance id -> :class:`ObjectDepth` (tight) of each object in view drawn alone in its
        box (with ``next_points`` / ``prev_points`` for an articulated one, at ``frame`` with
        ``obj_poses``); ``compare``: also against a full-frame render of it (``stats``)."""
        r, timer = self.renderer, self.timer
        objects = {}
        for oid, box in in_view.items():
            r.show(self.nodes.object_keys[oid][1])
            if oid in self.nodes.joints:
                sid, crop = timer("objects", r.ids, view.crop(*box))
                motion = self.piece_motion(oid, frame, obj_poses[oid], view, box, sid, crop)
            else:
                crop, motion = timer("objects", r.depth, view.crop(*box)), {}
            self.stats["crops"] += 1
            self.stats["crop_pixels"] += crop.size
            od = ObjectDepth(oid, box[0], box[1], crop, motion.get("next"), motion.get("prev"),
                             motion.get("part")).tight()
            if od is None:
                continue
            _check_inside(od, box, view.width, view.height, where)
            objects[oid] = od
            if compare:
                self.comparison.append(compare_crop(timer("objects_full_frame", r.depth, view), od))
        return objects

    def piece_motion(self, oid: int, frame: int, pose: np.ndarray, view: View, box, sid: np.ndarray,
                     crop: np.ndarray) -> dict:
        """``{'next': (h, w, 3) float32, 'prev': ..., 'part': (h, w) uint32}`` of an articulated
        object's crop (0 outside its mask): for the neighbouring frames at which it exists, each
        pixel's point in the object's frame, moved with its piece (from the plane ids ``sid``) by
        :func:`moved_points`; and that piece (0 = the body, k = the k-th joint)."""
        ob, scene = self.objects[oid], self.scene
        h, w = crop.shape
        rows, cols = np.nonzero(crop > 0)
        points_cam = unproject((cols + box[0]).astype(np.float64), (rows + box[1]).astype(np.float64),
                               crop[rows, cols], view.K)
        points_obj = transform_points(invert_pose(pose) @ view.world_from_camera, points_cam)
        part = self.nodes.part_lut[sid[rows, cols]]
        d0 = ob.trajectory.distance(scene.time(frame))
        out = {"part": np.zeros((h, w), np.uint32)}
        out["part"][rows, cols] = part
        for which, other in (("next", frame + 1), ("prev", frame - 1)):
            if 0 <= other < scene.n_frames and ob.trajectory.pose(scene.time(other)) is not None:
                moved = moved_points(points_obj, part, self.nodes.joints[oid], d0,
                                     ob.trajectory.distance(scene.time(other)))
                a = np.zeros((h, w, 3), np.float32)
                a[rows, cols] = moved
                out[which] = a
        return out

    def render_camera(self, i: int, cam, wc: np.ndarray, obj_poses: dict, boxes: np.ndarray) -> None:
        """Every pass of camera ``cam`` at frame ``i``, into the capture and ``surfaces``."""
        frame = self.scene.frame_name(i)
        where = f"{self.scene.name}/{frame}/{cam.name}"
        intr = cam.intrinsics
        view = self.view(intr, wc, boxes)
        in_view = self.in_view(view, obj_poses)
        frames = self.options.rgb_frames
        sid, depth, rgb, background = self.scene_passes(view, in_view, cam.rgb_supersampling,
                                                        with_rgb=frames is None or i < frames)
        if rgb is not None and has_camera_model(cam):
            self.scene_rgb[(frame, cam.name)] = rgb
            rgb = apply_camera_model(rgb, intr.K, cam, self.scene.seed, i)
        objects = self.object_passes(view, in_view, where, compare=self.options.compare_full_frame and i == 0,
                                     frame=i, obj_poses=obj_poses)
        sn = self.nodes
        if sid.max() >= len(sn.instance_lut):
            raise RuntimeError(f"{where}: the id pass returned an unknown plane id")
        self.stats["object_crops_kept"] += len(objects)
        self.surfaces[(frame, cam.name)] = sid
        self.capture.frames_by_camera[(frame, cam.name)] = CameraFrame(
            cam.name, frame, intr, depth, sn.instance_lut[sid], background, objects,
            sn.semantic_lut[sid], rgb)

    def result(self) -> RenderedSequence:
        stats, timer = self.stats, self.timer
        z = np.asarray(self.znears)
        stats["znear_m"] = {"min": float(z.min()), "median": float(np.median(z)), "max": float(z.max())}
        stats["passes"] = dict(timer.calls)
        stats["mean_ms"] = {k: round(1000 * timer.mean(k), 3) for k in timer.calls}
        stats["mean_crop_pixels"] = stats["crop_pixels"] / max(stats["crops"], 1)
        stats["full_frame_comparison"] = _comparison_summary(self.comparison, timer)
        return RenderedSequence(self.capture, self.surfaces, dict(timer.seconds), stats, self.scene_rgb)


def render_capture(scene: Scene, *, options: RenderOptions = RenderOptions(), progress=None) -> RenderedSequence:
    """Render every pass of every camera and frame of ``scene`` into an in-memory capture.

    ``progress(done, total)`` is called after each (frame, camera)."""
    run = _CaptureRun(scene, options)
    total, done = scene.n_frames * len(scene.rig.cameras), 0
    for i in range(scene.n_frames):
        obj_poses = run.place_objects(scene.time(i))
        boxes = run.world_boxes(obj_poses)
        world_from_camera = {c.name: scene.world_from_camera(c.name, i) for c in scene.rig.cameras}
        run.record_poses(scene.frame_name(i), world_from_camera, obj_poses)
        for cam in scene.rig.cameras:
            run.render_camera(i, cam, world_from_camera[cam.name], obj_poses, boxes)
            done += 1
            if progress:
                progress(done, total)
    return run.result()
