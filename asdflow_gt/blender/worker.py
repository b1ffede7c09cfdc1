"""The Blender side of ``blender-capture``: runs *inside* Blender's Python (``bpy`` 5.0.1, numpy < 2).

This file is a script, not a module of the package's environment: :mod:`asdflow_gt.blender.runner`
starts it as ``BLENDER_PYTHON worker.py JOB.json`` and it imports only ``bpy``, numpy and the
standard library. It renders raw passes into the job's folder; the package side reads them,
converts them and writes the capture (so every check and file format stays in one place).

Events go to the file descriptor ``job["events_fd"]``, one JSON object per line:
``{"event": "progress", "done": i, "total": n}``, ``{"event": "warning", "message": ...}``,
``{"event": "refused", "message": ..., "path": ...}`` (bad input: exit 2) and ``{"event": "done"}``. Blender's own chatter goes to stdout/stderr.

What it writes into ``job["raw"]``::

    info.json                              cameras, frames, participants, poses, boxes, timings
    {frame}/{camera}/passes.exr            full scene, 1 sample at the pixel centre: Depth, Vector, Object Index
    {frame}/{camera}/background.exr        participants hidden: Depth
    {frame}/{camera}/objects/{id}.exr      one participant alone, rendered inside its box: Depth
    {frame}/{camera}/rgb.png               Cycles, ``samples`` samples, the scene's pixel filter, denoised

Conventions at this boundary (converted here, once): Blender's camera looks down -Z with +Y up; the
capture's camera is OpenCV (x right, y down, z forward), so ``world_from_camera = matrix_world @
diag(1, -1, -1, 1)`` (scale removed). Blender's pixel i covers [i, i + 1); the capture puts pixel
centres at integers, which is where the pass renders sample (box filter of width 0.01, 1 sample).
"""
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["Refusal", "main", "run"]

#: Blender object types whose geometry Cycles renders
GEOMETRY_TYPES = {"MESH", "CURVE", "SURFACE", "META", "FONT", "CURVES", "POINTCLOUD", "VOLUME"}
#: Depth-pass values at or above this are "no surface" (Blender writes 1e10 for the world, 1e11
#: outside a render border)
NO_SURFACE = 1e9
CV_FROM_BLENDER_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])


class Refusal(Exception):
    """Input the capture cannot represent: reported as one line, exit 2."""

    def __init__(self, message, path=None):
        super().__init__(message)
        self.message, self.path = message, path


def main(argv):
    job = json.loads(Path(argv[1]).read_text())
    events = os.fdopen(int(job["events_fd"]), "w", buffering=1)

    def emit(event, **kw):
        events.write(json.dumps(dict(event=event, **kw)) + "\n")

    try:
        __import__("bpy")
    except ImportError as exc:
        emit("missing", message=f"bpy cannot be imported ({exc})")
        return 3
    try:
        run(job, emit)
    except Refusal as r:
        emit("refused", message=r.message, path=r.path)
        return 2
    emit("done")
    return 0


# -- the scene -------------------------------------------------------------------------------------
def open_scene(job):
    import bpy
    if job.get("build"):
        from_description(job["build"])
        desc = json.loads(Path(job["build"]).read_text())
        job["intrinsics"] = {c["name"]: c["K"] for c in desc["cameras"]}
    else:
        path = job["blend"]
        try:
            bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
        except RuntimeError as exc:
            raise Refusal(f"Blender cannot open it: {str(exc).strip().splitlines()[-1]}", path) from None
    scene = bpy.context.scene
    return scene


def match_viewport_to_render(scene, view_layer):
    """Make the viewport depsgraph (the only one Python can evaluate) hold what Cycles renders, so
    that poses, vertices and boxes are those of the render: objects and collections disabled in
    viewports or hidden with the eye icon are shown (Cycles renders them unless hidden from
    render); every modifier is on in the viewport exactly when it is on in renders, subdivision at
    its render levels; curves, text, surfaces and metaballs at their render resolution. The
    ``.blend`` on disk is not changed."""
    def walk(lc):
        if not lc.exclude and not lc.collection.hide_render:
            lc.hide_viewport = False
            lc.collection.hide_viewport = False
        for child in lc.children:
            walk(child)
    walk(view_layer.layer_collection)
    for ob in scene.objects:
        if ob.hide_viewport:
            ob.hide_viewport = False
        if ob.hide_get(view_layer=view_layer):
            ob.hide_set(False, view_layer=view_layer)
        for mod in ob.modifiers:
            if mod.show_viewport != mod.show_render:
                mod.show_viewport = mod.show_render
            if mod.type in ("SUBSURF", "MULTIRES") and mod.levels != mod.render_levels:
                mod.levels = mod.render_levels
        data = ob.data
        if ob.type in ("CURVE", "FONT", "SURFACE"):
            if data.render_resolution_u and data.resolution_u != data.render_resolution_u:
                data.resolution_u = data.render_resolution_u
            if ob.type == "SURFACE" and data.render_resolution_v and data.resolution_v != data.render_resolution_v:
                data.resolution_v = data.render_resolution_v
        elif ob.type == "META" and data.render_resolution and data.resolution != data.render_resolution:
            data.resolution = data.render_resolution


