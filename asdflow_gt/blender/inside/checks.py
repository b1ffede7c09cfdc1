"""What the capture refuses in a scene: :class:`Refusal` (one line, exit 2) and the checks that
raise it. Runs inside Blender's Python; ``where`` is the ``.blend`` the message names."""

__all__ = ["Refusal", "animated_visibility", "check_camera", "check_frames", "check_instancing", "check_member",
           "check_pixel_aspect", "check_visibility"]


class Refusal(Exception):
    """Input the capture cannot represent: reported as one line, exit 2."""

    def __init__(self, message, path=None):
        super().__init__(message)
        self.message, self.path = message, path


def check_camera(cam, where):
    name = cam.name
    if not name or name in (".", "..") or any(c in name for c in '/\\,\0'):
        raise Refusal(f"camera {name!r}: the name is used as a folder and in comma-separated lists of cameras; "
                      f"rename it without '/', '\\' or ','", where)
    kind = cam.data.type
    if kind == "ORTHO":
        raise Refusal(f"camera {name!r} is orthographic; the capture needs a perspective camera", where)
    if kind == "PANO":
        raise Refusal(f"camera {name!r} is panoramic; the capture needs a perspective camera", where)
    if kind != "PERSP":
        raise Refusal(f"camera {name!r} has type {kind}; the capture needs a perspective camera", where)


def check_frames(a, b, scene, emit, where):
    """The frames A..B (both included) as a list; a warning when they reach beyond the scene's range."""
    if a < 0 or b <= a:
        raise Refusal(f"frames {a}:{b}: need 0 <= A < B (two frames or more)", where)
    if a < scene.frame_start or b > scene.frame_end:
        emit("warning", message=f"frames {a}:{b} reach beyond the scene's frame range {scene.frame_start}:"
                                f"{scene.frame_end}; the animation there is what Blender extrapolates (held keys)")
    return list(range(a, b + 1))


def check_pixel_aspect(render, where):
    if render.pixel_aspect_x != render.pixel_aspect_y:
        raise Refusal(f"pixel aspect {render.pixel_aspect_x:g}:{render.pixel_aspect_y:g}: Blender cannot write the "
                      f"passes' multilayer EXR with non-square pixels; set the pixel aspect to 1:1", where)


def check_instancing(participants, objects, where):
    """A participant's object that instances its children on its vertices or faces is refused."""
    for p in participants.values():
        for name in [p["object"], *p["members"]]:
            if objects[name].instance_type in ("VERTS", "FACES") and objects[name].children:
                raise Refusal(f"object {name!r} (participant {p['object']!r}) instances its children on its "
                              f"{objects[name].instance_type.lower()}; make the instances real (Object > Apply > "
                              f"Make Instances Real) first", where)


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


def check_visibility(geometry, shown, frame, where):
    """``geometry``'s render and camera visibility at ``frame`` must be ``shown``'s (name -> the
    pair at the start): animated visibility is refused."""
    for o in geometry:
        if (o.hide_render, o.visible_camera) != shown[o.name]:
            raise Refusal(animated_visibility(o, frame), where)
