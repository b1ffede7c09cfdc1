"""Scenes for the Blender tests, built by Blender's Python (not collected by pytest).

    BLENDER_PYTHON tests/blender_scenes.py KIND OUT.blend [KIND OUT.blend ...]

(several scenes, one Blender start)

KIND: ``street`` (examples/blender_scene.py as it is), ``shifted`` (the street seen by a camera with
lens shift, vertical sensor fit, a portrait image and a rolled pose), non-rigid participants
(``shape-keys``, ``armature``, ``child-moves``, ``nonrigid``: the person bends at an armature
joint and all four wheels of the car spin), ``rig`` (the van's class on an animated empty, its
mesh a mirrored child), ``compositor`` (a File Output node in the compositor), or a scene the capture must refuse: ``topology``
(a Build modifier), ``subsurf`` (a deforming person subdivided after its armature),
``background-moves``, ``ortho``, ``pano``, ``no-camera``, ``no-participant``, ``bad-class``,
``hidden-background-moves`` (moving, hidden in the viewport), ``animated-visibility`` (a
keyframed hide_render), ``pixel-aspect`` (non-square pixels), ``vertex-instances``,
``instance-background-moves`` (a moving collection instance without a class),
``instance-animated`` (keyframes inside the instanced collection), ``unbaked-rigid-body``,
``displacement`` (a participant's material displaces its surface), ``gn-instances`` (a moving
participant ``Boxes`` made only of geometry-nodes instances). ``markers-and-layers``: a
second camera bound to a timeline marker, and an active view layer that is not the first. ``instances``: the
van is a collection instance of an excluded asset collection, the person is disabled in
viewports, the car hidden with the eye icon, and an extruded text ``Sign`` is a participant.
"""
import math
import sys
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
import blender_scene  # noqa: E402


def moving_empty(scene, name, location, degrees):
    """An empty at ``location`` that moves 1.5 m along -x and turns by ``degrees`` from frame 1 to 5."""
    empty = bpy.data.objects.new(name, None)
    scene.collection.objects.link(empty)
    empty.location = location
    empty.keyframe_insert("location", frame=1)
    empty.location.x -= 1.5
    empty.rotation_euler = (0, 0, math.radians(degrees))
    empty.keyframe_insert("location", frame=5)
    empty.keyframe_insert("rotation_euler", frame=5)
    return empty