#: instancing the capture makes real: a collection instance (how linked assets are placed)
REALIZED_INSTANCES = ("COLLECTION",)


def realize_instances(scene, view_layer, where):
    """Make every rendered collection instance real (Blender's Make Instances Real, keeping the
    hierarchy): its objects become children of the instancing empty, so an empty with an
    ``asdflow_class`` is a participant made of them and a moving instance in the background is
    seen to move. Nested instances are made real too. Returns {new object: the collection instance
    it was made from}."""
    import bpy
    made_real = {}
    for _ in range(16):                       # nesting depth
        cols = render_visible_collections(view_layer)
        instancers = [o for o in scene.objects
                      if o.instance_type in REALIZED_INSTANCES and o.instance_collection is not None
                      and not o.hide_render and any(c.name in cols for c in o.users_collection)]
        if not instancers:
            return made_real
        for inst in instancers:
            moving = next((o for o in inst.instance_collection.all_objects if _animated_inside(o)), None)
            if moving is not None:
                raise Refusal(f"collection instance {inst.name!r}: object {moving.name!r} of its collection "
                              f"{inst.instance_collection.name!r} is animated (keyframes, drivers, constraints or "
                              f"an armature), which the capture cannot follow inside an instance; make a library "
                              f"override of it (Object > Library Override > Make) or append the asset", where)
        before = set(bpy.data.objects.keys())
        for o in bpy.data.objects:
            if o.select_get(view_layer=view_layer):
                o.select_set(False, view_layer=view_layer)
        with bpy.context.temp_override(selected_objects=instancers, selected_editable_objects=instancers,
                                       active_object=instancers[0], object=instancers[0]):
            result = bpy.ops.object.duplicates_make_real(use_base_parent=True, use_hierarchy=True)
        if "FINISHED" not in result:
            raise RuntimeError(f"Make Instances Real of {[o.name for o in instancers]}: {result}")
        names = {o.name for o in instancers}
        for name in set(bpy.data.objects.keys()) - before:
            top = bpy.data.objects[name]
            while top.parent is not None and top.name not in names:
                top = top.parent
            made_real[name] = made_real.get(top.name, top.name)     # the outermost instance
    raise Refusal("collection instances nested more than 16 deep", where)


def _animated_inside(ob) -> bool:
    """Whether an object inside an instanced collection moves or deforms by itself (Make
    Instances Real copies it without its animation, frozen at the current frame)."""
    ad = ob.animation_data
    if ad is not None and (ad.action is not None or len(ad.drivers) or len(ad.nla_tracks)):
        return True
    if len(ob.constraints) or ob.find_armature() is not None or ob.type == "ARMATURE":
        return True
    return any(m.type in ("ARMATURE", "HOOK", "CLOTH", "SOFT_BODY", "MESH_CACHE", "MESH_SEQUENCE_CACHE")
               for m in ob.modifiers)


def render_visible_collections(view_layer):
    """Collections whose objects Cycles renders (not excluded, not hidden from render)."""
    out = set()

    def walk(lc, parent_ok):
        ok = parent_ok and not lc.exclude and not lc.collection.hide_render
        if ok:
            out.add(lc.collection.name)
        for child in lc.children:
            walk(child, ok)
    walk(view_layer.layer_collection, True)
    return out


def renderable_objects(scene, view_layer):
    cols = render_visible_collections(view_layer)
    out = []
    for ob in scene.objects:
        if ob.type not in GEOMETRY_TYPES or ob.hide_render or not ob.visible_camera:
            continue
        if any(c.name in cols for c in ob.users_collection):
            out.append(ob)
    return sorted(out, key=lambda o: o.name)


