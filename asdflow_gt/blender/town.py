"""``render-sequence --renderer blender``: the built-in scene (town or scene file) through Cycles.

The scene is turned into a *description* (``scene.json``, ``meshes.npz`` and the procedural
textures as PNG) holding exactly the triangles, texture coordinates, colours and poses that the
pyrender backend draws (:func:`asdflow_gt.render.nodes.scene_nodes`), so both renderers see the
same geometry. Blender's side (:mod:`.inside.scene`) builds a Blender scene from it: one mesh object
per primitive (a participant's other primitives are its children, so they belong to its
instance), keyframed poses, a sun lamp that casts shadows and the sky colour as the world. Then
the same worker as ``blender-capture`` renders the passes. Each triangle also carries its plane id
(one per planar face group of one item) in an AOV, which the consistency check needs.
"""
from __future__ import annotations

import dataclasses
import io
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import write_file, write_png
from ..render.finish import apply_camera_model, fogged, has_camera_model
from ..render.nodes import RenderedSequence, capture_info, item_from_piece, plane_groups, scene_nodes
from ..render.scene import Scene
from ..render.town.textures import texture
from .capture import _Raw, vector_pass_agreement
from .runner import run_worker

__all__ = ["PLANE_AOV", "foggy", "render_capture_blender", "write_description"]

#: the AOV holding each triangle's plane id
PLANE_AOV = "asdflow_plane"


def _tris(p) -> np.ndarray:
    return p.vertices[p.faces.reshape(-1)].astype(np.float64)


class _Description:
    def __init__(self, folder: Path):
        self.folder = folder
        (folder / "textures").mkdir(parents=True, exist_ok=True)
        self.arrays, self.textures, self.next_plane = {}, {}, 1

    def texture_file(self, key) -> str | None:
        if key is None or key[0] is None:
            return None
        name = f"{key[0]}_{int(key[1])}.png"
        if name not in self.textures:
            write_png(self.folder / "textures" / name, texture(*key))
            self.textures[name] = True
        return name

    def primitive(self, key: str, p) -> dict:
        self.arrays[f"{key}.v"] = p.vertices.astype(np.float32)
        self.arrays[f"{key}.f"] = p.faces.reshape(-1, 3).astype(np.int32)
        if p.uv is not None:
            self.arrays[f"{key}.uv"] = p.uv.astype(np.float32)
        if p.colors is not None:
            self.arrays[f"{key}.c"] = np.asarray(p.colors, np.float32)
        groups = plane_groups(_tris(p))
        self.arrays[f"{key}.p"] = (self.next_plane + groups).astype(np.float32)
        self.next_plane += int(groups.max()) + 1
        if self.next_plane >= 1 << 24:
            raise InputError("the scene has more than 2^24 planar faces: the plane AOV holds float32 integers")
        return {"key": key, "texture": self.texture_file(p.texture), "color": [float(c) for c in p.color]}


def write_description(scene: Scene, folder) -> Path:
    """Write the description of ``scene`` into ``folder``; returns the path of its ``scene.json``."""
    folder = Path(folder)
    d = _Description(folder)
    sn = scene_nodes(scene)
    sizes = {(c.width, c.height) for c in scene.rig.cameras}
    if len(sizes) != 1:
        raise InputError(f"Blender renders every camera of a rig at one resolution; this rig has {sorted(sizes)}: "
                         f"give its cameras one size")
    (width, height), = sizes
    frames = list(range(scene.n_frames))
    times = [scene.time(i) for i in frames]
    items = []
    by_key = {spec.key: spec for spec in sn.nodes}
    if "bg" in by_key:
        for j, p in enumerate(by_key["bg"].primitives):
            items.append({"name": f"background.{j:03d}", "primitives": [d.primitive(f"bg{j}", p)]})
    for ob in scene.objects:
        spec = by_key[("obj", ob.instance_id)]
        poses, absent, last = [], [], None
        for i, t in zip(frames, times):
            pose = ob.trajectory.pose(t)
            if pose is None:
                absent.append(i)
            else:
                last = pose
            poses.append(pose)
        if last is None:
            continue                                   # never in the sequence
        first = next(p for p in poses if p is not None)
        filled, prev = [], first
        for p in poses:
            prev = p if p is not None else prev
            filled.append(prev.tolist())
        name = f"{ob.class_name}.{ob.instance_id:04d}"
        items.append({"name": name, "class": ob.class_name,
                      "instance": ob.instance_id, "absent": absent, "poses": filled,
                      "primitives": [d.primitive(f"o{ob.instance_id}_{j}", p) for j, p in enumerate(spec.primitives)]})
        # an articulated object's moving pieces: children of the object, each keyframed at its
        # joint's transform for the distance travelled (vertices relative to the pivot, as drawn)
        for k, joint in enumerate(sn.joints.get(ob.instance_id, ()), start=1):
            piece = by_key[("obj", ob.instance_id, k)]
            local = [item_from_piece(joint, ob.trajectory.distance(t)).tolist() for t in times]
            items.append({"name": f"{name}.{joint.name}", "parent": name, "local_poses": local,
                          "primitives": [d.primitive(f"o{ob.instance_id}_{k}_{j}", p)
                                         for j, p in enumerate(piece.primitives)]})
    cams = [{"name": c.name, "K": c.intrinsics.K.tolist(),
             "poses": [scene.world_from_camera(c.name, i).tolist() for i in frames]} for c in scene.rig.cameras]
    light = scene.lighting
    desc = {"name": scene.name, "frames": frames, "frame_rate_hz": scene.frame_rate_hz, "width": width,
            "height": height, "cameras": cams, "items": items, "plane_aov": PLANE_AOV,
            "lighting": {"sun_direction": list(light.sun_direction), "sun_intensity": light.sun_intensity,
                         "ambient": light.ambient, "sky_color": list(light.sky_color),
                         "sun_color": list(light.sun_color)}}
    buf = io.BytesIO()
    np.savez(buf, **d.arrays)
    write_file(folder / "meshes.npz", buf.getvalue())
    return write_file(folder / "scene.json", json.dumps(desc))


