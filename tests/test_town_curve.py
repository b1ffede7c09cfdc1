"""The town's curved streets: the bend's geometry, bent slabs that meet without gaps, the ego's
roll in a curve, the curve's own random draws, and a curved town that passes the renderer's check."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from asdflow_gt.render.scene.bend import Bend, BentPath
from asdflow_gt.render.town.drive import Path, ROLL_DEG_PER_MPS2, SpeedProfile, Drive, body_angles
from asdflow_gt.render.shapes import bent_parts, shape_parts
from asdflow_gt.render.scene import Material, Shape, StaticItem, scene_from_dict, scene_hash, scene_to_dict
from asdflow_gt.render.town import town_scene

pytestmark = pytest.mark.slow          # renders towns or runs the docs: the slow part (docs/testing.md)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_bend_is_an_arc_tangent_to_the_straight_street(side):
    b = Bend(20.0, 100.0, side)
    X, Y, h = b.warp(np.array([20.0, 35.0]), np.array([2.0, -3.0]))
    assert X.tolist() == [20.0, 35.0] and Y.tolist() == [2.0, -3.0] and h.tolist() == [0.0, 0.0]   # after x_end
    x = np.linspace(-60.0, 19.999, 50)
    for y in (0.0, 4.0, -7.5):
        X, Y, h = b.warp(x, np.full_like(x, y))
        # every line of the street frame at y is an arc of radius R - side * y about (x_end, side * R)
        np.testing.assert_allclose(np.hypot(X - 20.0, Y - side * 100.0), 100.0 - side * y, rtol=1e-12)
        # its heading turns by arc length / radius (radians), to the left for side +1
        np.testing.assert_allclose(h, -side * (20.0 - x) / 100.0, atol=1e-12)
        step = np.hypot(np.diff(X), np.diff(Y))
        np.testing.assert_allclose(step, np.diff(x) * (100.0 - side * y) / 100.0, rtol=1e-4)   # chords of arcs
    # continuous with its heading at x_end
    X, Y, h = b.warp(np.array([20.0 - 1e-6]), np.array([3.0]))
    assert abs(X[0] - (20.0 - 1e-6)) < 1e-7 and abs(Y[0] - 3.0) < 1e-9 and abs(h[0]) < 1e-7
    (px, py, pz), yaw = b.place((0.0, 0.0, 1.5), 10.0)
    assert pz == 1.5 and yaw == pytest.approx(10.0 - side * np.degrees(0.2))
    for bad in ((0.0, 0.0, 1.0), (0.0, -5.0, 1.0), (0.0, 50.0, 0.5), (np.nan, 50.0, 1.0)):
        with pytest.raises(ValueError, match="bend"):
            Bend(*bad)


def test_bent_slabs_meet_vertex_for_vertex_and_keep_a_flat_top():
    bend = Bend(30.0, 80.0, 1.0)
    road = Material("road", (1, 1, 1), 0, (6.0, 18.0), (0.0, 0.5))
    pieces = [StaticItem("road", Shape("slab", (23.3, 18.0, 0.3)), road, (-11.65, 0.0, 0.0), bend=bend.to_tuple()),
              StaticItem("road", Shape("slab", (37.1, 18.0, 0.3)), road, (18.55, 0.0, 0.0), bend=bend.to_tuple()),
              StaticItem("sidewalk", Shape("slab", (60.4, 4.0, 0.3)), Material("sidewalk"), (6.9, 11.0, 0.15),
                         bend=bend.to_tuple())]
    verts = [bent_parts(p.shape, p.material, p.world_from_item, bend)[0].vertices.astype(np.float64) for p in pieces]
    a, b, walk = verts
    # the two road pieces share their seam: the same bent points on both sides of it
    seam = bend.points(np.array([[0.0, y, z] for y in (-9.0, 9.0) for z in (0.0, -0.3)]))
    for p in seam:
        assert np.min(np.linalg.norm(a - p, axis=1)) < 1e-5 and np.min(np.linalg.norm(b - p, axis=1)) < 1e-5
    # road and sidewalk have stations at the same street x (every metre): the sidewalk's kerb
    # (y = 9, its bottom at -0.15) lies on the road's edge polyline at each of the road's stations
    top_edge = b[(np.abs(b[:, 2]) < 1e-6) & (np.abs(np.hypot(b[:, 0] - 30.0, b[:, 1] - 80.0) - 71.0) < 1e-4)]
    kerb = walk[np.abs(np.hypot(walk[:, 0] - 30.0, walk[:, 1] - 80.0) - 71.0) < 1e-4]
    assert len(top_edge) > 30
    for p in top_edge[top_edge[:, 0] < 25.0]:
        assert np.min(np.linalg.norm(kerb[:, :2] - p[:2], axis=1)) < 1e-4
    # the top stays the plane z = 0 (one plane for the consistency check), the texture the straight one's
    part = bent_parts(pieces[1].shape, road, pieces[1].world_from_item, bend)[0]
    tops = np.abs(part.normals[:, 2] - 1.0) < 1e-6
    assert np.all(np.abs(part.vertices[tops, 2]) < 1e-6)
    straight = shape_parts(pieces[1].shape, road)[0]
    assert np.allclose([part.uv.min(axis=0), part.uv.max(axis=0)], [straight.uv.min(axis=0), straight.uv.max(axis=0)])
    with pytest.raises(ValueError, match="bend"):
        StaticItem("building", Shape("building", (10, 8, 12)), bend=(0.0, 50.0, 1.0))


def test_the_ego_rolls_out_of_the_curve():
    """v^2 / R of the street's curve enters the body's roll like a turn's: 0.5 deg per m/s^2."""
    v = 12.0
    drive = Drive("cruise", Path((-100.0, -5.0), 0.0, 1e4), SpeedProfile(v, ((20.0, 0.0),)), None)
    bend = Bend(0.0, 120.0, 1.0)
    bent = dataclasses.replace(drive, path=BentPath(drive.path, bend))
    t = np.array([4.0, 5.0])                  # 52 .. 40 m before the end of the curve, 13 lags (0.3 s) in
    rng = lambda: np.random.default_rng(3)    # the same vibration on both
    _, roll_straight = body_angles(drive, t, rng())
    _, roll_curve = body_angles(bent, t, rng())
    expected = ROLL_DEG_PER_MPS2 * v ** 2 / (120.0 + 5.0)       # the lane at y = -5 has radius 125
    np.testing.assert_allclose(roll_curve - roll_straight, expected, rtol=1e-3)
    x, y, yaw, kappa = bent.path.pose(np.array([50.0, 150.0]))
    assert kappa[0] == pytest.approx(1 / 125.0) and kappa[1] == 0.0 and yaw[1] == 0.0