def participants_of(scene, renderable, classes, where):
    """{instance id: {"object", "class", "members"}}: objects with an ``asdflow_class`` property and
    their descendants without one (ids in name order, from 1)."""
    roots = sorted((o for o in scene.objects if "asdflow_class" in o.keys()), key=lambda o: o.name)
    render_set = {o.name for o in renderable}
    out = []
    for root in roots:
        cls = root["asdflow_class"]
        if not isinstance(cls, str) or cls not in classes:
            raise Refusal(f"object {root.name!r}: asdflow_class {cls!r} is not a traffic-participant class "
                          f"({', '.join(classes)})", where)
        members = []

        def collect(ob):
            if ob.name in render_set:
                members.append(ob.name)
            for child in ob.children:
                if "asdflow_class" not in child.keys():
                    collect(child)
        collect(root)
        if not members:
            continue                        # hidden from render: not in the capture
        absent = root.get("asdflow_absent_frames", [])
        out.append({"object": root.name, "class": cls, "members": sorted(members),
                    "instance": root.get("asdflow_instance"), "absent": sorted(int(f) for f in absent)})
    fixed = [p["instance"] for p in out if p["instance"] is not None]
    bad = [i for i in fixed if not isinstance(i, int) or not 0 < i < 65536]
    if bad or len(set(fixed)) != len(fixed):
        raise Refusal(f"asdflow_instance must be distinct integers 1..65535, got {sorted(map(str, fixed))}", where)
    ids, free = {}, (i for i in range(1, 65536) if i not in set(fixed))
    for p in out:
        ids[p["instance"] if p["instance"] is not None else next(free)] = p
    return dict(sorted(ids.items()))


def check_camera(cam, where):
    name = cam.name
    if not name or name in (".", "..") or any(c in name for c in '/\\,\0'):
        raise Refusal(f"camera {name!r}: the name is used as a folder and in --cameras; rename it without "
                      f"'/', '\\' or ','", where)
    kind = cam.data.type
    if kind == "ORTHO":
        raise Refusal(f"camera {name!r} is orthographic; the capture needs a perspective camera", where)
    if kind == "PANO":
        raise Refusal(f"camera {name!r} is panoramic; the capture needs a perspective camera", where)
    if kind != "PERSP":
        raise Refusal(f"camera {name!r} has type {kind}; the capture needs a perspective camera", where)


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


class Motion:
    """Collects, frame by frame, which participants move non-rigidly (their members' evaluated
    vertices change in the participant's own frame) and proves the background still."""

    def __init__(self, scene, participants, background, where, made_real=None):
        self.scene, self.where = scene, where
        self.made_real = made_real or {}
        self.participants, self.background = participants, background
        self.first = {}
        self.nonrigid = {}            # instance id -> the first member seen to deform or move

    def _moved(self, key, pts, what):
        """Whether ``pts`` differ from the first frame's (1e-5 of the extent); a changed vertex
        count is refused."""
        ref = self.first.setdefault(key, pts)
        if ref.shape != pts.shape:
            raise Refusal(f"{what} changes its number of vertices between frames ({len(ref)} -> {len(pts)}); "
                          f"the same surface must exist at every frame", self.where)
        if ref.size == 0:
            return False
        tol = 1e-5 * (1.0 + float(np.ptp(ref, axis=0).max()))
        return float(np.abs(pts - ref).max()) > tol

    def observe(self, dg, objects, object_poses, present):
        for oid, p in present.items():
            object_from_world = np.linalg.inv(object_poses[oid])
            for name in p["members"]:
                ob = objects[name]
                M = object_from_world @ np.array(ob.matrix_world)
                deforms = may_deform(ob)
                pts = evaluated_points(ob, dg) if deforms else corners_local(ob, dg)
                if self._moved(("p", oid, name), apply(M, pts), f"object {name!r} (participant {p['object']!r})"):
                    self.nonrigid.setdefault(oid, name)
        for name in self.background:
            ob = objects[name]
            pts = evaluated_points(ob, dg) if may_deform(ob) else corners_local(ob, dg)
            what = f"background object {name!r}"
            if name in self.made_real:
                what += f" (of the collection instance {self.made_real[name]!r})"
            if self._moved(("b", name), apply(np.array(ob.matrix_world), pts), what):
                raise Refusal(f"{what} moves or deforms; give {'that instance' if name in self.made_real else 'it'} "
                              f"an asdflow_class property if it is a traffic participant, or keep it still", self.where)


#: the AOVs of per-pixel motion (the surface point at the neighbouring frame, in the participant's
#: frame there): attribute name = AOV name
MOTION_AOVS = {"next": "asdflow_next", "prev": "asdflow_prev"}


