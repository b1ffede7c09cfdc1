"""Visible pixels of an object outside its amodal mask (the capture format tolerates up to
max(3, 0.2%) per object): the standard layer gives them the object's rigid motion applied to the
full-scene depth there; its amodal level leaves them out (mask, visible and flow 0)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from asdflow_gt.errors import InputError
from asdflow_gt.flow import compute_sample

from stick_scenes import capture_from_depths, stick_depth
from flow_helpers import assert_equals_dense_reference

F = 80.0


def moved_capture(stray, stray_depth=10.0):
    """One stick (id 5, depth 8..12 m) moving +0.5 m along camera x, with ``stray`` pixels
    (y, x) outside its mask shown as id 5 at ``stray_depth`` in the full-scene depth."""
    depth = stick_depth((40, 60), (5, 20), (55, 20), 3.0, 8.0, 12.0)
    T = np.eye(4)
    T[0, 3] = 0.5
    cap = capture_from_depths({5: depth}, moved={5: T})
    cf = cap.frames_by_camera[("000000", "cam")]
    full, inst = cf.depth.copy(), cf.instance.copy()
    for y, x in stray:
        assert depth[y, x] == 0
        full[y, x], inst[y, x] = stray_depth, 5
    cap.frames_by_camera[("000000", "cam")] = dataclasses.replace(cf, depth=full, instance=inst)
    return cap, depth


def test_stray_visible_pixels_move_with_their_object():
    stray = [(2, 10), (35, 50), (30, 5)]
    cap, depth = moved_capture(stray)
    s = compute_sample(cap, "000000", "000001", "cam")
    u, v = s.channels["full.u"], s.channels["full.v"]
    for y, x in stray:
        # pure translation (tx = 0.5 m, camera at the origin): du = f tx / z, dv = 0
        assert u[y, x] == pytest.approx(F * 0.5 / 10.0, abs=1e-4)
        assert v[y, x] == pytest.approx(0.0, abs=1e-5)
        assert s.channels["full.valid"][y, x] == 1 and s.channels["full.instance"][y, x] == 5
        for f in ("mask", "visible", "valid", "instance", "class"):
            assert s.channels[f"M1.{f}"][y, x] == 0
        assert s.channels["M1.u"][y, x] == 0 and s.channels["M1.v"][y, x] == 0
    inside = depth > 0
    assert np.allclose(u[inside], F * 0.5 / depth[inside], atol=1e-4)
    obj = next(o for o in s.meta["objects"] if o["instance_id"] == 5)
    assert obj["amodal_pixels"] == int(inside.sum()) and obj["visible_pixels"] == int(inside.sum())


def test_more_stray_pixels_than_tolerated_is_an_error():
    cap, _ = moved_capture([(2, x) for x in range(10, 14)])     # 4 > max(3, 0.2% of ~300)
    with pytest.raises(InputError, match="4 of its .* visible pixels lie outside its amodal mask"):
        compute_sample(cap, "000000", "000001", "cam")


def test_stray_pixels_equal_the_dense_reference():
    cap, _ = moved_capture([(2, 10), (35, 50)])
    assert_equals_dense_reference(cap, "000000", "000001", "cam")


def test_reused_buffers_clear_the_stray_bookkeeping():
    """A sample with stray pixels, then one without: the second equals a fresh computation."""
    from asdflow_gt.flow import SampleBuffers
    buffers = SampleBuffers()
    with_stray, _ = moved_capture([(2, 10), (35, 50)])
    without, _ = moved_capture([])
    compute_sample(with_stray, "000000", "000001", "cam", buffers=buffers)
    reused = compute_sample(without, "000000", "000001", "cam", buffers=buffers)
    fresh = compute_sample(without, "000000", "000001", "cam")
    for k in fresh.channels:
        assert np.array_equal(reused.channels[k], fresh.channels[k]), k
