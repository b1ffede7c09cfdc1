"""Which participants move non-rigidly, and their per-pixel motion, inside Blender's Python.

A participant is non-rigid when one of its members' evaluated vertices, in the participant's own
frame, change over the frames (1e-5 of its size); the background must not move at all. A
non-rigid participant's member meshes get two point attributes, each vertex's position at the
neighbouring frames in the participant's frame there, which AOVs of its materials read
(:data:`shared.MOTION_AOVS`)."""
import numpy as np

from checks import Refusal
from geometry import apply, corners_local, evaluated_points, may_deform
from shared import MOTION_AOVS

__all__ = ["Motion", "Neighbours", "member_positions", "prepare_nonrigid", "set_neighbour_positions"]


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


class Neighbours:
    """The vertices of the non-rigid participants at a frame, in their frames there (evaluated
    once per frame, kept while a neighbouring frame may ask again)."""

    def __init__(self, s, nonrigid, object_poses):
        self.s, self.nonrigid, self.object_poses = s, nonrigid, object_poses
        self.cache = {}

    def __call__(self, f):
        """{id: {member: vertices}} of the non-rigid participants present at frame ``f``."""
        import bpy
        if not self.nonrigid:
            return {}
        if f not in self.cache:
            s = self.s
            s.scene.frame_set(f)
            dg = bpy.context.evaluated_depsgraph_get()
            poses_f = self.object_poses(f)
            self.cache[f] = {oid: member_positions(s.participants[oid], s.objects, dg, np.linalg.inv(poses_f[oid]),
                                                   s.where)
                             for oid in self.nonrigid if oid in poses_f}
        return self.cache[f]

    def around(self, frames, i):
        """{"next": ..., "prev": ...} of frame ``frames[i]`` (empty at the ends); frames before
        its previous one are forgotten."""
        out = {"next": self(frames[i + 1]) if i + 1 < len(frames) else {},
               "prev": self(frames[i - 1]) if i > 0 else {}}
        for old in [k for k in self.cache if k < frames[i] - 1]:
            del self.cache[old]
        return out


def set_neighbour_positions(s, nonrigid, present, neighbours):
    """Write each present non-rigid participant's neighbouring positions into its meshes'
    attributes (zeros where there is no neighbour); returns {id: the directions it carries}."""
    moving = {}
    for oid in nonrigid:
        if oid not in present:
            continue
        moving[oid] = [d for d in MOTION_AOVS if oid in neighbours[d]]
        for name in s.participants[oid]["members"]:
            data = s.objects[name].data
            attrs, n = data.attributes, len(data.vertices)
            for d, attr in MOTION_AOVS.items():
                pts = neighbours[d][oid][name] if oid in neighbours[d] else np.zeros((n, 3), np.float32)
                attrs[attr].data.foreach_set("vector", np.ascontiguousarray(pts, np.float32).ravel())
            data.update()
    return moving
