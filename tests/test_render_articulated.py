"""Articulated participants of the renderer: walking legs and arms, pedalling shins, spinning
wheels, written as per-pixel motion (next.* / prev.*) that the flow stage and the consistency
check use."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from asdflow_gt.errors import InputError
from asdflow_gt.flow import compute_sample
from asdflow_gt.pipeline import compute_samples, sample_pairs
from asdflow_gt.render.gl.capture import render_capture, scene_nodes
from asdflow_gt.render.consistency import MIN_FRACTION_WITHIN, sequence_consistency
from asdflow_gt.render.shapes import Joint, articulated_parts
from asdflow_gt.render.scene import Material, Shape
from asdflow_gt.render.scene.files import load_scene, save_scene, scene_from_dict, scene_to_dict
from asdflow_gt.render.town import crossing_scene, town_scene
from flow_helpers import assert_equals_dense_reference

pytestmark = pytest.mark.slow          # renders towns or runs the docs: the slow part (docs/testing.md)


@pytest.fixture(scope="module")
def crossing():
    scene = crossing_scene(width=240, height=135, n_frames=3)
    rendered = render_capture(scene)
    cap = rendered.capture
    samples = [dataclasses.replace(s, channels={k: v.copy() for k, v in s.channels.items()})
               for s in compute_samples(cap, sample_pairs(cap, direction="both"))]
    return scene, rendered, samples


def rigid_copy(cap):
    """The same capture without its per-pixel motion (every object rigid)."""
    out = dataclasses.replace(cap, frames_by_camera={
        k: dataclasses.replace(cf, objects={i: dataclasses.replace(od, next_points=None, prev_points=None)
                                            for i, od in cf.objects.items()})
        for k, cf in cap.frames_by_camera.items()})
    return out


def test_articulated_objects_carry_motion_and_rigid_ones_do_not(crossing):
    scene, rendered, _ = crossing
    cf = rendered.capture.camera_frame("000001", "front")
    assert set(cf.objects) == {1, 2, 3, 4}
    for od in cf.objects.values():
        assert od.next_points is not None and od.prev_points is not None
    first, last = (rendered.capture.camera_frame(f, "front") for f in ("000000", "000002"))
    assert all(od.prev_points is None and od.next_points is not None for od in first.objects.values())
    assert all(od.next_points is None and od.prev_points is not None for od in last.objects.values())
    rigid_scene = dataclasses.replace(scene, objects=tuple(dataclasses.replace(o, motion="rigid") for o in scene.objects))
    assert all(od.rigid for od in render_capture(rigid_scene).capture.camera_frame("000001", "front").objects.values())


@pytest.mark.parametrize("f0,f1,direction", [("000000", "000001", "forward"), ("000002", "000001", "backward")])
def test_rendered_articulated_samples_equal_the_dense_reference(crossing, f0, f1, direction):
    _, rendered, _ = crossing
    cap = rendered.capture
    fast = assert_equals_dense_reference(cap, f0, f1, "front", direction=direction)
    assert len(fast.levels) >= 4


@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_frames_are_consistent_on_every_class(crossing, direction):
    _, rendered, samples = crossing
    c = sequence_consistency(rendered, samples, direction=direction)["sequence"]
    assert c["depth_ok"] and c["fraction_within_1e-3"] >= MIN_FRACTION_WITHIN
    for name in ("person", "rider", "bicycle", "car", "background"):
        row = c["per_class"][name]
        assert row["compared_pixels"] >= 15 and row["fraction_within_1e-3"] >= MIN_FRACTION_WITHIN, (name, row)


def test_moving_pieces_land_on_their_own_faces_only_with_their_own_motion(crossing):
    """A leg's or arm's pixel moved by the sample's flow lands on the same face (plane id) at
    t+1; moved rigidly with its object (the capture without per-pixel motion), it mostly does not.
    (The depth check compares only such landings, so this is what it sees of a wrong motion.)"""
    scene, rendered, _ = crossing
    part = scene_nodes(scene).part_lut
    s0, s1 = rendered.surfaces[("000001", "front")], rendered.surfaces[("000002", "front")]
    inst = rendered.capture.camera_frame("000001", "front").instance
    rows, cols = np.nonzero((part[s0] > 0) & (inst == 1))       # the person's legs and arms (a spinning
    # wheel's side stays in its plane: landing on it says nothing)

    def own_face(sample):
        noc = sample.channels["full.noc"][rows, cols] > 0
        x = np.rint(cols + sample.channels["full.u"][rows, cols]).astype(int)
        y = np.rint(rows + sample.channels["full.v"][rows, cols]).astype(int)
        H, W = s1.shape
        inside = noc & (x >= 0) & (x < W) & (y >= 0) & (y < H)
        return float(np.mean(s1[y[inside], x[inside]] == s0[rows[inside], cols[inside]]))
    right = own_face(compute_sample(rendered.capture, "000001", "000002", "front"))
    wrong = own_face(compute_sample(rigid_copy(rendered.capture), "000001", "000002", "front"))
    assert rows.size > 50 and right > 0.8 and wrong < right - 0.2, (right, wrong)


def test_per_class_consistency_shows_rigid_flow_on_limbs(crossing):
    """The per-class figures: flow that moves the person rigidly lands fewer of its noc pixels on
    their own face (they are not compared), so the person's compared fraction drops."""
    _, rendered, _ = crossing
    pairs = (("000000", "000001"), ("000001", "000002"))

    def person(cap):
        samples = [compute_sample(cap, f0, f1, "front") for f0, f1 in pairs]
        return sequence_consistency(rendered, samples)["sequence"]["per_class"]["person"]
    right, wrong = person(rendered.capture), person(rigid_copy(rendered.capture))
    assert right["noc_pixels"] > 500 and right["compared_fraction_of_noc"] > wrong["compared_fraction_of_noc"] + 0.15