def test_a_curved_town_bends_its_main_street_only_and_draws_as_a_straight_one():
    curved, straight = town_scene(24, n_frames=4, curve=True), town_scene(24, n_frames=4, curve=False)
    assert straight == town_scene(24, n_frames=4, curve=False) and scene_hash(curved) != scene_hash(straight)
    bends = {it.bend for it in curved.background if it.bend}
    assert len(bends) == 1 and not any(it.bend for it in straight.background)
    x_end, radius, side = bends.pop()
    # the same draws: the same items and objects, ids, classes, shapes and materials
    assert [(i.class_name, i.shape, i.material) for i in curved.background] == \
           [(i.class_name, i.shape, i.material) for i in straight.background]
    assert [(o.instance_id, o.class_name, o.shape, o.material, o.motion) for o in curved.objects] == \
           [(o.instance_id, o.class_name, o.shape, o.material, o.motion) for o in straight.objects]
    # the cross street (items turned by 90 or 270 degrees) and everything from x_end on stay where they
    # were; balconies stand on their building's wall and move with it
    for c, s in zip(curved.background, straight.background):
        if s.yaw_deg in (90.0, 270.0) or s.xyz[0] >= x_end + 1.0 and c.bend is None and s.shape.kind != "balconies":
            assert c.xyz == s.xyz and c.yaw_deg == s.yaw_deg
    moved = [c for c, s in zip(curved.background, straight.background) if c.bend is None and c.xyz != s.xyz]
    assert moved and all(s.xyz[0] < x_end or s.shape.kind == "balconies"
                         for c, s in zip(curved.background, straight.background) if c in moved)
    # nobody comes within 2.5 m of the ego, on the curve too
    ego = np.array([w.xyz[:2] for w in curved.rig.trajectory.waypoints])
    for o in curved.objects:
        pos = np.array([o.trajectory.pose(curved.time(i))[:2, 3] for i in range(curved.n_frames)])
        assert np.min(np.linalg.norm(pos - ego, axis=1)) > 2.5, o
    # the file keeps the bend
    assert scene_from_dict(json.loads(json.dumps(scene_to_dict(curved)))) == curved
    drawn = [town_scene(s, n_frames=2).background for s in range(12)]
    assert 2 < sum(any(it.bend for it in bg) for bg in drawn) < 10           # about half the towns curve


def test_a_curved_town_passes_the_consistency_check(tmp_path):
    from asdflow_gt.render.sequence import render_sequence
    scene = town_scene(24, n_frames=3, width=160, height=96, curve=True).with_overrides(cameras=["front", "left"])
    report = render_sequence(scene, tmp_path / "out", pictures=False)
    c = report["consistency"]["sequence"]
    assert c["depth_ok"] and c["photometric_ok"] and c["fraction_within_1e-3"] >= 0.999
    assert c["per_class"]["background"]["compared_fraction_of_noc"] > 0.7


def test_a_bad_bend_in_a_scene_file_is_one_line_and_exit_2(tmp_path, capsys):
    from asdflow_gt.cli import main
    scene = scene_to_dict(town_scene(24, n_frames=2, width=64, height=40, curve=True))
    bent = next(i for i, it in enumerate(scene["background"]) if "bend" in it)
    for bad, needle in (([30.0, -5.0, 1.0], "positive radius"), ([30.0, 50.0, 2.0], "side must be"),
                        ([30.0, 50.0], "3 finite numbers")):
        scene["background"][bent]["bend"] = bad
        path = tmp_path / "scene.json"
        path.write_text(json.dumps(scene))
        assert main(["render-sequence", "--scene", str(path), "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(path) in err[0] and f"background[{bent}]" in err[0] and needle in err[0]
        assert not (tmp_path / "out").exists()
