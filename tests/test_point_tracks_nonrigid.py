"""Point tracks on the town's non-rigid participants and through a real occlusion: walkers' limbs
and wheels against their closed-form joint motion (exact, from the capture's ``part`` channel and
``parts`` poses, written and read back), the frame-by-frame method against the same tracks, and a
car passing behind a parked truck against an independent depth test."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from asdflow_gt.capture import DirectoryCapture, write_capture
from asdflow_gt.errors import InputError
from asdflow_gt.geometry import invert_pose, project, transform_points, unproject
from asdflow_gt.points import METHODS, RASTER_OFFSET, point_tracks
from asdflow_gt.render.gl.capture import render_capture, scene_nodes
from asdflow_gt.render.scene import CameraSpec, Material, Rig, Scene, SceneObject, Shape, StaticItem, Trajectory, Waypoint
from asdflow_gt.render.town import crossing_scene

pytestmark = pytest.mark.slow          # renders towns (docs/testing.md)
PIECE, STEPPED = METHODS.index("piece"), METHODS.index("stepped")


@pytest.fixture(scope="module")
def crossing(tmp_path_factory):
    scene = crossing_scene(width=200, height=112, n_frames=5)
    rendered = render_capture(scene)
    root = write_capture(rendered.capture, tmp_path_factory.mktemp("crossing") / "capture")
    return scene, rendered, DirectoryCapture(root)


def closed_form(scene, rendered, tr):
    """(N, T, 3) camera points of every track from the scene itself: the query pixel's piece from
    the renderer's id pass, each piece turned by its joint after the distance travelled."""
    nodes = scene_nodes(scene)
    cams = {c.name: c for c in scene.rig.cameras}
    obs = {o.instance_id: o for o in scene.objects}
    t_q = tr.query_points[:, 0].astype(int)
    v = (tr.query_points[:, 1] - RASTER_OFFSET).astype(int)
    u = (tr.query_points[:, 2] - RASTER_OFFSET).astype(int)
    assert (t_q == 0).all()
    K = cams[tr.camera].intrinsics.K
    cf = rendered.capture.camera_frame(tr.frames[0], tr.camera)
    piece = nodes.part_lut[rendered.surfaces[(tr.frames[0], tr.camera)][v, u]].astype(int)
    x_world = transform_points(scene.world_from_camera(tr.camera, 0), unproject(u * 1.0, v * 1.0, cf.depth[v, u], K))
    out = np.full((tr.n_tracks, tr.n_frames, 3), np.nan)
    for t in range(tr.n_frames):
        cam_from_world = invert_pose(scene.world_from_camera(tr.camera, t))
        for i in range(tr.n_tracks):
            oid = int(tr.instance_id[i])
            if oid == 0:
                out[i, t] = transform_points(cam_from_world, x_world[i:i + 1])[0]
                continue
            traj = obs[oid].trajectory
            p0, p1 = traj.pose(scene.time(0)), traj.pose(scene.time(t))
            move = np.eye(4)
            if piece[i]:
                joint = nodes.joints[oid][piece[i] - 1]
                move = joint.item_from_part(traj.distance(scene.time(t))) @ invert_pose(
                    joint.item_from_part(traj.distance(scene.time(0))))
            out[i, t] = transform_points(cam_from_world @ p1 @ move @ invert_pose(p0), x_world[i:i + 1])[0]
    return out, piece


def test_tracks_on_limbs_and_wheels_follow_their_joints_exactly(crossing):
    scene, rendered, cap = crossing
    tr = point_tracks(cap, "front", n=500, seed=2)
    want, piece = closed_form(scene, rendered, tr)
    assert np.array_equal(tr.method == PIECE, piece > 0) and (piece > 0).sum() >= 20
    assert not tr.approximate.any()
    for name in ("person", "car"):       # limbs and wheels are both tracked
        ids = [o.instance_id for o in scene.objects if o.class_name == name]
        assert ((piece > 0) & np.isin(tr.instance_id, ids)).any(), name
    assert np.abs(tr.points_3d - want).max() < 1e-5
    K = scene.rig.cameras[0].intrinsics.K
    u, v, z = project(want.reshape(-1, 3), K)
    front = z > 0
    uv = np.stack([u, v], axis=1)[front] + RASTER_OFFSET
    assert np.abs(tr.target_points.reshape(-1, 2)[front] - uv).max() < 1e-3


def test_a_track_on_a_piece_its_pose_does_not_list_is_refused(crossing):
    """An in-memory capture whose ``part`` channel names a piece that its pose (at the query
    frame, or at a later one) does not list: an InputError naming that frame."""
    _, rendered, _ = crossing
    cap_mem = rendered.capture
    frames = cap_mem.info.frames
    for at in (frames[0], frames[-1]):
        fp = cap_mem.frame_poses[at]
        bare = dataclasses.replace(fp, objects={i: dataclasses.replace(o, parts=()) for i, o in fp.objects.items()})
        broken = dataclasses.replace(cap_mem, frame_poses={**cap_mem.frame_poses, at: bare})
        with pytest.raises(InputError, match=r"piece.*the 0 its pose lists|its pose lists 0 piece") as exc:
            point_tracks(broken, "front", n=100, seed=2)
        assert f"frames/{at}/" in exc.value.path


