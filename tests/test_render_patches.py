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
