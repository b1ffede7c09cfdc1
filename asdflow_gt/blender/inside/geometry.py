"""Geometry at the boundary, inside Blender's Python: poses without scale, the pinhole K from
Blender's projection, evaluated vertices and boxes, and the pixel boxes of the object renders.

Blender's camera looks down -Z with +Y up; the capture's camera is OpenCV (x right, y down, z
forward), so ``world_from_camera = matrix_world @ diag(1, -1, -1, 1)`` (scale removed). Blender's
pixel i covers [i, i + 1); the capture puts pixel centres at integers.
"""
import math

import numpy as np

from checks import Refusal

__all__ = ["CV_FROM_BLENDER_CAMERA", "GEOMETRY_TYPES", "apply", "box_in_view", "corners_local", "disjoint_groups",
           "evaluated_points", "intrinsics", "may_deform", "participant_points", "rigid", "union_box",
           "world_from_camera"]

#: Blender object types whose geometry Cycles renders
GEOMETRY_TYPES = {"MESH", "CURVE", "SURFACE", "META", "FONT", "CURVES", "POINTCLOUD", "VOLUME"}
CV_FROM_BLENDER_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics(cam, scene, width, height):
    """K (3, 3), OpenCV, pixel centres at integers, from Blender's own projection matrix (lens,
    sensor, sensor fit, shift and pixel aspect all included)."""
    import bpy
    dg = bpy.context.evaluated_depsgraph_get()
    P = np.array(cam.calc_matrix_camera(dg, x=width, y=height, scale_x=scene.render.pixel_aspect_x,
                                        scale_y=scene.render.pixel_aspect_y))
    # ndc_x = P00 x/z - P02 and ndc_y = -P11 y/z - P12 for OpenCV camera coordinates (x, y, z);
    # u = (ndc_x + 1) W/2 - 1/2, v = (1 - ndc_y) H/2 - 1/2
    fx, fy = P[0, 0] * width / 2, P[1, 1] * height / 2
    cx, cy = width / 2 * (1 - P[0, 2]) - 0.5, height / 2 * (1 + P[1, 2]) - 0.5
    return [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]


def rigid(matrix, what, where, mirror_ok=False):
    """4x4 matrix_world without its scale (columns normalised, the nearest rotation). A mirror
    (negative scale) is refused, unless ``mirror_ok``: a participant's frame then has its z axis
    flipped, the same way at every frame, so that it is a rotation (its mesh is mirrored in it)."""
    M = np.array(matrix, dtype=np.float64)
    R = M[:3, :3]
    norms = np.linalg.norm(R, axis=0)
    if np.any(norms < 1e-12):
        raise Refusal(f"{what} has zero scale", where)
    R = R / norms
    if np.linalg.det(R) < 0:
        if not mirror_ok:
            raise Refusal(f"{what} is mirrored (negative scale)", where)
        R = R @ np.diag([1.0, 1.0, -1.0])
    u, _, vt = np.linalg.svd(R)
    out = np.eye(4)
    out[:3, :3] = u @ vt
    out[:3, 3] = M[:3, 3]
    return out


def world_from_camera(cam, where):
    return rigid(cam.matrix_world, f"camera {cam.name!r}", where) @ CV_FROM_BLENDER_CAMERA


def evaluated_points(ob, dg):
    """(n, 3) float64 evaluated vertex positions of ``ob`` in its own (local) coordinates."""
    ev = ob.evaluated_get(dg)
    try:
        me = ev.to_mesh()
    except RuntimeError:
        return np.zeros((0, 3))
    try:
        n = len(me.vertices)
        co = np.empty(n * 3, np.float32)
        me.vertices.foreach_get("co", co)
        return co.reshape(n, 3).astype(np.float64)
    finally:
        ev.to_mesh_clear()


def corners_local(ob, dg):
    """The 8 corners (8, 3) of the evaluated object's bounding box, local coordinates. For a curve,
    text or surface the box of its evaluated mesh too (their ``bound_box`` leaves out extrusion
    and bevel: an extruded text has a flat box)."""
    corners = np.array([tuple(c) for c in ob.evaluated_get(dg).bound_box], dtype=np.float64)
    if ob.type == "MESH":
        return corners
    pts = evaluated_points(ob, dg)
    if len(pts) == 0:
        return corners
    lo = np.minimum(corners.min(axis=0), pts.min(axis=0))
    hi = np.maximum(corners.max(axis=0), pts.max(axis=0))
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def may_deform(ob):
    """Whether the object's geometry (not its transform) can change over time."""
    if ob.modifiers or ob.find_armature() is not None:
        return True
    data = ob.data
    keys = getattr(data, "shape_keys", None)
    return keys is not None or (data is not None and data.animation_data is not None)


def apply(M, pts):
    return pts @ M[:3, :3].T + M[:3, 3]


def participant_points(present, objects, dg):
    """{id: (n, 3) world points} whose pixel box frames each present participant at the current
    frame: the corners of every member's evaluated box, and of every instance a member makes
    (geometry nodes, particles)."""
    world_pts = {}
    for oid, p in present.items():
        world_pts[oid] = [apply(np.array(objects[m].matrix_world), corners_local(objects[m], dg))
                          for m in p["members"]]
    present_ids = {m: oid for oid, p in present.items() for m in p["members"]}
    for inst in dg.object_instances:
        if inst.is_instance and inst.parent is not None and inst.parent.original.name in present_ids:
            corners = np.array([tuple(c) for c in inst.object.bound_box], dtype=np.float64)
            world_pts[present_ids[inst.parent.original.name]].append(apply(np.array(inst.matrix_world), corners))
    return {oid: np.concatenate(pts) for oid, pts in world_pts.items()}


def box_in_view(points_world, world_from_cam, K, width, height, clip_start):
    """Pixel window (x0, y0, x1, y1), exclusive ends, of points seen by the camera, one pixel wider
    on each side; the whole image when a point is near or behind the camera; None when out of view."""
    cam_from_world = np.linalg.inv(world_from_cam)
    pc = apply(cam_from_world, points_world)
    if np.any(pc[:, 2] <= clip_start):
        if np.all(pc[:, 2] <= 0):
            return None
        return [0, 0, width, height]
    u = K[0][0] * pc[:, 0] / pc[:, 2] + K[0][2]
    v = K[1][1] * pc[:, 1] / pc[:, 2] + K[1][2]
    x0, x1 = int(math.floor(u.min())) - 1, int(math.ceil(u.max())) + 2
    y0, y1 = int(math.floor(v.min())) - 1, int(math.ceil(v.max())) + 2
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    if x0 >= x1 or y0 >= y1:
        return None
    return [x0, y0, x1, y1]


def _overlap(a, b):
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def disjoint_groups(boxes):
    """Participants whose pixel boxes are pairwise disjoint, grouped (largest boxes first): the
    members of a group are rendered together, since inside one box only its own object can show."""
    order = sorted(boxes, key=lambda k: (-(boxes[k][2] - boxes[k][0]) * (boxes[k][3] - boxes[k][1]), int(k)))
    groups = []
    for k in order:
        for g in groups:
            if not any(_overlap(boxes[k], boxes[o]) for o in g):
                g.append(k)
                break
        else:
            groups.append([k])
    return [sorted(g, key=int) for g in groups]


def union_box(boxes):
    return [min(b[0] for b in boxes), min(b[1] for b in boxes), max(b[2] for b in boxes), max(b[3] for b in boxes)]