def prepare_nonrigid(scene, view_layer, participants, nonrigid, objects, where):
    """Give every member mesh of a non-rigid participant the point attributes of :data:`MOTION_AOVS`
    and every material they use an AOV output of each; the view layer gets the AOVs."""
    import bpy
    for aov_name in MOTION_AOVS.values():
        if aov_name not in [a.name for a in view_layer.aovs]:
            aov = view_layer.aovs.add()
            aov.name, aov.type = aov_name, "COLOR"
    done = set()
    for oid in nonrigid:
        for name in participants[oid]["members"]:
            ob = objects[name]
            if ob.type != "MESH":
                raise Refusal(f"object {name!r} of non-rigid participant {participants[oid]['object']!r} is a "
                              f"{ob.type.lower()}, not a mesh: per-pixel motion needs mesh vertices", where)
            if ob.data.users > 1:
                ob.data = ob.data.copy()          # its own attributes (the file is not saved)
            for attr in MOTION_AOVS.values():
                if attr not in ob.data.attributes:
                    ob.data.attributes.new(attr, "FLOAT_VECTOR", "POINT")
            if not ob.material_slots or all(s.material is None for s in ob.material_slots):
                mat = bpy.data.materials.new(f"{name} (default)")
                mat.use_nodes = True
                ob.data.materials.append(mat)
            for slot in ob.material_slots:
                mat = slot.material
                if mat is None or mat.name in done:
                    continue
                done.add(mat.name)
                mat.use_nodes = True
                nodes, links = mat.node_tree.nodes, mat.node_tree.links
                for attr in MOTION_AOVS.values():
                    node = nodes.new("ShaderNodeAttribute")
                    node.attribute_type, node.attribute_name = "GEOMETRY", attr
                    out = nodes.new("ShaderNodeOutputAOV")
                    out.aov_name = attr
                    links.new(node.outputs["Vector"], out.inputs["Color"])


def member_positions(p, objects, dg, object_from_world, where):
    """{member name: (n, 3) evaluated vertices in the participant's frame} (n = the mesh's own
    vertex count, which a modifier must not change)."""
    out = {}
    for name in p["members"]:
        ob = objects[name]
        pts = evaluated_points(ob, dg)
        if len(pts) != len(ob.data.vertices):
            raise Refusal(f"object {name!r} of non-rigid participant {p['object']!r}: its modifiers change the "
                          f"vertex count ({len(ob.data.vertices)} -> {len(pts)}, e.g. subdivision); the motion lives on "
                          f"the mesh's own vertices: apply such modifiers, or remove them", where)
        out[name] = apply(object_from_world @ np.array(ob.matrix_world), pts).astype(np.float32)
    return out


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


# -- rendering ---------------------------------------------------------------------------------------
class Renders:
    """Switches the scene between the ground-truth passes and the RGB render."""

    def __init__(self, scene, view_layer, width, height, samples):
        self.scene = scene
        r, c = scene.render, scene.cycles
        r.engine = "CYCLES"
        c.device = "CPU"
        r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
        r.use_motion_blur = False           # the Vector pass needs it off; the capture has no blur
        r.use_persistent_data = True
        r.use_single_layer = False          # the one layer with use=True (run): one Depth, one Vector pass
        r.film_transparent = False
        r.use_compositing = False           # the render itself is written: no compositor (its File
        r.use_sequencer = False             # Output nodes would write files), no video strips
        self.rgb_filter = (c.pixel_filter_type, c.filter_width)
        self.rgb_bounces = c.max_bounces
        self.rgb_pattern = c.sampling_pattern
        self.samples = samples
        vl = view_layer
        vl.use_pass_z = vl.use_pass_vector = vl.use_pass_object_index = True
        for cam in scene.objects:
            if cam.type == "CAMERA":
                cam.data.dof.use_dof = False
        c.seed = 0
        c.use_animated_seed = False

    def _gt_settings(self):
        r = self.scene.render
        gt_sampling(self.scene.cycles)
        s = r.image_settings
        s.media_type = "MULTI_LAYER_IMAGE"
        s.file_format = "OPEN_EXR_MULTILAYER"
        s.color_depth = "32"
        s.exr_codec = "NONE"               # temporary files: no time spent compressing

    def gt(self, path, border=None):
        import bpy
        self._gt_settings()
        r = self.scene.render
        if border is None:
            r.use_border = False
        else:
            x0, y0, x1, y1 = border
            W, H = r.resolution_x, r.resolution_y
            r.use_border, r.use_crop_to_border = True, False
            # one pixel of slack: the region Blender rounds to must cover the box
            r.border_min_x, r.border_max_x = max(x0 - 1, 0) / W, min(x1 + 1, W) / W
            r.border_min_y, r.border_max_y = 1 - min(y1 + 1, H) / H, 1 - max(y0 - 1, 0) / H
        r.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        r.use_border = False

    def rgb(self, path):
        import bpy
        r, c = self.scene.render, self.scene.cycles
        c.samples = self.samples
        c.max_bounces = self.rgb_bounces
        c.sampling_pattern = self.rgb_pattern
        c.pixel_filter_type, c.filter_width = self.rgb_filter
        c.use_denoising = True
        c.denoiser = "OPENIMAGEDENOISE"
        r.use_border = False
        s = r.image_settings
        s.media_type = "IMAGE"
        s.file_format = "PNG"
        s.color_mode = "RGB"
        s.color_depth = "8"
        s.compression = 15
        r.filepath = str(path)
        bpy.ops.render.render(write_still=True)


