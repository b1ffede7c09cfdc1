"""The town's scene built in Blender from a description (:func:`asdflow_gt.blender.town.render_capture_blender`).

Runs inside Blender's Python, imported by :mod:`.prepare` (see :mod:`asdflow_gt.blender.town` for
what the description holds). Every mesh is flat-shaded triangles exactly as the pyrender backend
draws them; materials are Principled BSDF with base colour = texture x vertex colour x colour
factor, roughness 1, no metal (pyrender's material). The sun casts shadows; the world is the sky
colour, lighting the scene as an ambient term. Each triangle's plane id goes to the AOV named by
the description.
"""
import json
import math
from pathlib import Path

import numpy as np

from geometry import CV_FROM_BLENDER_CAMERA

__all__ = ["build"]


def _mesh(name, arrays, key):
    import bpy
    v, f = arrays[f"{key}.v"], arrays[f"{key}.f"]
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(v))
    me.vertices.foreach_set("co", v.astype(np.float32).ravel())
    me.loops.add(f.size)
    me.loops.foreach_set("vertex_index", f.astype(np.int32).ravel())
    me.polygons.add(len(f))
    me.polygons.foreach_set("loop_start", np.arange(0, f.size, 3, dtype=np.int32))
    me.update(calc_edges=True)
    loops = f.ravel()
    if f"{key}.uv" in arrays:
        uv = me.uv_layers.new(name="UVMap")
        uv.data.foreach_set("uv", arrays[f"{key}.uv"][loops].astype(np.float32).ravel())
    if f"{key}.c" in arrays:
        c = arrays[f"{key}.c"]
        attr = me.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
        attr.data.foreach_set("color", np.column_stack([c, np.ones(len(c))]).astype(np.float32).ravel())
    plane = me.attributes.new("asdflow_plane", "FLOAT", "FACE")
    plane.data.foreach_set("value", arrays[f"{key}.p"].astype(np.float32))
    for poly in me.polygons:
        poly.use_smooth = False
    return me


def _material(name, prim, folder, aov, has_colors):
    import bpy
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    nt = m.node_tree
    nodes, links = nt.nodes, nt.links
    bsdf = nodes.get("Principled BSDF")
    bsdf.inputs["Roughness"].default_value = 1.0
    bsdf.inputs["Metallic"].default_value = 0.0
    spec = bsdf.inputs.get("Specular IOR Level")
    if spec is not None:
        spec.default_value = 0.0
    color = nodes.new("ShaderNodeRGB")
    color.outputs[0].default_value = (*prim["color"], 1.0)
    out = color.outputs[0]
    def times(a, b):
        """The product of colour sockets ``a`` and ``b`` (a Mix node in RGBA mode)."""
        mix = nodes.new("ShaderNodeMix")
        mix.data_type, mix.blend_type = "RGBA", "MULTIPLY"
        mix.inputs["Factor"].default_value = 1.0
        links.new(a, mix.inputs[6])
        links.new(b, mix.inputs[7])
        return mix.outputs[2]
    if prim["texture"]:
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = bpy.data.images.load(str(Path(folder) / "textures" / prim["texture"]), check_existing=True)
        tex.interpolation = "Linear"
        out = times(out, tex.outputs["Color"])
    if has_colors:
        col = nodes.new("ShaderNodeAttribute")
        col.attribute_name = "Col"
        out = times(out, col.outputs["Color"])
    links.new(out, bsdf.inputs["Base Color"])
    attr = nodes.new("ShaderNodeAttribute")
    attr.attribute_name = "asdflow_plane"
    attr.attribute_type = "GEOMETRY"
    aov_out = nodes.new("ShaderNodeOutputAOV")
    aov_out.aov_name = aov
    links.new(attr.outputs["Fac"], aov_out.inputs["Value"])
    return m


def _keyframe(ob, matrix, frame):
    from mathutils import Matrix
    ob.matrix_world = Matrix([list(r) for r in matrix])
    ob.keyframe_insert("location", frame=frame)
    ob.keyframe_insert("rotation_quaternion", frame=frame)