def _pieces(scene, rendered, frame, oid):
    """Visible pixels of object ``oid`` at ``frame`` by piece (0 = static, k = k-th moving piece)."""
    cf = rendered.capture.camera_frame(frame, "front")
    part = scene_nodes(scene).part_lut[rendered.surfaces[(frame, "front")]]
    vis = cf.instance == oid
    return {int(k): vis & (part == k) for k in np.unique(part[vis])}


@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_a_walking_persons_legs_move_differently_from_the_torso(crossing, direction):
    scene, rendered, _ = crossing
    f0, f1 = ("000001", "000002") if direction == "forward" else ("000001", "000000")
    s = compute_sample(rendered.capture, f0, f1, "front", direction=direction)
    r = compute_sample(rigid_copy(rendered.capture), f0, f1, "front", direction=direction)
    flow, rigid = s.flow("full"), r.flow("full")
    pieces = _pieces(scene, rendered, f0, 1)
    names = [j.name for j in scene_nodes(scene).joints[1]]
    legs = [k for k in pieces if k and names[k - 1].startswith("leg")]
    assert 0 in pieces and legs
    torso = pieces[0]
    assert torso.sum() > 40
    np.testing.assert_allclose(flow[torso], rigid[torso], atol=1e-3)        # the body moves with the pose
    for k in legs:
        assert pieces[k].sum() > 5
        gap = np.abs(flow[pieces[k]] - rigid[pieces[k]]).max(axis=1)
        assert np.median(gap) > 0.2, (names[k - 1], np.median(gap))        # a leg does not
    wheels = _pieces(scene, rendered, f0, 4)
    spinning = np.concatenate([np.abs(flow[m] - rigid[m]).max(axis=1) for k, m in wheels.items() if k])
    assert spinning.size > 5 and np.median(spinning) > 0.2