#: the AOV of the calibration render: each pixel's hit point (world = camera coordinates there)
CALIBRATION_AOV = "asdflow_position"
CALIBRATION_LENS_MM = 50.0


def gt_sampling(c):
    """Cycles settings of every ground-truth pass: one sample per pixel, a box filter of width
    0.01 (Blender's smallest), the tabulated Sobol pattern (its first sample sits at one offset
    from the centre in every pixel, which :func:`render_calibration` measures), fixed seed."""
    c.samples = 1
    c.max_bounces = 0                   # the passes need the camera ray's first hit only
    c.use_adaptive_sampling = False
    c.pixel_filter_type, c.filter_width = "BOX", 0.01
    c.use_denoising = False
    c.sampling_pattern = "TABULATED_SOBOL"
    c.seed, c.use_animated_seed = 0, False


def render_calibration(scene, view_layer, renders, renderable, path):
    """Render, in the scene itself and with the ground-truth settings, a plane 10 m in front of a
    camera at the origin, with every other object invisible to camera rays and each pixel's hit
    point in an AOV (``calibration.exr``): where Cycles puts the one sample of each pixel, which
    the package side measures and folds into the principal point. (A scene of its own samples
    differently.)"""
    import bpy
    cam = bpy.data.objects.new("asdflow calibration camera", bpy.data.cameras.new("asdflow calibration camera"))
    cam.data.lens, cam.data.sensor_width, cam.data.sensor_fit = CALIBRATION_LENS_MM, 36.0, "HORIZONTAL"
    cam.data.shift_x = cam.data.shift_y = 0.0
    me = bpy.data.meshes.new("asdflow calibration plane")
    # just larger than the view (10 m x 36/50 wide): small coordinates keep float32 hit points at
    # ~1e-6 m, 2e-5 px (a plane 200 m wide measured 2e-3 px of rounding)
    W, H = scene.render.resolution_x, scene.render.resolution_y
    a = 10 * 18 / CALIBRATION_LENS_MM * max(1.0, H / W) + 0.5
    me.from_pydata([(-a, -a, -10), (a, -a, -10), (a, a, -10), (-a, a, -10)], [], [(0, 1, 2, 3)])
    mat = bpy.data.materials.new("asdflow calibration")
    mat.use_nodes = True
    geo = mat.node_tree.nodes.new("ShaderNodeNewGeometry")
    out = mat.node_tree.nodes.new("ShaderNodeOutputAOV")
    out.aov_name = CALIBRATION_AOV
    mat.node_tree.links.new(geo.outputs["Position"], out.inputs["Color"])
    me.materials.append(mat)
    plane = bpy.data.objects.new("asdflow calibration plane", me)
    aov = view_layer.aovs.add()
    aov.name, aov.type = CALIBRATION_AOV, "COLOR"
    previous = scene.camera
    try:
        scene.collection.objects.link(cam)
        scene.collection.objects.link(plane)
        scene.camera = cam
        show_only(None, set(), renderable)
        renders.gt(path)
    finally:
        scene.camera = previous
        view_layer.aovs.remove(aov)
        bpy.data.objects.remove(plane)
        bpy.data.objects.remove(cam)
        bpy.data.meshes.remove(me)
        bpy.data.materials.remove(mat)
    return {"lens_mm": CALIBRATION_LENS_MM, "sensor_mm": 36.0, "plane_z": -10.0}


def bpy_view_layer(scene):
    import bpy
    return bpy.context.view_layer if bpy.context.view_layer.name in scene.view_layers else scene.view_layers[0]


