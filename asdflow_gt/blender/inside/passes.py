"""The renders, inside Blender's Python: every ground-truth pass (one sample at the pixel centre),
the calibration that measures where that sample lands, and the RGB frame.

What one camera-frame writes (:func:`render_camera_frame`), into ``{frame}/{camera}/``::

    passes.exr            full scene, 1 sample at the pixel centre: Depth, Vector, Object Index
    background.exr        participants hidden: Depth
    objects/{ids}.exr     participants alone, rendered inside their boxes: Depth (ids joined by +)
    rgb.png               Cycles, ``samples`` samples, the scene's pixel filter, denoised
"""
from geometry import box_in_view, disjoint_groups, union_box
from shared import CALIBRATION_AOV

__all__ = ["CALIBRATION_LENS_MM", "Renders", "gt_sampling", "render_calibration", "render_camera_frame", "show_only"]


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


#: the calibration camera's lens (a 36 mm sensor, horizontal fit)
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


def show_only(objects, visible_names, renderable):
    """Make exactly ``visible_names`` of the renderable objects visible to camera rays (ray
    visibility, which Cycles updates without rebuilding the scene, unlike ``hide_render``)."""
    for ob in renderable:
        want = ob.name in visible_names
        if ob.visible_camera != want:
            ob.visible_camera = want


def render_camera_frame(s, renders, folder, K, wc, cam, present, world_pts, seconds):
    """Render camera ``cam`` (its K, its ``world_from_camera`` ``wc``) at the current frame into
    ``folder``: the full scene, the empty scene, the participants alone (participants whose boxes
    do not overlap share one render) and RGB. Returns ({id: box}, {id: its object file's name})."""
    import time
    present_members = {m for p in present.values() for m in p["members"]}
    (folder / "objects").mkdir(parents=True, exist_ok=True)
    boxes = {}
    for oid in present:
        box = box_in_view(world_pts[oid], wc, K, s.width, s.height, cam.data.clip_start)
        if box is not None:
            boxes[str(oid)] = box
    t = time.perf_counter()
    show_only(s.objects, present_members | set(s.background), s.renderable)
    renders.gt(folder / "passes.exr")
    seconds["passes"] += time.perf_counter() - t
    t = time.perf_counter()
    show_only(s.objects, set(s.background), s.renderable)
    renders.gt(folder / "background.exr")
    seconds["background"] += time.perf_counter() - t
    t = time.perf_counter()
    files = {}
    for group in disjoint_groups(boxes):
        show_only(s.objects, {m for oid in group for m in s.participants[int(oid)]["members"]}, s.renderable)
        name = "+".join(group)
        renders.gt(folder / "objects" / f"{name}.exr", border=union_box([boxes[o] for o in group]))
        for oid in group:
            files[oid] = f"{name}.exr"
    seconds["objects"] += time.perf_counter() - t
    show_only(s.objects, present_members | set(s.background), s.renderable)
    if renders.samples > 0:
        t = time.perf_counter()
        renders.rgb(folder / "rgb.png")
        seconds["rgb"] += time.perf_counter() - t
    return boxes, files