def test_the_frame_by_frame_method_is_flagged_and_its_error_on_walkers_is_small(crossing):
    """The same capture without the ``part`` channel: the non-rigid tracks are followed through
    ``next.*``: the rigid ones are unchanged, and on the person's and the rider's limbs the
    median track's worst error stays below a fifth of a pixel at this small size
    (docs/point-tracks.md has the figures, wheels included)."""
    scene, rendered, cap = crossing
    exact = point_tracks(cap, "front", n=500, seed=2)
    cap_mem = rendered.capture
    no_parts = dataclasses.replace(cap_mem, frames_by_camera={
        k: dataclasses.replace(cf, objects={i: dataclasses.replace(od, part=None) for i, od in cf.objects.items()})
        for k, cf in cap_mem.frames_by_camera.items()})
    stepped = point_tracks(no_parts, "front", n=500, seed=2)
    assert np.array_equal(stepped.query_points, exact.query_points)
    moving = np.isin(exact.instance_id, [1, 2, 3, 4])
    assert np.array_equal(stepped.method == STEPPED, moving) and np.array_equal(stepped.approximate, moving)
    err = np.linalg.norm(stepped.target_points - exact.target_points, axis=-1)
    assert np.nanmax(err[~moving]) == 0
    walkers = np.isin(exact.instance_id, [1, 2]) & (exact.method == PIECE)
    worst = np.nanmax(err[walkers], axis=1)
    assert walkers.sum() >= 5 and np.median(worst) < 0.2, np.sort(worst)


def truck_scene(n_frames: int = 8) -> Scene:
    """A truck parked 9 m ahead across the view, a car driving left to right 16 m ahead, behind
    it, passing from the left of the truck to its right."""
    t1 = (n_frames - 1) / 10.0
    rig = Rig(Trajectory((Waypoint(0.0, (0.0, 0.0, 0.0)), Waypoint(t1, (0.0, 0.0, 0.0)))),
              (CameraSpec("front", (0.0, 0.0, 1.4), 0.0, 0.0, 70.0, 96, 48),))
    road = StaticItem("road", Shape("plane", (80.0, 40.0)), Material("asphalt", (0.5, 0.5, 0.5)), (20.0, 0.0, 0.0))
    truck = SceneObject(1, "truck", Shape("truck", (7.0, 2.5, 3.2)), Trajectory.constant((9.0, 0.0, 0.0), 90.0, 0.0, 0.0, t1),
                        Material("paint", (0.8, 0.8, 0.2), 1), "rigid")
    car = SceneObject(2, "car", Shape("car", (4.4, 1.8, 1.5)), Trajectory.constant((16.0, 9.0, 0.0), -90.0, 25.0, 0.0, t1),
                      Material("paint", (0.1, 0.2, 0.6), 2), "rigid")
    return Scene(name="truck_0000", rig=rig, background=(road,), objects=(truck, car), frame_rate_hz=10.0,
                 n_frames=n_frames)


def test_a_car_behind_a_truck_is_occluded_exactly_where_the_truck_is_in_front():
    scene = truck_scene()
    cap = render_capture(scene).capture
    tr = point_tracks(cap, "front", n=300, seed=0)
    on_car = tr.instance_id == 2
    assert on_car.sum() >= 8
    # independent: the truck's own amodal depth at the nearest pixel centre is nearer than the point
    K = scene.rig.cameras[0].intrinsics.K
    hidden_by_truck = np.zeros(tr.occluded.shape, bool)
    for t, frame in enumerate(tr.frames):
        od = cap.camera_frame(frame, "front").objects.get(1)
        u, v, z = project(tr.points_3d[:, t].astype(np.float64), K)
        ui, vi = np.round(u).astype(int) - od.x0, np.round(v).astype(int) - od.y0
        inside = (ui >= 0) & (ui < od.depth.shape[1]) & (vi >= 0) & (vi < od.depth.shape[0])
        d = np.where(inside, od.depth[np.clip(vi, 0, od.depth.shape[0] - 1), np.clip(ui, 0, od.depth.shape[1] - 1)], 0)
        hidden_by_truck[:, t] = inside & (d > 0) & (d < z - 0.5)
    car_rows = np.flatnonzero(on_car)
    assert hidden_by_truck[car_rows].any(axis=1).sum() >= 4            # several car points go behind the truck
    assert (~hidden_by_truck[car_rows]).any(axis=1).all()
    in_view = ~tr.out_of_frame[car_rows]
    # occluded by the truck exactly there (a pixel's rounding aside at the truck's outline)
    by_truck = tr.occluded[car_rows] & (tr.occluder[car_rows] == 1)
    disagree = (by_truck != hidden_by_truck[car_rows]) & in_view
    assert disagree.sum() <= 0.03 * in_view.sum(), (disagree.sum(), in_view.sum())
    # positions through the occlusion: the car's pose carries the query point
    p0 = cap.poses(tr.frames[0]).objects[2].world_from_object
    x0 = transform_points(invert_pose(p0) @ cap.poses(tr.frames[0]).world_from_camera["front"],
                          tr.points_3d[car_rows, 0].astype(np.float64))
    for t, frame in enumerate(tr.frames):
        pose = cap.poses(frame)
        want = transform_points(invert_pose(pose.world_from_camera["front"]) @ pose.objects[2].world_from_object, x0)
        assert np.abs(tr.points_3d[car_rows, t] - want).max() < 1e-4
