"""Build a small animated street in Blender and save it as a ``.blend`` (run with Blender's Python).

    .venv-blender/bin/python examples/blender_scene.py out/street.blend
    .venv/bin/asdflow-gt blender-capture out/street.blend --out out/street-capture
    .venv/bin/asdflow-gt from-capture out/street-capture --out out/street-samples

What makes it a scene for asdflow-gt: every traffic participant is a mesh object with a custom
property ``asdflow_class`` (a class name of the table: car, person, bicycle, ...); its child
meshes without a class of their own (the car's wheels) belong to the same instance; every other
visible mesh is static background. The camera moves forward and turns, a car drives across and
passes behind a van, a person walks along the pavement. Frames 1-5, 320x240.
"""
import math
import os
import sys

import bpy


def material(name, rgb, roughness=0.5):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    bsdf = m.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*rgb, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    return m


def mesh_object(name, verts, faces, location, mat, parent=None):
    """A mesh object of ``verts`` and ``faces`` with material ``mat``, linked to the scene at
    ``location`` (its parent's coordinates)."""
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.materials.append(mat)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = location
    ob.parent = parent
    return ob


def box(name, size, location, mat, parent=None):
    """An axis-aligned box mesh (size = full extents) centred on ``location`` (parent's coordinates)."""
    sx, sy, sz = (s / 2 for s in size)
    verts = [(x, y, z) for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return mesh_object(name, verts, faces, location, mat, parent)


def cylinder(name, radius, depth, location, mat, parent=None, n=16):
    """A cylinder whose axis is y (a wheel), centred on ``location``."""
    verts = [(radius * math.cos(2 * math.pi * i / n), y, radius * math.sin(2 * math.pi * i / n))
             for y in (-depth / 2, depth / 2) for i in range(n)]
    faces = [tuple(range(n)), tuple(range(2 * n - 1, n - 1, -1))]
    faces += [(i, (i + 1) % n, n + (i + 1) % n, n + i) for i in range(n)]
    return mesh_object(name, verts, faces, location, mat, parent)


def keyframes(ob, frames_locations, rotations=None):
    for i, (f, loc) in enumerate(frames_locations):
        ob.location = loc
        ob.keyframe_insert("location", frame=f)
        if rotations is not None:
            ob.rotation_euler = rotations[i]
            ob.keyframe_insert("rotation_euler", frame=f)


def build():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 5
    scene.render.resolution_x, scene.render.resolution_y = 320, 240
    scene.render.fps = 10
    grey, dark, red, blue, skin = (material("asphalt", (0.2, 0.2, 0.22), 0.9), material("tyre", (0.03, 0.03, 0.03)),
                                   material("paint red", (0.6, 0.05, 0.04), 0.3),
                                   material("paint white", (0.8, 0.8, 0.78), 0.4),
                                   material("coat", (0.15, 0.2, 0.45)))
    wall = material("brick", (0.45, 0.25, 0.18), 0.8)
    box("Road", (80, 14, 0.02), (20, 0, -0.01), grey)
    box("House.L", (30, 8, 9), (25, 12, 4.5), wall)
    box("House.R", (20, 8, 12), (30, -12, 6), wall)
    # a van parked on the right: the car passes behind it
    van = box("Van", (5.0, 2.0, 2.4), (14, -3.2, 1.2), blue)
    van["asdflow_class"] = "truck"
    # a car crossing from right to left behind the van, wheels as child meshes
    car = box("Car", (4.2, 1.8, 1.1), (0, 0, 0.85), red)
    car["asdflow_class"] = "car"
    for name, (x, y) in {"FL": (1.3, 0.9), "FR": (1.3, -0.9), "RL": (-1.3, 0.9), "RR": (-1.3, -0.9)}.items():
        cylinder(f"Car.Wheel.{name}", 0.33, 0.25, (x, y, -0.5), dark, parent=car)
    keyframes(car, [(1, (22, -9, 0.85)), (5, (21, -1, 0.85))],
              [(0, 0, math.radians(100)), (0, 0, math.radians(95))])
    # a person walking along the left pavement
    person = box("Person", (0.4, 0.5, 1.75), (0, 0, 0.875), skin)
    person["asdflow_class"] = "person"
    keyframes(person, [(1, (12, 5, 0.875)), (5, (13.2, 5, 0.875))])
    # the camera drives forward and turns slightly left, 1.5 m above the road
    cam = bpy.data.objects.new("Front", bpy.data.cameras.new("Front"))
    scene.collection.objects.link(cam)
    cam.data.lens, cam.data.sensor_width = 24.0, 36.0
    scene.camera = cam
    keyframes(cam, [(1, (0, 0, 1.5)), (5, (2.5, 0.2, 1.6))],
              [(math.radians(90), 0, math.radians(-90)), (math.radians(88), 0, math.radians(-86))])
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(40), math.radians(20), math.radians(30))
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.5, 0.65, 0.9, 1.0)
    scene.world = world
    return scene


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    path = os.path.abspath(argv[0] if argv else "street.blend")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    build()
    bpy.ops.wm.save_as_mainfile(filepath=path)
    print(f"wrote {path}")