def _keyframe_local(ob, matrix, frame):
    """Key a child's pose relative to its parent (``matrix_basis``; the parent inverse is identity)."""
    from mathutils import Matrix
    ob.matrix_basis = Matrix([list(r) for r in matrix])
    ob.keyframe_insert("location", frame=frame)
    ob.keyframe_insert("rotation_quaternion", frame=frame)


def _camera(scene, cam, width, height):
    import bpy
    data = bpy.data.cameras.new(cam["name"])
    ob = bpy.data.objects.new(cam["name"], data)
    scene.collection.objects.link(ob)
    K = np.array(cam["K"])
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if abs(fx - fy) > 1e-9 * fx:
        raise ValueError(f"camera {cam['name']}: fx != fy is not supported by the Blender renderer")
    data.sensor_fit, data.sensor_width = "HORIZONTAL", 36.0
    data.lens = fx * 36.0 / width
    m = max(width, height)
    data.shift_x = ((width - 1) / 2 - cx) / m
    data.shift_y = (cy - (height - 1) / 2) / m
    data.clip_start, data.clip_end = 0.01, 1e5
    ob.rotation_mode = "QUATERNION"
    for f, pose in enumerate(cam["poses"]):
        _keyframe(ob, np.array(pose) @ CV_FROM_BLENDER_CAMERA, f)
    return ob


def build(path):
    """Build the scene of the description ``path`` (a ``scene.json``) as the current Blender scene."""
    import bpy
    path = Path(path)
    desc = json.loads(path.read_text())
    arrays = dict(np.load(path.with_name("meshes.npz")))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.name = desc["name"][:60]
    frames = desc["frames"]
    scene.frame_start, scene.frame_end = frames[0], frames[-1]
    rate = float(desc["frame_rate_hz"])
    scene.render.fps = max(1, round(rate))
    scene.render.fps_base = scene.render.fps / rate
    scene.render.resolution_x, scene.render.resolution_y = desc["width"], desc["height"]
    scene.render.resolution_percentage = 100
    vl = scene.view_layers[0]
    aov = vl.aovs.add()
    aov.name, aov.type = desc["plane_aov"], "VALUE"
    for item in desc["items"]:
        root = None
        for j, prim in enumerate(item["primitives"]):
            name = item["name"] if j == 0 else f"{item['name']}.part{j}"
            me = _mesh(name, arrays, prim["key"])
            me.materials.append(_material(name, prim, path.parent, desc["plane_aov"], f"{prim['key']}.c" in arrays))
            ob = bpy.data.objects.new(name, me)
            scene.collection.objects.link(ob)
            if j == 0:
                root = ob
            else:
                ob.parent = root
        if item.get("parent"):
            root.parent = bpy.data.objects[item["parent"]]
            root.rotation_mode = "QUATERNION"
            for f, local in zip(frames, item["local_poses"]):
                _keyframe_local(root, local, f)
        if item.get("class"):
            root["asdflow_class"] = item["class"]
            root["asdflow_instance"] = int(item["instance"])
            if item["absent"]:
                root["asdflow_absent_frames"] = [int(f) for f in item["absent"]]
            root.rotation_mode = "QUATERNION"
            for f, pose in zip(frames, item["poses"]):
                _keyframe(root, pose, f)
    for cam in desc["cameras"]:
        ob = _camera(scene, cam, desc["width"], desc["height"])
        scene.camera = scene.camera or ob
    light = desc["lighting"]
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    z = np.array(light["sun_direction"], float)
    z /= np.linalg.norm(z)
    from mathutils import Vector
    sun.rotation_mode = "QUATERNION"
    sun.rotation_quaternion = Vector(z).to_track_quat("Z", "Y")
    sun.data.energy = float(light["sun_intensity"])
    sun.data.color = tuple(light.get("sun_color", (1.0, 1.0, 1.0)))
    sun.data.angle = math.radians(0.53)         # the sun's apparent diameter: slightly soft shadows
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("sky")
    world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (*light["sky_color"], 1.0)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world
    scene.view_settings.view_transform = "Standard"
    c = scene.cycles        # the town's matte world needs few bounces: sun, sky and one diffuse bounce
    c.max_bounces, c.diffuse_bounces, c.glossy_bounces = 3, 2, 1
    c.transmission_bounces, c.volume_bounces, c.transparent_max_bounces = 0, 0, 2
    return scene