def show_only(objects, visible_names, renderable):
    """Make exactly ``visible_names`` of the renderable objects visible to camera rays (ray
    visibility, which Cycles updates without rebuilding the scene, unlike ``hide_render``)."""
    for ob in renderable:
        want = ob.name in visible_names
        if ob.visible_camera != want:
            ob.visible_camera = want


def check_member(ob, participant, scene, where):
    """Refuse a participant's object whose renders would not all see one surface: an unbaked
    simulation (each render simulates again), material displacement (the surface leaves the
    object's bounds, which frame its alone-render)."""
    what = f"object {ob.name!r} (participant {participant!r})"
    rbw = scene.rigidbody_world
    if ob.rigid_body is not None and rbw is not None and rbw.enabled and not rbw.point_cache.is_baked:
        raise Refusal(f"{what} is in a rigid-body simulation that is not baked; bake it (Scene > Rigid Body World "
                      f"> Cache > Bake) so that every render sees the same state", where)
    for m in ob.modifiers:
        cache = getattr(m, "point_cache", None)
        if m.show_render and cache is not None and not cache.is_baked:
            raise Refusal(f"{what}: its {m.type.lower().replace('_', ' ')} simulation ({m.name!r}) is not baked; "
                          f"bake it (Physics > Cache > Bake) so that every render sees the same state", where)
    for slot in ob.material_slots:
        mat = slot.material
        if mat is None or getattr(mat, "displacement_method", "BUMP") == "BUMP" or mat.node_tree is None:
            continue
        out = next((n for n in mat.node_tree.nodes if n.type == "OUTPUT_MATERIAL" and n.is_active_output), None)
        if out is not None and out.inputs["Displacement"].is_linked:
            raise Refusal(f"{what}: material {mat.name!r} displaces the surface (Displacement: "
                          f"{mat.displacement_method.title().replace('_', ' ')}), beyond the object's bounds; set it to "
                          f"Bump Only, or model the displacement (a Displace modifier)", where)


def animated_visibility(ob, frame):
    """The refusal's message for an object whose render or camera visibility changes at ``frame``."""
    what = f"object {ob.name!r}"
    root = ob
    while root is not None and "asdflow_class" not in root.keys():
        root = root.parent
    if root is not None:
        what += f" (participant {root.name!r})" if root is not ob else ""
        hint = "hide a participant at some frames with asdflow_absent_frames (a list of frame numbers) instead"
    else:
        hint = "the background must be the same at every frame"
    return (f"{what}: its render visibility (Disable in Renders or Camera ray visibility) is animated "
            f"and changes at frame {frame}; {hint}")