def main(kind, out):
    scene = blender_scene.build()
    ob = bpy.data.objects
    if kind == "shifted":
        cam = ob["Front"]
        cam.data.shift_x, cam.data.shift_y = 0.08, -0.05
        cam.data.sensor_fit, cam.data.sensor_height = "VERTICAL", 20.0
        scene.render.resolution_x, scene.render.resolution_y = 180, 240
        cam.rotation_euler[1] = math.radians(4)
        cam.keyframe_insert("rotation_euler", frame=3)
    elif kind == "shape-keys":
        person = ob["Person"]
        person.shape_key_add(name="Basis")
        k = person.shape_key_add(name="lean")
        for v in k.data:
            v.co.x += 0.3 * v.co.z
        k.value = 0.0
        k.keyframe_insert("value", frame=1)
        k.value = 1.0
        k.keyframe_insert("value", frame=5)
    elif kind in ("armature", "nonrigid", "subsurf"):
        arm = bpy.data.objects.new("Skeleton", bpy.data.armatures.new("Skeleton"))
        scene.collection.objects.link(arm)
        bpy.context.view_layer.objects.active = arm
        bpy.ops.object.mode_set(mode="EDIT")
        bone = arm.data.edit_bones.new("spine")
        bone.head, bone.tail = (12, 5, 0), (12, 5, 1.75)
        bpy.ops.object.mode_set(mode="OBJECT")
        person = ob["Person"]
        person.animation_data_clear()
        person.location = (12, 5, 0.875)
        group = person.vertex_groups.new(name="spine")
        group.add([v.index for v in person.data.vertices if v.co.z > 0], 1.0, "REPLACE")
        mod = person.modifiers.new("Armature", "ARMATURE")
        mod.object = arm
        pb = arm.pose.bones["spine"]
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = (0, 0, 0)
        pb.keyframe_insert("rotation_euler", frame=1)
        pb.rotation_euler = (math.radians(20), 0, 0)
        pb.keyframe_insert("rotation_euler", frame=5)
        if kind == "subsurf":
            person.modifiers.new("Subdivision", "SUBSURF")
        if kind == "nonrigid":
            for w in ("FL", "FR", "RL", "RR"):
                wheel = ob[f"Car.Wheel.{w}"]
                wheel.rotation_euler = (0, 0, 0)
                wheel.keyframe_insert("rotation_euler", frame=1)
                wheel.rotation_euler = (0, -4.0, 0)       # rolling forward, about the axle
                wheel.keyframe_insert("rotation_euler", frame=5)
    elif kind == "rig":
        # the class on an animated empty whose child is the (mirrored) van mesh
        van = ob["Van"]
        del van["asdflow_class"]
        rig = moving_empty(scene, "VanRig", van.location.copy(), 10)
        rig["asdflow_class"] = "truck"
        van.parent = rig
        van.location = (0, 0, 0)
        van.scale = (-1.0, 1.0, 1.0)
    elif kind == "compositor":
        # a compositor whose File Output node writes next to the .blend (``{out}.compositor/``)
        ng = bpy.data.node_groups.new("comp", "CompositorNodeTree")
        scene.compositing_node_group = ng
        rl, fo = ng.nodes.new("CompositorNodeRLayers"), ng.nodes.new("CompositorNodeOutputFile")
        fo.directory = str(out) + ".compositor/"
        fo.file_output_items.new("RGBA", "Image")
        ng.links.new(rl.outputs["Image"], fo.inputs["Image"])
    elif kind == "topology":
        build = ob["Person"].modifiers.new("Build", "BUILD")
        build.frame_start, build.frame_duration = 1, 4
    elif kind == "child-moves":
        wheel = ob["Car.Wheel.FL"]
        wheel.rotation_euler = (0, 0, 0)
        wheel.keyframe_insert("rotation_euler", frame=1)
        wheel.rotation_euler = (0, math.radians(90), 0)
        wheel.keyframe_insert("rotation_euler", frame=5)
    elif kind in ("background-moves", "hidden-background-moves"):
        house = ob["House.L"]
        house.keyframe_insert("location", frame=1)
        house.location.x += 2
        house.keyframe_insert("location", frame=5)
        if kind == "hidden-background-moves":
            house.hide_set(True)                                # hidden in the viewport only
    elif kind == "gn-instances":
        # a moving participant whose geometry is only instances (geometry nodes: cubes on a line,
        # reaching 3 m beyond the empty mesh's bounds)
        me = bpy.data.meshes.new("Boxes")
        boxes = bpy.data.objects.new("Boxes", me)
        scene.collection.objects.link(boxes)
        boxes["asdflow_class"] = "truck"
        tree = bpy.data.node_groups.new("boxes", "GeometryNodeTree")
        tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
        line, cube = tree.nodes.new("GeometryNodeMeshLine"), tree.nodes.new("GeometryNodeMeshCube")
        place, out_node = tree.nodes.new("GeometryNodeInstanceOnPoints"), tree.nodes.new("NodeGroupOutput")
        line.inputs["Count"].default_value = 4
        line.inputs["Offset"].default_value = (1.0, 0.0, 0.0)
        cube.inputs["Size"].default_value = (0.6, 0.6, 0.6)
        tree.links.new(line.outputs["Mesh"], place.inputs["Points"])
        tree.links.new(cube.outputs["Mesh"], place.inputs["Instance"])
        tree.links.new(place.outputs["Instances"], out_node.inputs["Geometry"])
        boxes.modifiers.new("boxes", "NODES").node_group = tree
        boxes.location = (9, 2.5, 0.5)
        boxes.keyframe_insert("location", frame=1)
        boxes.location = (9, 1.5, 0.5)
        boxes.keyframe_insert("location", frame=5)
    elif kind == "unbaked-rigid-body":
        person = ob["Person"]
        person.animation_data_clear()
        with bpy.context.temp_override(scene=scene, object=person, active_object=person, selected_objects=[person]):
            bpy.ops.rigidbody.world_add()
            bpy.ops.rigidbody.object_add()
    elif kind == "displacement":
        mat = bpy.data.materials.new("bumpy")
        mat.use_nodes = True
        nodes = mat.node_tree.nodes
        disp = nodes.new("ShaderNodeDisplacement")
        mat.node_tree.links.new(disp.outputs[0], nodes["Material Output"].inputs["Displacement"])
        mat.displacement_method = "DISPLACEMENT"
        ob["Person"].data.materials.clear()
        ob["Person"].data.materials.append(mat)
    elif kind == "markers-and-layers":
        # a camera bound to a timeline marker, and an active view layer that is not the first
        side = bpy.data.objects.new("Side", bpy.data.cameras.new("Side"))
        scene.collection.objects.link(side)
        side.location, side.rotation_euler = (20, 20, 30), (0.6, 0, 2.5)
        scene.timeline_markers.new("cut", frame=1).camera = side
        layer = scene.view_layers.new("Active")
        bpy.context.window.view_layer = layer
    elif kind in ("instances", "instance-background-moves", "instance-animated"):
        # the van as a collection instance (how linked assets are placed): its mesh in an asset
        # collection excluded from the view layer, placed by an animated empty
        van = ob["Van"]
        del van["asdflow_class"]
        asset = bpy.data.collections.new("VanAsset")
        scene.collection.children.link(asset)
        for c in list(van.users_collection):
            c.objects.unlink(van)
        asset.objects.link(van)
        where = van.location.copy()
        van.location = (0, 0, 1.2)
        bpy.context.view_layer.layer_collection.children["VanAsset"].exclude = True
        if kind == "instance-animated":                          # animation inside the asset
            van.keyframe_insert("location", frame=1)
            van.location.z += 0.5
            van.keyframe_insert("location", frame=5)
        inst = moving_empty(scene, "VanInstance", (where.x, where.y, 0), 8)
        inst.instance_type, inst.instance_collection = "COLLECTION", asset
        if kind == "instances":
            inst["asdflow_class"] = "truck"
            # participants Cycles renders but the viewport does not show
            ob["Person"].hide_viewport = True                 # Disable in Viewports
            ob["Car"].hide_set(True)                           # the eye icon
            # a rigid, moving text participant, extruded (its bound_box is flat)
            text = bpy.data.objects.new("Sign", bpy.data.curves.new("Sign", "FONT"))
            scene.collection.objects.link(text)
            text.data.body, text.data.extrude, text.data.size = "GO", 0.15, 1.5
            text.rotation_euler = (math.radians(90), 0, math.radians(-90))
            text["asdflow_class"] = "bicycle"
            text.location = (9, 2.5, 3.0)
            text.keyframe_insert("location", frame=1)
            text.location = (9, 1.0, 3.2)
            text.keyframe_insert("location", frame=5)
    elif kind == "animated-visibility":
        person = ob["Person"]
        person.keyframe_insert("hide_render", frame=1)
        person.hide_render = True
        person.keyframe_insert("hide_render", frame=3)
        person.hide_render = False
    elif kind == "pixel-aspect":
        scene.render.pixel_aspect_x = 1.25
    elif kind == "vertex-instances":
        # the car's wheels instanced on the vertices of the car (instance_type VERTS)
        ob["Car"].instance_type = "VERTS"
    elif kind in ("ortho", "pano"):
        ob["Front"].data.type = "ORTHO" if kind == "ortho" else "PANO"
    elif kind == "no-camera":
        bpy.data.objects.remove(ob["Front"])
    elif kind == "no-participant":
        for name in ("Car", "Person", "Van"):
            del ob[name]["asdflow_class"]
    elif kind == "bad-class":
        ob["Van"]["asdflow_class"] = "lorry"
    elif kind != "street":
        raise SystemExit(f"unknown kind {kind!r}")
    bpy.ops.wm.save_as_mainfile(filepath=str(out))


if __name__ == "__main__":
    pairs = sys.argv[1:]
    if not pairs or len(pairs) % 2:
        raise SystemExit("usage: blender_scenes.py KIND OUT.blend [KIND OUT.blend ...]")
    for kind, out in zip(pairs[::2], pairs[1::2]):
        main(kind, out)
