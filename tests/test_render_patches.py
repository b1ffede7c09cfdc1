"""Every patch of pyrender (``render/gl/patches.py``) against stock pyrender: the same pixels,
or, for the 0-sample framebuffer, the same GL calls with 0 samples; the version and signature
guard; no global effect at import time."""
from __future__ import annotations

import contextlib
import inspect
import json
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from asdflow_gt.analytic import camera_pose
from asdflow_gt.render.gl import backend
from asdflow_gt.render.gl import patches as pyrender_patches
from asdflow_gt.render.gl.backend import SceneRenderer, View
from asdflow_gt.render.gl.capture import RenderOptions, render_capture
from asdflow_gt.render.nodes import NodeSpec, PrimitiveSpec, id_colors, scene_nodes
from asdflow_gt.render.shapes import shape_parts
from asdflow_gt.render.gl.patches import PATCHED_METHODS, PYRENDER_VERSION, check_pyrender, import_pyrender
from asdflow_gt.render.scene import Material, Shape, placement
from asdflow_gt.render.town import town_scene

pytestmark = pytest.mark.slow          # renders towns or runs the docs: the slow part (docs/testing.md)

REPO = Path(__file__).resolve().parents[1]
W, H = 96, 72
K = np.array([[70.0, 0.0, (W - 1) / 2 + 3.3], [0.0, 76.0, (H - 1) / 2 - 2.1], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def patches():
    p = backend.renderer_patches()
    assert p.installed == set(PATCHED_METHODS)
    return p


def _assert_same_capture(a, b):
    """Every camera frame of ``b`` equals ``a``'s (``a`` may hold more cameras: a camera renders
    the same whichever others are rendered); returns the number of objects compared."""
    objects = 0
    assert b.frames_by_camera and set(b.frames_by_camera) <= set(a.frames_by_camera)
    for key, fb in b.frames_by_camera.items():
        fa = a.frames_by_camera[key]
        for f in ("depth", "instance", "background", "semantic", "rgb"):
            assert np.array_equal(getattr(fa, f), getattr(fb, f)), (key, f)
        assert fa.objects.keys() == fb.objects.keys()
        for oid in fa.objects:
            assert (fa.objects[oid].x0, fa.objects[oid].y0) == (fb.objects[oid].x0, fb.objects[oid].y0)
            assert np.array_equal(fa.objects[oid].depth, fb.objects[oid].depth)
            objects += 1
    return objects


@pytest.fixture(scope="module")
def patched_town(patches):
    """A town through the patched renderer, and its scene (rendered once for every case below)."""
    scene = town_scene(3, n_frames=2, width=96, height=54).with_overrides(cameras=["front", "left"])
    return scene, render_capture(scene).capture


@pytest.mark.parametrize("names", [("_update_context",), ("_sorted_mesh_nodes",), ("_configure_forward_pass_viewport",),
                                   ("_update_context", "_sorted_mesh_nodes", "_configure_forward_pass_viewport")])
def test_patched_passes_equal_stock_pyrender(patches, patched_town, names):
    """The context update once per scene, the sort over visible nodes and the scissored viewport
    change no pixel of any pass (without the scissor the whole frame is drawn and the same window
    read back). One patch at a time on one camera; all three on both."""
    scene, fast = patched_town
    if len(names) == 1:
        scene = scene.with_overrides(cameras=["left"])
    with patches.stock(*names):
        assert not patches.installed & set(names)
        stock = render_capture(scene).capture
    assert patches.installed == set(PATCHED_METHODS)
    assert _assert_same_capture(fast, stock) > 10


def _town_renderer():
    scene = town_scene(3, n_frames=2, width=W, height=H)
    sn = scene_nodes(scene)
    r = SceneRenderer(sn.nodes, sky_color=scene.lighting.sky_color)
    ids = [k for k in r.nodes if k == "bg_ids" or k[0] == "obj_ids"]
    vis = [k for k in r.nodes if k not in ids]
    return r, View(K, scene.world_from_camera("front", 0), W, H, 0.5, 300.0), ids, vis


def test_read_back_equals_stock_read_back(patches):
    """Full-frame passes: the same colour as pyrender's read-back (which blits, then reads), the
    same hit mask and depth to float32 rounding (pyrender linearises in float32, we in float64)."""
    r, view, ids, vis = _town_renderer()
    ours, stock = {}, {}
    for out, ctx in ((ours, contextlib.nullcontext()), (stock, patches.stock("_read_main_framebuffer"))):
        with ctx:
            r.show(ids)
            out["ids"], out["ids_depth"] = r.ids(view)
            out["depth"] = r.depth(view)
            r.show(vis)
            out["rgb"] = r.rgb(view)
    assert patches.installed == set(PATCHED_METHODS)
    assert np.array_equal(ours["ids"], stock["ids"]) and np.array_equal(ours["rgb"], stock["rgb"])
    assert len(np.unique(ours["ids"])) > 20
    for k in ("ids_depth", "depth"):
        a, b = ours[k], stock[k]
        assert np.array_equal(a > 0, b > 0) and (a > 0).mean() > 0.5
        hit = a > 0
        assert np.max(np.abs(a[hit] - b[hit]) / a[hit]) < 2e-5, k


def _id_node(key, shape, pose, iid):
    parts = shape_parts(shape, Material())
    prims = tuple(PrimitiveSpec(p.vertices, p.normals, p.faces, None, None, id_colors(np.full(len(p.vertices), iid)))
                  for p in parts)
    return NodeSpec(key, prims, pose)


def _id_renderer():
    plane = _id_node("plane", Shape("plane", (400.0, 400.0)), placement((12.0, 1.0, 0.6), 30.0, 25.0), 255)
    sphere = _id_node("sphere", Shape("sphere", (0.8,)), placement((6.0, 1.1, 1.7), 0.0), 255 << 8)
    r = SceneRenderer([plane, sphere])
    r.show(["plane", "sphere"])
    return r, View(K, camera_pose((0.0, 0.0, 1.5), 0.1), W, H, 0.5, 300.0)


def test_single_sample_framebuffer_renders_stock_pixels_away_from_edges_and_never_blends(patches):
    """Stock pyrender (4 samples) blends ids at edges; the 0-sample framebuffer shows only the
    ids drawn, and wherever MSAA cannot matter (the 3x3 neighbourhood shows one id) both agree."""
    r, view = _id_renderer()
    with patches.stock("_read_main_framebuffer"):       # a multisampled buffer is read through a blit
        ours, ours_depth = r.ids(view)
        with patches.stock("_configure_main_framebuffer"):
            msaa, msaa_depth = r.ids(view)
    assert set(np.unique(ours)) == {0, 255, 255 << 8}
    assert not set(np.unique(msaa)) <= {0, 255, 255 << 8}          # stock blends: the patch matters
    pad = np.pad(ours, 1, constant_values=1 << 31)               # the border is no interior
    same = np.ones(ours.shape, bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            same &= pad[dy:dy + H, dx:dx + W] == ours
    assert same.mean() > 0.8
    assert np.array_equal(ours[same], msaa[same])
    assert np.array_equal((ours_depth > 0)[same], (msaa_depth > 0)[same])


class _GLRecorder:
    """Stands in for the GL functions: records each call, hands out buffer names."""

    def __init__(self):
        self.calls, self._next = [], 1

    def __call__(self, name):
        def call(*args):
            self.calls.append((name, args))
            if name in ("glGenRenderbuffers", "glGenFramebuffers"):
                ids = tuple(range(self._next, self._next + args[0]))
                self._next += args[0]
                return ids if args[0] > 1 else ids[0]
        return call


def _record_framebuffer_setup(monkeypatch, patched: bool):
    """GL calls and resulting buffer state of the main framebuffer's setup on a stand-in renderer
    at 40x30, again at 40x30 (nothing to do), then at 50x30 (deleted and rebuilt)."""
    import OpenGL.GL
    pyrender = import_pyrender()
    rec = _GLRecorder()
    for name in ("glGenRenderbuffers", "glBindRenderbuffer", "glRenderbufferStorage", "glGenFramebuffers",
                 "glBindFramebuffer", "glFramebufferRenderbuffer", "glRenderbufferStorageMultisample",
                 "glDeleteFramebuffers", "glDeleteRenderbuffers"):
        monkeypatch.setattr(pyrender.renderer, name, rec(name))      # stock pyrender's names
        monkeypatch.setattr(OpenGL.GL, name, rec(name))              # the patches' names
    fake = types.SimpleNamespace(viewport_width=40, viewport_height=30, _main_fb=None, _main_cb=None, _main_db=None,
                                 _main_fb_ms=None, _main_cb_ms=None, _main_db_ms=None, _main_fb_dims=(None, None))
    fake._delete_main_framebuffer = lambda: pyrender.renderer.Renderer._delete_main_framebuffer(fake)
    if patched:
        pyrender_patches.RendererPatches(fake).install(["_configure_main_framebuffer"])
        configure = fake._configure_main_framebuffer
    else:
        configure = lambda: pyrender.renderer.Renderer._configure_main_framebuffer(fake)
    configure()
    configure()
    fake.viewport_width = 50
    configure()
    monkeypatch.undo()
    return rec.calls, {k: v for k, v in vars(fake).items() if k.startswith("_main")}


def test_single_sample_framebuffer_makes_the_stock_gl_calls_with_0_samples(monkeypatch):
    stock_calls, stock_state = _record_framebuffer_setup(monkeypatch, patched=False)
    ours_calls, ours_state = _record_framebuffer_setup(monkeypatch, patched=True)
    samples = [args[1] for name, args in stock_calls if name == "glRenderbufferStorageMultisample"]
    assert samples == [4] * 4                                      # two builds, colour and depth each
    expected = [(name, (args[0], 0, *args[2:]) if name == "glRenderbufferStorageMultisample" else args)
                for name, args in stock_calls]
    assert ours_calls == expected
    assert any(name == "glDeleteFramebuffers" for name, _ in ours_calls)
    assert ours_state == stock_state and ours_state["_main_fb_dims"] == (50, 30)


def test_replacements_keep_the_stock_signatures(patches):
    pyrender = import_pyrender()
    for name, params in PATCHED_METHODS.items():
        stock = inspect.signature(getattr(pyrender.renderer.Renderer, name))
        assert tuple(stock.parameters) == params
        assert tuple(inspect.signature(getattr(patches.renderer, name)).parameters) == params[1:], name


def test_context_update_follows_the_mesh_set_not_its_size(patches):
    """Swapping one mesh for another keeps the counts the old cache key looked at; the new mesh
    must still be uploaded and drawn, as stock pyrender does."""
    pyrender = import_pyrender()
    r, view = _id_renderer()
    before = r.depth(view)
    r.scene.remove_node(r.nodes["sphere"])
    moved = _id_node("sphere2", Shape("sphere", (0.8,)), placement((5.0, -0.5, 1.6), 0.0), 255 << 8)
    r.nodes["sphere2"] = r.scene.add(pyrender.Mesh([r._primitive(p) for p in moved.primitives]), pose=moved.pose)
    del r.nodes["sphere"]
    r.show(["plane", "sphere2"])
    ours = r.depth(view)
    ids, _ = r.ids(view)
    with patches.stock("_update_context"):
        stock = r.depth(view)
        stock_ids, _ = r.ids(view)
    assert not np.array_equal(ours, before)
    assert np.array_equal(ours, stock) and np.array_equal(ids, stock_ids)
    assert (ids == 255 << 8).sum() > 100                           # the new sphere is drawn


def _fake_pyrender(version=PYRENDER_VERSION, **methods):
    real = import_pyrender().renderer.Renderer
    attrs = {n: getattr(real, n) for n in (*PATCHED_METHODS, "_delete_main_framebuffer")}
    attrs.update(methods)
    attrs = {k: v for k, v in attrs.items() if v is not None}
    return types.SimpleNamespace(__version__=version, renderer=types.SimpleNamespace(Renderer=type("R", (), attrs)))


def test_guard_accepts_the_pinned_pyrender_and_names_every_difference():
    check_pyrender(import_pyrender())
    check_pyrender(_fake_pyrender())
    with pytest.raises(RuntimeError, match=r"pyrender 0\.1\.46 is installed, the patches need pyrender==0\.1\.45"):
        check_pyrender(_fake_pyrender("0.1.46"))
    with pytest.raises(RuntimeError, match=r"Renderer\._sorted_mesh_nodes is missing") as e:
        check_pyrender(_fake_pyrender(_sorted_mesh_nodes=None))
    assert "0.1.4" not in str(e.value).split("(install")[0]          # the version is fine: not named
    with pytest.raises(RuntimeError, match=r"Renderer\._read_main_framebuffer takes \(self, scene, flags, extra\), "
                                           r"expected \(self, scene, flags\).*Renderer\._delete_main_framebuffer"):
        check_pyrender(_fake_pyrender(_read_main_framebuffer=lambda self, scene, flags, extra: None,
                                      _delete_main_framebuffer=None))
    with pytest.raises(RuntimeError, match="no attribute.*_main_fb_dims"):
        pyrender_patches.RendererPatches(types.SimpleNamespace(viewport_width=1, viewport_height=1))


def test_imports_have_no_global_effect_and_the_first_renderer_applies_them():
    code = """
import json, os, sys
import numpy as np
import asdflow_gt.render, asdflow_gt.render.gl.backend, asdflow_gt.render.gl.capture, asdflow_gt.render.sequence
import asdflow_gt.render.gl.patches
before = {"env": os.environ.get("PYOPENGL_PLATFORM"), "infty": hasattr(np, "infty"),
          "modules": sorted(m for m in ("OpenGL", "pyrender") if m in sys.modules)}
from asdflow_gt.render.gl.backend import gl_info, offscreen_renderer
offscreen_renderer()
after = {"env": os.environ.get("PYOPENGL_PLATFORM"), "infty": hasattr(np, "infty"),
         "modules": sorted(m for m in ("OpenGL", "pyrender") if m in sys.modules), "platform": gl_info()["platform"]}
print(json.dumps({"before": before, "after": after}))
"""
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=env)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["before"] == {"env": None, "infty": False, "modules": []}
    assert out["after"] == {"env": "egl", "infty": True, "modules": ["OpenGL", "pyrender"], "platform": "egl"}


def test_object_passes_give_exactly_the_full_scene_depth_where_visible():
    """Every pass uses the id pass's shader program, so at a visible pixel the object-alone depth
    is bit-identical to the full-scene depth (pyrender's depth-only program once differed on a
    face seen edge-on, which the capture check rightly rejected)."""
    compared = 0
    for seed, density in ((3466196061, 0.3), (5, 1.0)):
        scene = town_scene(seed, n_frames=2, width=160, height=90, density=density)
        cap = render_capture(scene, options=RenderOptions(rgb=False)).capture       # depth passes only
        for (frame, cam), cf in cap.frames_by_camera.items():
            for oid, od in cf.objects.items():
                x0, y0, x1, y1 = od.window
                vis = (cf.instance[y0:y1, x0:x1] == oid)
                assert (od.depth[vis] > 0).all(), (frame, cam, oid)
                assert np.array_equal(cf.depth[y0:y1, x0:x1][vis], od.depth[vis]), (frame, cam, oid)
                compared += int(vis.sum())
            bg = cf.instance == 0
            assert np.array_equal(cf.depth[bg], cf.background[bg]), (frame, cam)
    assert compared > 1000