def run(job, emit):
    import bpy
    where = job.get("blend")
    scene = open_scene(job)
    view_layer = bpy_view_layer(scene)
    for vl in scene.view_layers:             # exactly the layer evaluated here is rendered
        vl.use = vl == view_layer
    for marker in scene.timeline_markers:    # a camera bound to a marker would take over renders
        marker.camera = None
    match_viewport_to_render(scene, view_layer)
    made_real = realize_instances(scene, view_layer, where)
    classes = list(job["classes"])
    objects = {o.name: o for o in scene.objects}
    # cameras
    all_cams = sorted((o for o in scene.objects if o.type == "CAMERA"), key=lambda o: o.name)
    if not all_cams:
        raise Refusal("the scene has no camera", where)
    if job.get("cameras"):
        missing = [c for c in job["cameras"] if c not in objects or objects[c].type != "CAMERA"]
        if missing:
            raise Refusal(f"no camera {missing[0]!r} in the scene (cameras: {', '.join(o.name for o in all_cams)})",
                          where)
        cams = [objects[c] for c in job["cameras"]]
    else:
        cams = all_cams
    for cam in cams:
        check_camera(cam, where)
    # frames
    a, b = job.get("frames") or (scene.frame_start, scene.frame_end)
    if a < 0 or b <= a:
        raise Refusal(f"frames {a}:{b}: need 0 <= A < B (two frames or more)", where)
    frames = list(range(a, b + 1))
    if a < scene.frame_start or b > scene.frame_end:
        emit("warning", message=f"frames {a}:{b} reach beyond the scene's frame range {scene.frame_start}:"
                                f"{scene.frame_end}; the animation there is what Blender extrapolates (held keys)")
    r = scene.render
    if r.pixel_aspect_x != r.pixel_aspect_y:
        raise Refusal(f"pixel aspect {r.pixel_aspect_x:g}:{r.pixel_aspect_y:g}: Blender cannot write the passes' "
                      f"multilayer EXR with non-square pixels; set the pixel aspect to 1:1", where)
    if job.get("resolution"):
        width, height = job["resolution"]
    else:
        width = int(round(r.resolution_x * r.resolution_percentage / 100))
        height = int(round(r.resolution_y * r.resolution_percentage / 100))
    renderable = renderable_objects(scene, view_layer)
    participants = participants_of(scene, renderable, classes, where)
    if not participants:
        raise Refusal("the scene has no traffic participant (an object, a mesh or an empty above meshes, with a "
                      "custom property asdflow_class, e.g. 'car', visible in renders)", where)
    for p in participants.values():
        for name in [p["object"], *p["members"]]:
            if objects[name].instance_type in ("VERTS", "FACES") and objects[name].children:
                raise Refusal(f"object {name!r} (participant {p['object']!r}) instances its children on its "
                              f"{objects[name].instance_type.lower()}; make the instances real (Object > Apply > "
                              f"Make Instances Real) first", where)
    for p in participants.values():
        for name in p["members"]:
            check_member(objects[name], p["object"], scene, where)
    member_of = {m: oid for oid, p in participants.items() for m in p["members"]}
    background = [o.name for o in renderable if o.name not in member_of]
    for ob in bpy.data.objects:
        ob.pass_index = member_of.get(ob.name, 0)
    renders = Renders(scene, view_layer, width, height, int(job["samples"]))
    raw = Path(job["raw"])
    motion = Motion(scene, participants, background, where, made_real)
    info = {"blender": bpy.app.version_string, "scene": scene.name, "frames": frames,
            "frame_rate_hz": r.fps / r.fps_base, "width": width, "height": height,
            "cameras": {}, "participants": {str(k): v for k, v in participants.items()},
            "background": background, "poses": {}, "boxes": {}, "object_files": {}, "seconds": {}}
    seconds = {"passes": 0.0, "background": 0.0, "objects": 0.0, "rgb": 0.0, "scene": 0.0}
    def present_at(f):
        return {oid: p for oid, p in participants.items() if f not in p["absent"]}

    def object_poses(f):
        return {oid: rigid(objects[p["object"]].matrix_world, f"participant {p['object']!r}", where, mirror_ok=True)
                for oid, p in present_at(f).items()}

    # pass 1: which participants move non-rigidly (and is the background still; is no object's
    # render visibility animated)
    t = time.perf_counter()
    geometry = [o for o in scene.objects if o.type in GEOMETRY_TYPES]
    shown = {o.name: (o.hide_render, o.visible_camera) for o in geometry}
    for f in frames:
        scene.frame_set(f)
        for o in geometry:
            if (o.hide_render, o.visible_camera) != shown[o.name]:
                raise Refusal(animated_visibility(o, f), where)
        motion.observe(bpy.context.evaluated_depsgraph_get(), objects, object_poses(f), present_at(f))
    info["calibration"] = render_calibration(scene, view_layer, renders, renderable, raw / "calibration.exr")
    nonrigid = sorted(motion.nonrigid)
    prepare_nonrigid(scene, view_layer, participants, nonrigid, objects, where)
    info["nonrigid"] = {str(oid): motion.nonrigid[oid] for oid in nonrigid}
    info["motion_files"] = {}
    cache = {}

    def positions(f):
        """{id: {member: vertices}} of the non-rigid participants present at frame f, in their
        frames at f (evaluated once per frame)."""
        if not nonrigid:
            return {}
        if f not in cache:
            scene.frame_set(f)
            dg = bpy.context.evaluated_depsgraph_get()
            poses_f = object_poses(f)
            cache[f] = {oid: member_positions(participants[oid], objects, dg, np.linalg.inv(poses_f[oid]), where)
                        for oid in nonrigid if oid in poses_f}
        return cache[f]
    seconds["scene"] += time.perf_counter() - t

    total, done = len(frames) * len(cams), 0
    emit("progress", done=0, total=total)
    for i, f in enumerate(frames):
        t = time.perf_counter()
        neighbours = {"next": positions(frames[i + 1]) if i + 1 < len(frames) else {},
                      "prev": positions(frames[i - 1]) if i > 0 else {}}
        for old in [k for k in cache if k < f - 1]:
            del cache[old]
        scene.frame_set(f)
        dg = bpy.context.evaluated_depsgraph_get()
        present = present_at(f)
        present_members = {m for p in present.values() for m in p["members"]}
        for oid, p in participants.items():          # absent: not even a shadow in the RGB frame
            for m in p["members"]:
                if objects[m].hide_render != (m not in present_members):
                    objects[m].hide_render = m not in present_members
        poses = {"cameras": {}, "objects": {str(k): v for k, v in object_poses(f).items()}}
        moving = {}                          # id -> the directions whose AOV it carries at this frame
        for oid in nonrigid:
            if oid not in present:
                continue
            moving[oid] = [d for d in MOTION_AOVS if oid in neighbours[d]]
            for name in participants[oid]["members"]:
                attrs = objects[name].data.attributes
                n = len(objects[name].data.vertices)
                for d, attr in MOTION_AOVS.items():
                    pts = neighbours[d][oid][name] if oid in neighbours[d] else np.zeros((n, 3), np.float32)
                    attrs[attr].data.foreach_set("vector", np.ascontiguousarray(pts, np.float32).ravel())
                objects[name].data.update()
        dg = bpy.context.evaluated_depsgraph_get()
        world_pts = {}
        for oid, p in present.items():
            world_pts[oid] = [apply(np.array(objects[m].matrix_world), corners_local(objects[m], dg))
                              for m in p["members"]]
        present_ids = {m: oid for oid, p in present.items() for m in p["members"]}
        for inst in dg.object_instances:    # instances (geometry nodes, particles) a member makes
            if inst.is_instance and inst.parent is not None and inst.parent.original.name in present_ids:
                corners = np.array([tuple(c) for c in inst.object.bound_box], dtype=np.float64)
                world_pts[present_ids[inst.parent.original.name]].append(apply(np.array(inst.matrix_world), corners))
        world_pts = {oid: np.concatenate(pts) for oid, pts in world_pts.items()}
        seconds["scene"] += time.perf_counter() - t
        for cam in cams:
            K = intrinsics(cam, scene, width, height)
            wanted = job.get("intrinsics", {}).get(cam.name)
            if wanted is not None and not np.allclose(K, wanted, rtol=1e-6, atol=1e-5):
                raise RuntimeError(f"camera {cam.name}: built with K {K}, the description has {wanted}")
            prev = info["cameras"].setdefault(cam.name, K)
            if not np.allclose(prev, K, rtol=1e-9, atol=1e-9):
                raise Refusal(f"camera {cam.name!r} changes its intrinsics between frames (lens, sensor or shift "
                              f"animated); the capture has one K per camera", where)
            wc = world_from_camera(cam, where)
            poses["cameras"][cam.name] = wc
            scene.camera = cam
            folder = raw / f"{f:06d}" / cam.name
            (folder / "objects").mkdir(parents=True, exist_ok=True)
            boxes = {}
            for oid in present:
                box = box_in_view(world_pts[oid], wc, K, width, height, cam.data.clip_start)
                if box is not None:
                    boxes[str(oid)] = box
            info["boxes"][f"{f:06d}/{cam.name}"] = boxes
            t = time.perf_counter()
            show_only(objects, present_members | set(background), renderable)
            renders.gt(folder / "passes.exr")
            seconds["passes"] += time.perf_counter() - t
            t = time.perf_counter()
            show_only(objects, set(background), renderable)
            renders.gt(folder / "background.exr")
            seconds["background"] += time.perf_counter() - t
            t = time.perf_counter()
            for group in disjoint_groups(boxes):
                show_only(objects, {m for oid in group for m in participants[int(oid)]["members"]}, renderable)
                name = "+".join(group)
                renders.gt(folder / "objects" / f"{name}.exr", border=union_box([boxes[o] for o in group]))
                for oid in group:
                    info["object_files"][f"{f:06d}/{cam.name}/{oid}"] = f"{name}.exr"
                    if int(oid) in moving:
                        info["motion_files"][f"{f:06d}/{cam.name}/{oid}"] = moving[int(oid)]
            seconds["objects"] += time.perf_counter() - t
            show_only(objects, present_members | set(background), renderable)
            if job["samples"] > 0:
                t = time.perf_counter()
                renders.rgb(folder / "rgb.png")
                seconds["rgb"] += time.perf_counter() - t
            done += 1
            emit("progress", done=done, total=total)
        info["poses"][f"{f:06d}"] = {"cameras": {k: v.tolist() for k, v in poses["cameras"].items()},
                                     "objects": {k: v.tolist() for k, v in poses["objects"].items()}}
    info["seconds"] = seconds
    (raw / "info.json").write_text(json.dumps(info, indent=1))


# -- scenes built from a description (render-sequence --renderer blender) -----------------------------
def from_description(path):
    """Build the Blender scene described by ``path`` (written by :mod:`asdflow_gt.blender.town`)."""
    import build_scene          # beside this script, which is on sys.path as the script's folder
    return build_scene.build(path)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