def test_articulated_rendering_is_deterministic(crossing):
    scene, rendered, _ = crossing
    again = render_capture(scene).capture
    for key, cf in rendered.capture.frames_by_camera.items():
        for oid, od in cf.objects.items():
            o2 = again.frames_by_camera[key].objects[oid]
            for a, b in ((od.depth, o2.depth), (od.next_points, o2.next_points), (od.prev_points, o2.prev_points)):
                assert (a is None and b is None) or a.tobytes() == b.tobytes()


def test_joints_turn_with_distance():
    static, moving = articulated_parts(Shape("car", (4.4, 1.8, 1.5)), Material())
    wheel = moving[0][0]
    assert [j.name for j, _ in moving] == ["wheel_0", "wheel_1", "wheel_2", "wheel_3"]
    assert {p.role for p in static} == {"body", "glass", "light"}
    np.testing.assert_allclose(wheel.item_from_part(2 * np.pi * wheel.radius), np.eye(4), atol=1e-12)
    top = np.array([wheel.pivot[0], wheel.pivot[1], wheel.pivot[2] + wheel.radius, 1.0])
    assert (wheel.item_from_part(0.1) @ top)[0] > top[0]          # rolling forward: the top moves forward
    leg = Joint("leg", (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), "swing", amplitude=0.4, cycle_m=1.6)
    assert leg.angle(0.4) == pytest.approx(0.4) and leg.angle(1.6) == pytest.approx(0.0, abs=1e-12)
    _, none = articulated_parts(Shape("box", (1.0, 1.0, 1.0)), Material())
    assert none == ()


def test_motion_key_round_trips_and_old_scene_files_read_as_rigid(tmp_path):
    scene = crossing_scene()
    data = scene_to_dict(scene)
    assert all(o["motion"] == "articulated" for o in data["objects"])
    assert scene_from_dict(data) == scene
    save_scene(scene, tmp_path / "s.yaml")
    assert load_scene(tmp_path / "s.yaml") == scene
    rigid = dataclasses.replace(scene, objects=tuple(dataclasses.replace(o, motion="rigid") for o in scene.objects))
    assert all("motion" not in o for o in scene_to_dict(rigid)["objects"])      # files as before
    old = {**data, "objects": [{k: v for k, v in o.items() if k != "motion"} for o in data["objects"]]}
    assert scene_from_dict(old) == rigid
    bad = {**data, "objects": [{**data["objects"][0], "motion": "wobbly"}]}
    (tmp_path / "bad.yaml").write_text(__import__("yaml").safe_dump(bad))
    with pytest.raises(InputError, match=r"key 'objects\[0\].motion': expected 'rigid' or 'articulated', got 'wobbly'"):
        load_scene(tmp_path / "bad.yaml")


def test_town_participants_are_articulated_except_motorcyclists():
    scene = town_scene(0, n_frames=2, width=64, height=36)
    kinds = {(o.class_name, o.motion) for o in scene.objects}
    assert ("person", "articulated") in kinds and ("car", "articulated") in kinds
    assert ("rider", "rigid") in kinds and ("rider", "articulated") in kinds      # motorcyclist, cyclist
    moving = [o for o in scene.objects if o.trajectory.distance(o.trajectory.waypoints[-1].t) > 0]
    assert all(o.motion == "articulated" for o in moving if o.class_name != "rider")
    # what stands still (parked bicycles) may be rigid: an articulated object that never moves is drawn rigid


@pytest.fixture(scope="module")
def town3():
    return render_capture(town_scene(3, n_frames=2, width=160, height=90).with_overrides(cameras=["front"])).capture


@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_town_samples_with_articulated_participants_equal_the_dense_reference(town3, direction):
    cap = town3
    f0, f1 = ("000000", "000001") if direction == "forward" else ("000001", "000000")
    fast = assert_equals_dense_reference(cap, f0, f1, "front", direction=direction)
    assert len(fast.levels) >= 4 and sum(o.get("motion") == "per-pixel" for o in fast.meta["objects"]) >= 5
