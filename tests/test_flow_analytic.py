"""Flow against closed forms: exact expected values on ray-cast scenes."""
from __future__ import annotations

import numpy as np
import pytest

from asdflow_gt.analytic import (AnalyticCapture, AnalyticObject, AnalyticScene, Box, Plane, Sphere,
                                 camera_pose, closed_form_flow, default_scene, pose, rot_x, rot_z)
from asdflow_gt.capture import Intrinsics
from asdflow_gt.flow import compute_sample, rigid_flow
from asdflow_gt.geometry import pixel_grid, unproject, project, transform_points

W, H, F = 64, 48, 50.0
K = np.array([[F, 0, (W - 1) / 2], [0, F, (H - 1) / 2], [0, 0, 1.0]])


def scene(cam_poses, background=(), objects=(), n=2):
    return AnalyticScene(cameras={"cam": Intrinsics(W, H, K)}, camera_poses={"cam": tuple(cam_poses)},
                         background=tuple(background), objects=tuple(objects), n_frames=n)


def sample_of(sc, f0=0, f1=1, **kw):
    cap = AnalyticCapture(sc)
    return compute_sample(cap, cap.info.frames[f0], cap.info.frames[f1], "cam", **kw)


def test_identity_motion_gives_zero_flow_on_every_layer():
    sc = default_scene(64, 48, 2)
    sc = AnalyticScene(cameras=sc.cameras, camera_poses={k: (v[0], v[0]) for k, v in sc.camera_poses.items()},
                       background=sc.background,
                       objects=tuple(AnalyticObject(o.instance_id, o.class_id, o.shape, (o.poses[0], o.poses[0]))
                                     for o in sc.objects), n_frames=2)
    cap = AnalyticCapture(sc)
    s = compute_sample(cap, "000000", "000001", "front")
    assert len(s.levels) >= 3
    for layer in ["full"] + [f"M{n}" for n in s.levels]:
        valid = s.channels[f"{layer}.valid"] > 0
        assert valid.any(), layer
        assert np.abs(s.flow(layer)[valid]).max() < 1e-9, layer
    assert (s.channels["full.noc"] == s.channels["full.valid"]).all()


def test_fronto_parallel_plane_translating_gives_f_tx_over_z():
    tx, z = 0.4, 10.0
    # a thin slab facing the camera (world x forward, y left, z up); camera x = world -y
    slab = lambda t: pose(None, (z + 0.05, -t, 1.5))
    obj = AnalyticObject(1, 3, Box((0.05, 40.0, 40.0)), (slab(0.0), slab(tx)))
    s = sample_of(scene([camera_pose((0, 0, 1.5))] * 2, objects=[obj]))
    m = s.channels["M1.valid"] > 0
    assert m.all()
    np.testing.assert_allclose(s.channels["M1.u"][m], F * tx / z, atol=1e-4)
    np.testing.assert_allclose(s.channels["M1.v"][m], 0.0, atol=1e-4)
    np.testing.assert_allclose(s.channels["full.u"], F * tx / z, atol=1e-4)


def test_camera_translation_over_static_plane_gives_minus_f_tx_over_z():
    tx, z = 0.25, 8.0
    cams = [camera_pose((0, 0, 0)), camera_pose((0, -tx, 0))]   # moves to camera +x
    s = sample_of(scene(cams, background=[Plane((1, 0, 0), z)]))
    np.testing.assert_allclose(s.channels["M0.u"], -F * tx / z, atol=1e-4)
    np.testing.assert_allclose(s.channels["full.u"], -F * tx / z, atol=1e-4)
    np.testing.assert_allclose(s.channels["M0.v"], 0.0, atol=1e-4)


