"""The renderer's speed patches of pyrender (context update once per scene, sorting only visible
nodes) draw exactly the same pixels as stock pyrender."""
from __future__ import annotations

import numpy as np

from asdflow_gt.render import backend
from asdflow_gt.render.capture import render_capture
from asdflow_gt.render.town import town_scene


def test_patched_passes_equal_stock_pyrender():
    scene = town_scene(3, n_frames=2, width=96, height=54).with_overrides(cameras=["front", "left"])
    fast = render_capture(scene).capture
    inner = backend.offscreen_renderer()._renderer
    patched = {k: inner.__dict__.pop(k) for k in ("_update_context", "_sorted_mesh_nodes")}
    try:
        stock = render_capture(scene).capture
    finally:
        inner.__dict__.update(patched)
    objects = 0
    for key, a in fast.frames_by_camera.items():
        b = stock.frames_by_camera[key]
        for f in ("depth", "instance", "background", "semantic", "rgb"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), (key, f)
        assert a.objects.keys() == b.objects.keys()
        for oid in a.objects:
            assert (a.objects[oid].x0, a.objects[oid].y0) == (b.objects[oid].x0, b.objects[oid].y0)
            assert np.array_equal(a.objects[oid].depth, b.objects[oid].depth)
            objects += 1
    assert objects > 10


def test_object_passes_give_exactly_the_full_scene_depth_where_visible():
    """Every pass uses the id pass's shader program, so at a visible pixel the object-alone depth
    is bit-identical to the full-scene depth (pyrender's depth-only program once differed on a
    face seen edge-on, which the capture check rightly rejected)."""
    compared = 0
    for seed, density in ((3466196061, 0.3), (5, 1.0)):
        scene = town_scene(seed, n_frames=2, width=160, height=90, density=density)
        cap = render_capture(scene).capture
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
