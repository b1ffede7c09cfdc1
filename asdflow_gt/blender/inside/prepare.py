"""The scene made ready for the capture, inside Blender's Python: opened (or built from a
description), exactly one view layer rendered, the viewport made to hold what Cycles renders,
collection instances made real; then its cameras, frames, size and traffic participants, checked
(:mod:`checks`). Nothing is saved: the ``.blend`` on disk is not changed."""
import json
from dataclasses import dataclass
from pathlib import Path

from checks import (Refusal, check_camera, check_frames, check_instancing, check_member,
                    check_pixel_aspect)
from geometry import GEOMETRY_TYPES
from scene import build as build_description

__all__ = ["Prepared", "match_viewport_to_render", "open_scene", "participants_of", "prepare", "realize_instances",
           "render_visible_collections", "renderable_objects"]

#: instancing the capture makes real: a collection instance (how linked assets are placed)
REALIZED_INSTANCES = ("COLLECTION",)


@dataclass
class Prepared:
    """The scene of one job, checked: what the passes are rendered of."""
    scene: object
    view_layer: object
    where: object                 # the .blend that messages name
    objects: dict                 # name -> object
    cameras: list
    frames: list
    width: int
    height: int
    renderable: list              # the objects Cycles renders, in name order
    participants: dict            # instance id -> {"object", "class", "members", "instance", "absent"}
    background: list              # names of the renderable objects that belong to no participant
    made_real: dict               # object made real -> the collection instance it was made from


def prepare(job, emit):
    """Open the job's scene and check it: a :class:`Prepared`, or :class:`Refusal`. Every
    participant's objects get its instance id as ``pass_index`` (the Object Index pass)."""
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
    objects = {o.name: o for o in scene.objects}
    cams = pick_cameras(scene, objects, job.get("cameras"), where)
    a, b = job.get("frames") or (scene.frame_start, scene.frame_end)
    frames = check_frames(a, b, scene, emit, where)
    r = scene.render
    check_pixel_aspect(r, where)
    if job.get("resolution"):
        width, height = job["resolution"]
    else:
        width = int(round(r.resolution_x * r.resolution_percentage / 100))
        height = int(round(r.resolution_y * r.resolution_percentage / 100))
    renderable = renderable_objects(scene, view_layer)
    participants = participants_of(scene, renderable, list(job["classes"]), where)
    if not participants:
        raise Refusal("the scene has no traffic participant (an object, a mesh or an empty above meshes, with a "
                      "custom property asdflow_class, e.g. 'car', visible in renders)", where)
    check_instancing(participants, objects, where)
    for p in participants.values():
        for name in p["members"]:
            check_member(objects[name], p["object"], scene, where)
    member_of = {m: oid for oid, p in participants.items() for m in p["members"]}
    background = [o.name for o in renderable if o.name not in member_of]
    for ob in bpy.data.objects:
        ob.pass_index = member_of.get(ob.name, 0)
    return Prepared(scene, view_layer, where, objects, cams, frames, width, height, renderable, participants,
                    background, made_real)


def open_scene(job):
    """The job's scene: its ``.blend`` opened, or its description (``job["build"]``) built; a
    built scene's intrinsics go to ``job["intrinsics"]``, which the renders must reproduce."""
    import bpy
    if job.get("build"):
        build_description(job["build"])
        desc = json.loads(Path(job["build"]).read_text())
        job["intrinsics"] = {c["name"]: c["K"] for c in desc["cameras"]}
    else:
        path = job["blend"]
        try:
            bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
        except RuntimeError as exc:
            raise Refusal(f"Blender cannot open it: {str(exc).strip().splitlines()[-1]}", path) from None
    return bpy.context.scene


def bpy_view_layer(scene):
    import bpy
    return bpy.context.view_layer if bpy.context.view_layer.name in scene.view_layers else scene.view_layers[0]


def pick_cameras(scene, objects, names, where):
    """The cameras ``names`` (default: every camera object, in name order), checked."""
    all_cams = sorted((o for o in scene.objects if o.type == "CAMERA"), key=lambda o: o.name)
    if not all_cams:
        raise Refusal("the scene has no camera", where)
    if names:
        missing = [c for c in names if c not in objects or objects[c].type != "CAMERA"]
        if missing:
            raise Refusal(f"no camera {missing[0]!r} in the scene (cameras: {', '.join(o.name for o in all_cams)})",
                          where)
        cams = [objects[c] for c in names]
    else:
        cams = all_cams
    for cam in cams:
        check_camera(cam, where)
    return cams


def match_viewport_to_render(scene, view_layer):
    """Make the viewport depsgraph (the only one Python can evaluate) hold what Cycles renders, so
    that poses, vertices and boxes are those of the render: objects and collections disabled in
    viewports or hidden with the eye icon are shown (Cycles renders them unless hidden from
    render); every modifier is on in the viewport exactly when it is on in renders, subdivision at
    its render levels; curves, text, surfaces and metaballs at their render resolution."""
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


def _descendants(root, render_set) -> list:
    """The names of ``root`` and its descendants (down to another participant) that are rendered."""
    out = [root.name] if root.name in render_set else []
    for child in root.children:
        if "asdflow_class" not in child.keys():
            out += _descendants(child, render_set)
    return out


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
        members = _descendants(root, render_set)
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