def test_pure_camera_rotation_is_a_homography_independent_of_depth():
    yaw = 0.03
    cams = [camera_pose((0, 0, 1.5)), camera_pose((0, 0, 1.5), yaw)]
    bg = [Plane((0, 0, 1), 0.0), Plane((1, 0, 0), 30.0)]
    objs = [AnalyticObject(1, 3, Sphere(0.8), (pose(None, (5, 0.5, 1.2)),) * 2)]
    s = sample_of(scene(cams, bg, objs))
    # homography of the rotation: p1 ~ K R_c1_c0 K^-1 p0
    R = (np.linalg.inv(cams[1]) @ cams[0])[:3, :3]
    Hm = K @ R @ np.linalg.inv(K)
    us, vs = pixel_grid(0, 0, W, H)
    p = np.stack([us.ravel(), vs.ravel(), np.ones(us.size)])
    q = Hm @ p
    du, dv = (q[0] / q[2] - p[0]).reshape(H, W), (q[1] / q[2] - p[1]).reshape(H, W)
    valid = s.channels["full.valid"] > 0
    depth_range = np.ptp(AnalyticCapture(scene(cams, bg, objs)).camera_frame("000000", "cam").depth[valid])
    assert depth_range > 5.0                         # really several depths
    np.testing.assert_allclose(s.channels["full.u"][valid], du[valid], atol=1e-4)
    np.testing.assert_allclose(s.channels["full.v"][valid], dv[valid], atol=1e-4)


def test_object_rotation_about_its_own_centre():
    c = np.array([6.0, 0.0, 1.5])
    R1 = rot_x(0.2) @ rot_z(0.15)
    obj = AnalyticObject(1, 3, Sphere(1.0), (pose(None, c), pose(R1, c)))
    s = sample_of(scene([camera_pose((0, 0, 1.5))] * 2, objects=[obj]))
    m = s.channels["M1.valid"] > 0
    # independent closed form: exact sphere hit point X, rotated about the centre, projected
    wc = camera_pose((0, 0, 1.5))
    us, vs = pixel_grid(0, 0, W, H)
    d_cam = unproject(us.ravel(), vs.ravel(), np.ones(us.size), K)
    d = d_cam @ wc[:3, :3].T
    o = wc[:3, 3] - c
    b = 2 * d @ o
    a = np.einsum("ij,ij->i", d, d)
    t = (-b - np.sqrt(np.maximum(b * b - 4 * a * (o @ o - 1.0), 0))) / (2 * a)
    X = wc[:3, 3] + t[:, None] * d
    X1 = (X - c) @ R1.T + c
    u1, v1, _ = project(transform_points(np.linalg.inv(wc), X1), K)
    du, dv = (u1 - us.ravel()).reshape(H, W), (v1 - vs.ravel()).reshape(H, W)
    assert m.sum() > 100
    np.testing.assert_allclose(s.channels["M1.u"][m], du[m], atol=1e-3)
    np.testing.assert_allclose(s.channels["M1.v"][m], dv[m], atol=1e-3)
    assert np.abs(s.channels["M1.u"][m]).max() > 1.0     # the spin really moves the surface


def test_point_behind_the_camera_at_t1_is_invalid():
    cams = [camera_pose((0, 0, 1.5)), camera_pose((6.0, 0, 1.5))]   # drives past the sphere
    obj = AnalyticObject(1, 3, Sphere(0.6), (pose(None, (4.0, 0, 1.5)),) * 2)
    s = sample_of(scene(cams, [Plane((1, 0, 0), 40.0)], [obj]))
    m = s.channels["M1.mask"] > 0
    assert m.sum() > 50
    assert not (s.channels["M1.valid"][m] > 0).any()
    assert (s.channels["M1.u"][m] == 0).all() and (s.channels["M1.v"][m] == 0).all()
    vis = s.channels["full.instance"] == 1
    assert not (s.channels["full.valid"][vis] > 0).any()
    assert (s.channels["M0.valid"] > 0).all()     # the far wall stays in front


def test_rigid_flow_marks_negative_depth_invalid():
    du, dv, ok, *_ = rigid_flow(np.array([10.0]), np.array([5.0]), np.array([2.0]), K, K,
                                pose(None, (0, 0, -3.0)))
    assert not ok[0] and du[0] == 0 and dv[0] == 0


def test_object_absent_at_t1_has_mask_but_no_valid_flow(small_capture):
    s = compute_sample(small_capture, "000001", "000002", "back")
    obj = next(o for o in s.meta["objects"] if o["instance_id"] == 40)
    assert obj["has_pose_t1"] is False and obj["valid_pixels"] == 0
    n = obj["level"]
    m = s.channels[f"M{n}.instance"] == 40
    assert m.sum() == obj["amodal_pixels"] > 0
    assert (s.channels[f"M{n}.mask"][m] == 1).all() and (s.channels[f"M{n}.valid"][m] == 0).all()
    assert (s.channels["full.valid"][s.channels["full.instance"] == 40] == 0).all()