def foggy(rgb: np.ndarray, depth: np.ndarray, lighting) -> np.ndarray:
    """The scene's fog over a Cycles frame, the pyrender backend's model: in linear light, each
    pixel's colour mixed with the fog colour by ``exp(-density * z)`` (its z-depth; the sky is all
    fog). (H, W, 3) uint8 -> (H, W, 3) uint8."""
    lin = fogged((rgb.astype(np.float64) / 255.0) ** 2.2, depth, lighting.fog_density, lighting.fog_color)
    return np.ascontiguousarray(np.clip(np.rint(lin ** (1 / 2.2) * 255.0), 0, 255).astype(np.uint8))


def render_capture_blender(scene: Scene, *, samples: int = 16, progress=None) -> RenderedSequence:
    """Render ``scene`` with Cycles: the same records as :func:`asdflow_gt.render.gl.capture.render_capture`
    (the capture in memory, the plane-id map of every view, seconds per pass)."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="asdflow-blender-town-") as tmp:
        tmp = Path(tmp)
        desc = write_description(scene, tmp / "description")
        t_desc = time.perf_counter() - t0
        raw_dir = tmp / "raw"
        raw_dir.mkdir()
        job = {"blend": f"<{scene.name}>", "build": str(desc), "raw": str(raw_dir), "cameras": None,
               "frames": [0, scene.n_frames - 1], "resolution": None, "samples": int(samples),
               "classes": sorted({o.class_name for o in scene.objects}) or ["car"]}
        run_worker(job, where=f"<{scene.name}>", progress=progress)
        raw = _Raw(raw_dir, Path(f"{scene.name}.blend"), keep_aovs=(PLANE_AOV,))
        cap = raw.capture()
        frame_index = {scene.frame_name(i): i for i in range(scene.n_frames)}
        scene_rgb = {}
        for (frame, name), cf in cap.frames_by_camera.items():
            if cf.rgb is not None:      # the fog, then the camera model: the order of the GL renderer
                rgb = foggy(cf.rgb, cf.depth, scene.lighting) if scene.lighting.fog_density > 0 else cf.rgb
                cam = scene.rig.camera(name)
                if has_camera_model(cam):
                    scene_rgb[(frame, name)] = rgb
                    rgb = apply_camera_model(rgb, cf.intrinsics.K, cam, scene.seed, frame_index[frame])
                cap.frames_by_camera[(frame, name)] = dataclasses.replace(cf, rgb=rgb)
        info = capture_info(scene)
        cap.info = dataclasses.replace(info, cameras=cap.info.cameras, extra={
            **info.extra, "renderer": f"blender {raw.info['blender']} cycles", "rgb_samples": int(samples)})
        agreement = vector_pass_agreement(cap, raw)
        summary = {k: agreement[k][w] for k, w in (("standard_flow_vs_vector_pass", "worst_within_1e-3"),
                                                   ("depth_vs_depth_pass", "worst_within_1e-4_relative"))}
        surfaces = {key: np.rint(aovs[PLANE_AOV]).astype(np.uint32) for key, aovs in raw.aovs.items()}
    seconds = {"description": t_desc, **{f"blender.{k}": v for k, v in raw.info["seconds"].items()}}
    return RenderedSequence(capture=cap, surfaces=surfaces, seconds=seconds,
                            stats={"renderer": "blender", "blender": raw.info["blender"], "rgb_samples": int(samples),
                                   "blender_passes_agreement": summary}, scene_rgb=scene_rgb)