def test_occlusion_chain_four_deep_gives_levels_1_to_4(small_capture):
    s = compute_sample(small_capture, "000000", "000001", "front")
    level = {o["instance_id"]: o["level"] for o in s.meta["objects"]}
    assert [level[i] for i in (10, 11, 12, 13)] == [1, 2, 3, 4]
    assert s.levels[:5] == [0, 1, 2, 3, 4]


def test_noc_marks_points_hidden_at_t1():
    # a sphere slides in front of the wall: wall points it covers at t+1 are occluded there
    cams = [camera_pose((0, 0, 1.5))] * 2
    obj = AnalyticObject(1, 3, Sphere(1.0), (pose(None, (8, 1.0, 1.5)), pose(None, (8, -1.0, 1.5))))
    sc = scene(cams, [Plane((1, 0, 0), 20.0)], [obj])
    s = sample_of(sc)
    cf1 = AnalyticCapture(sc).camera_frame("000001", "cam")
    bgvis = s.channels["full.instance"] == 0
    # wall flow is zero (static camera): landing pixel = same pixel
    hidden = cf1.instance > 0
    import cv2
    core = cv2.erode(hidden.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    free = cv2.dilate(hidden.astype(np.uint8), np.ones((3, 3), np.uint8)) == 0
    assert (core & bgvis).sum() > 20
    assert (s.channels["full.noc"][core & bgvis] == 0).all()
    assert (s.channels["full.noc"][free & bgvis] == 1).all()
    assert (s.channels["full.valid"][bgvis] == 1).all()


def test_points_leaving_the_image_stay_valid_but_not_noc():
    cams = [camera_pose((0, 0, 0)), camera_pose((0, -2.0, 0))]   # big sideways step
    s = sample_of(scene(cams, background=[Plane((1, 0, 0), 8.0)]))
    shift = -F * 2.0 / 8.0
    us, _ = pixel_grid(0, 0, W, H)
    leaves = us + shift < -0.5
    assert leaves.any() and (~leaves).any()
    assert (s.channels["full.valid"] == 1).all()
    assert (s.channels["full.noc"][leaves] == 0).all() and (s.channels["full.noc"][~leaves] == 1).all()


def check_against_closed_form(s, sc):
    """Max |flow - closed form| over every valid pixel of every layer of a sample."""
    f0, f1 = int(s.meta["frame"]), int(s.meta["frame_target"])
    worst = {}
    inst = s.channels["full.instance"]
    layers = {"full": [(sid, (s.channels["full.valid"] > 0) & (inst == (sid or 0)))
                       for sid in [None] + [o.instance_id for o in sc.objects]],
              "M0": [(None, s.channels["M0.valid"] > 0)]}
    for n in s.levels[1:]:
        L = s.layer(f"M{n}")
        layers[f"M{n}"] = [(int(i), (L["valid"] > 0) & (L["instance"] == i)) for i in np.unique(L["instance"]) if i]
    for name, parts in layers.items():
        err, count = 0.0, 0
        for sid, m in parts:
            if m.any():
                flow, hit, ok = closed_form_flow(sc, s.camera, f0, f1, sid)
                assert hit[m].all() and ok[m].all()
                err = max(err, float(np.abs(s.flow(name)[m] - flow[m]).max()))
                count += int(m.sum())
        worst[name] = (err, count)
    return worst


@pytest.mark.parametrize("camera", ["front", "back"])
def test_analytic_example_matches_closed_form_everywhere(camera):
    sc = default_scene(160, 120, 3)
    cap = AnalyticCapture(sc)
    for f0, f1 in [("000000", "000001"), ("000001", "000002"), ("000002", "000001")]:
        s = compute_sample(cap, f0, f1, camera, direction="forward" if f0 < f1 else "backward")
        worst = check_against_closed_form(s, sc)
        assert worst["full"][1] > 1000 and worst["M0"][1] > 1000
        for name, (err, _count) in worst.items():
            assert err < 1e-3, (camera, f0, name, err)


def _moved_z(depth, K0, K1, cam1_from_cam0):
    """z in camera t+1 of every pixel's point (pixel-centre grid, depth (H, W)), point by point."""
    h, w = depth.shape
    us, vs = pixel_grid(0, 0, w, h)
    X0 = np.linalg.inv(K0) @ np.stack([us.ravel(), vs.ravel(), np.ones(us.size)]) * depth.ravel().astype(np.float64)
    X1 = cam1_from_cam0[:3, :3] @ X0 + cam1_from_cam0[:3, 3:]
    return (K1 @ X1)[2].reshape(h, w) / K1[2, 2]


@pytest.mark.parametrize("f0,f1,direction", [("000000", "000001", "forward"), ("000001", "000000", "backward")])
def test_depth_channels_are_the_surfaces_z_at_t_and_the_moved_points_z_at_t1(small_capture, f0, f1, direction):
    """Every layer's ``depth`` is the capture's depth of that surface (full-scene for ``full``,
    empty-scene for M0, the object's own amodal depth for a level, hidden parts included), 0
    where the layer has none; ``depth1`` is the z of the point moved with the poses into camera
    t+1, computed here pose by pose (no folded transform), 0 where ``valid`` is 0. Backward
    samples: the same with the roles of the frames swapped."""
    cap, cam = small_capture, "front"
    s = compute_sample(cap, f0, f1, cam, direction=direction)
    cf0, p0, p1 = cap.camera_frame(f0, cam), cap.poses(f0), cap.poses(f1)
    K0, K1 = cf0.intrinsics.K, cap.camera_frame(f1, cam).intrinsics.K
    cam_from_world1 = np.linalg.inv(p1.world_from_camera[cam])
    wc0 = p0.world_from_camera[cam]

    def motion(oid):             # camera t -> camera t+1 of a surface: world -> object t -> world at t+1 -> camera t+1
        if oid == 0:
            return cam_from_world1 @ wc0
        return (cam_from_world1 @ p1.objects[oid].world_from_object
                @ np.linalg.inv(p0.objects[oid].world_from_object) @ wc0)

    def check(layer, depth, z1):
        ch = s.channels
        valid = ch[f"{layer}.valid"] > 0
        assert np.array_equal(ch[f"{layer}.depth"], depth), layer
        assert valid.any() and not ch[f"{layer}.depth1"][~valid].any(), layer
        np.testing.assert_allclose(ch[f"{layer}.depth1"][valid], z1[valid], rtol=1e-4, err_msg=layer)

    check("M0", cf0.background, _moved_z(cf0.background, K0, K1, motion(0)))
    full_z1 = _moved_z(cf0.depth, K0, K1, motion(0))
    for oid in cf0.objects:
        if oid in p1.objects:
            here = cf0.instance == oid
            full_z1[here] = _moved_z(cf0.depth, K0, K1, motion(oid))[here]
    check("full", cf0.depth, full_z1)
    hidden = 0
    for n in s.levels[1:]:
        depth, z1 = np.zeros(s.shape, np.float32), np.zeros(s.shape)
        for oid in np.unique(s.channels[f"M{n}.instance"][s.channels[f"M{n}.mask"] > 0]):
            od = cf0.objects[int(oid)]
            x0, y0, x1, y1 = od.window
            depth[y0:y1, x0:x1][od.mask] = od.depth[od.mask]
            own = np.zeros(s.shape, np.float32)
            own[y0:y1, x0:x1] = od.depth
            if int(oid) in p1.objects:
                z1 = np.where(own > 0, _moved_z(own, K0, K1, motion(int(oid))), z1)
        check(f"M{n}", depth, z1)
        hidden += int(((s.channels[f"M{n}.mask"] > 0) & (s.channels[f"M{n}.visible"] == 0)).sum())
    assert hidden > 0                     # the occluded parts carry the object's own depth, not the occluder's


def test_sky_has_no_depth_in_any_layer():
    """Above a ground plane's horizon there is no surface: depth and depth1 are 0 in full and M0."""
    s = sample_of(scene([camera_pose((0, 0, 1.5)), camera_pose((1.0, 0, 1.5))], [Plane((0, 0, 1), 0.0)]))
    for layer in ("full", "M0"):
        ch = {f: s.channels[f"{layer}.{f}"] for f in ("depth", "depth1", "valid")}
        sky = ch["depth"] == 0
        assert 0 < sky.sum() < sky.size, layer
        assert not ch["depth1"][sky].any() and not ch["valid"][sky].any(), layer
        assert (ch["depth1"][~sky] > 0).all(), layer            # the ground stays in front of the camera
