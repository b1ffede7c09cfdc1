"""The pyrender backend against closed-form ray casting, and crop passes against full frames."""
import numpy as np
import pytest

from asdflow_gt.analytic import AnalyticObject, AnalyticScene, Plane, Sphere, camera_pose, cast
from asdflow_gt.capture.records import Intrinsics
from asdflow_gt.geometry import invert_pose, pixel_grid, ray_directions, transform_points
from asdflow_gt.render.gl.backend import SceneRenderer, View
from asdflow_gt.render.nodes import NodeSpec, PrimitiveSpec, decode_ids, id_colors
from asdflow_gt.render.gl.capture import RenderOptions, projected_bbox, render_capture
from asdflow_gt.render.shapes import hull_points, shape_parts
from asdflow_gt.render.scene import (CameraSpec, Material, Rig, Scene, SceneObject, Shape, StaticItem,
                                     Trajectory, Waypoint, placement)

W, H = 96, 72
# off-centre principal point and fx != fy: a swapped axis or a half-pixel slip shows
K = np.array([[70.0, 0.0, (W - 1) / 2 + 3.3], [0.0, 76.0, (H - 1) / 2 - 2.1], [0.0, 0.0, 1.0]])
ZNEAR, ZFAR = 0.5, 300.0
WORLD_FROM_CAMERA = camera_pose((0.0, 0.0, 1.5), 0.1)
PLANE_POSE = placement((12.0, 1.0, 0.6), 30.0, 25.0)      # tilted about two axes
SPHERE_POSE = placement((6.0, 1.1, 1.7), 0.0)
SPHERE_R = 0.8


def _node(key, shape, pose):
    mat = Material()
    prims = tuple(PrimitiveSpec(p.vertices, p.normals, p.faces, p.uv, (mat.texture, 0), None, mat.color)
                  for p in shape_parts(shape, mat))
    return NodeSpec(key, prims, pose)


@pytest.fixture(scope="module")
def renderer():
    return SceneRenderer([_node("plane", Shape("plane", (400.0, 400.0)), PLANE_POSE),
                          _node("sphere", Shape("sphere", (SPHERE_R,)), SPHERE_POSE)])


def _quantum(z):
    """A few steps of the 24-bit depth buffer at depth z (metres)."""
    return 4.0 * z * z / ZNEAR * 2.0 ** -24 + 1e-6 * z


def _analytic(shape, pose, K_=K):
    """Closed-form z-depth (H, W) float64 (inf = no hit) through asdflow_gt.analytic."""
    cams = {"c": Intrinsics(W, H, K_)}
    if isinstance(shape, Plane):
        scene = AnalyticScene(cams, {"c": (WORLD_FROM_CAMERA,)}, (shape,), (), n_frames=1, max_range=1e9)
        return cast(scene, "c", 0)[0]
    scene = AnalyticScene(cams, {"c": (WORLD_FROM_CAMERA,)}, (), (AnalyticObject(1, 26, shape, (pose,)),),
                          n_frames=1)
    return cast(scene, "c", 0)[1][1]


def _plane_world():
    n = PLANE_POSE[:3, 2]
    return Plane(tuple(n), float(n @ PLANE_POSE[:3, 3]))


def _inside_rectangle(t, half=199.0):
    us, vs = pixel_grid(0, 0, W, H)
    d = ray_directions(us.ravel(), vs.ravel(), K) @ WORLD_FROM_CAMERA[:3, :3].T
    hit = WORLD_FROM_CAMERA[:3, 3] + np.where(np.isfinite(t.ravel()), t.ravel(), 0)[:, None] * d
    local = transform_points(invert_pose(PLANE_POSE), hit)
    return ((np.abs(local[:, 0]) < half) & (np.abs(local[:, 1]) < half)).reshape(H, W)


def test_plane_depth_equals_ray_intersection(renderer):
    renderer.show(["plane"])
    z = renderer.depth(View(K, WORLD_FROM_CAMERA, W, H, ZNEAR, ZFAR))
    t = _analytic(_plane_world(), None)
    expect = np.isfinite(t) & (t < ZFAR) & _inside_rectangle(t)
    assert expect.sum() > 0.5 * W * H
    assert np.array_equal(z[expect] > 0, np.ones(expect.sum(), bool))
    assert not np.any(z[~np.isfinite(t)] > 0)
    err = np.abs(z[expect] - t[expect])
    assert np.all(err <= _quantum(t[expect])), err.max()
    # the same comparison with a principal point off by half a pixel fails: the test can fail
    K_half = K.copy()
    K_half[0, 2] += 0.5
    t_half = _analytic(_plane_world(), None, K_half)
    both = expect & np.isfinite(t_half)
    assert np.mean(np.abs(z[both] - t_half[both]) > _quantum(t_half[both])) > 0.9


def test_sphere_depth_between_inscribed_and_circumscribed_spheres(renderer):
    """The icosphere lies between its inscribed sphere (radius = smallest face-plane distance)
    and the true sphere; the rendered depth must too, pixel by pixel (MSAA would break this at
    the silhouette, a half-pixel shift everywhere near it)."""
    renderer.show(["sphere"])
    z = renderer.depth(View(K, WORLD_FROM_CAMERA, W, H, ZNEAR, ZFAR))
    part = shape_parts(Shape("sphere", (SPHERE_R,)), Material())[0]
    tri = part.vertices.astype(np.float64).reshape(-1, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    r_in = float(np.min(np.abs(np.einsum("ij,ij->i", n / np.linalg.norm(n, axis=1, keepdims=True), tri[:, 0]))))
    assert 0.99 * SPHERE_R < r_in < SPHERE_R
    outer = _analytic(Sphere(SPHERE_R), SPHERE_POSE)
    inner = _analytic(Sphere(r_in), SPHERE_POSE)
    hit = z > 0
    assert np.all(hit[np.isfinite(inner)]), "pixels inside the inscribed sphere must be covered"
    assert not np.any(hit[~np.isfinite(outer)]), "pixels outside the true sphere must stay empty"
    q = _quantum(np.where(hit, z, 1.0))
    assert np.all(z[hit] >= outer[hit] - q[hit])
    core = np.isfinite(inner)
    assert np.all(z[core] <= inner[core] + q[core])
    assert hit.sum() > 200


def test_crop_pass_equals_full_frame_pass(renderer):
    view = View(K, WORLD_FROM_CAMERA, W, H, ZNEAR, ZFAR)
    renderer.show(["sphere"])
    full = renderer.depth(view)
    pts, edges = hull_points(shape_parts(Shape("sphere", (SPHERE_R,)), Material()))
    box = projected_bbox(pts, edges, invert_pose(WORLD_FROM_CAMERA) @ SPHERE_POSE, K, ZNEAR, W, H)
    x0, y0, x1, y1 = box
    crop = renderer.depth(view.crop(*box))
    assert crop.shape == (y1 - y0, x1 - x0)
    assert (full > 0).sum() == (crop > 0).sum() > 100     # nothing outside the box
    assert np.array_equal(crop, full[y0:y1, x0:x1])         # bit-identical (scissored full-frame pass)


def test_id_pass_round_trips_24_bit_ids(renderer):
    ids = np.array([1, 255, 256, 65535, 65536, 70001, (1 << 24) - 1])
    c = np.round(id_colors(ids) * 255).astype(np.uint8)[None]
    assert np.array_equal(decode_ids(c)[0], ids)
    with pytest.raises(ValueError):
        id_colors([0])


def _obj(iid, kind, size, xyz, yaw=0.0, cls="car"):
    return SceneObject(iid, cls, Shape(kind, size), Trajectory((Waypoint(0.0, xyz, yaw), Waypoint(1.0, xyz, yaw))))


def test_render_capture_crops_equal_full_frame_renders():
    """Objects partly behind the camera, partly outside the image, far and near: every windowed
    object pass equals the full-frame render of the object exactly (mask and depth)."""
    cam = CameraSpec("front", (0.0, 0.0, 1.5), 0.0, 0.0, 90.0, 80, 60)
    objects = (_obj(1, "car", (4.5, 1.8, 1.5), (6.0, 0.0, 0.0)),
               _obj(2, "person", (1.8,), (9.0, -1.0, 0.0), 20.0, "person"),
               _obj(3, "car", (4.5, 1.8, 1.5), (0.5, 2.6, 0.0)),        # beside the camera: crosses z = 0
               _obj(4, "bus", (11.0, 2.5, 3.1), (40.0, 5.0, 0.0), 90.0, "bus"),
               _obj(5, "bicycle", (1.75, 1.05), (7.0, -4.0, 0.0), 45.0, "bicycle"),
               _obj(6, "truck", (8.0, 2.4, 3.4), (15.0, 12.0, 0.0), 0.0, "truck"))
    scene = Scene("crops", Rig(Trajectory((Waypoint(0.0, (0, 0, 0)), Waypoint(1.0, (0, 0, 0)))), (cam,)),
                  background=(StaticItem("road", Shape("slab", (200.0, 200.0, 0.2))),), objects=objects,
                  n_frames=2)
    r = render_capture(scene, options=RenderOptions(compare_full_frame=True))
    cmp = r.stats["full_frame_comparison"]
    assert cmp["objects"] >= 5
    assert cmp["mask_mismatch_pixels"] == 0
    assert cmp["max_depth_difference_m"] == 0.0
    assert 0.05 < r.stats["znear_m"]["min"] < 1.0        # object 3 is close: znear adapts below 1 m
    cf = r.capture.camera_frame("000000", "front")
    assert 3 in cf.objects and cf.objects[3].x0 == 0      # clipped at the near plane, reaches the left edge


def test_frame_with_nothing_in_the_world_renders_as_sky():
    """No background and the only object gone after its last waypoint: the last frame is all sky
    (this once failed computing the near plane from no bounding boxes)."""
    cam = CameraSpec("front", (0.0, 0.0, 1.5), 0.0, 0.0, 90.0, 32, 24)
    car = SceneObject(1, "car", Shape("car", (4.5, 1.8, 1.5)),
                      Trajectory((Waypoint(0.0, (8.0, 0.0, 0.0)), Waypoint(0.1, (9.0, 0.0, 0.0)))))
    scene = Scene("empty", Rig(Trajectory((Waypoint(0.0, (0, 0, 0)), Waypoint(1.0, (0, 0, 0)))), (cam,)),
                  objects=(car,), n_frames=3)
    cap = render_capture(scene).capture
    assert 1 in cap.camera_frame("000000", "front").objects
    cf = cap.camera_frame("000002", "front")
    assert not cf.objects and not cap.poses("000002").objects
    assert not cf.depth.any() and not cf.instance.any() and not cf.background.any()
    assert (cf.semantic == 23).all()
    sky = np.round(np.asarray(scene.lighting.sky_color) * 255)
    assert np.abs(cf.rgb.reshape(-1, 3) - sky).max() <= 1


def test_plane_groups_number_coplanar_triangles_in_order_of_appearance():
    from asdflow_gt.render.nodes import plane_groups
    quad = np.array([[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 0, 1], [1, 1, 1], [0, 1, 1]], float)   # z = 1, 2 triangles
    wall = np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1]], float)                                   # x = 0
    v = np.concatenate([wall, quad, wall + [0, 0, 5], quad + [0, 0, 0.5]])
    assert plane_groups(v).tolist() == [0, 1, 1, 0, 2, 2]


def test_near_far_is_the_largest_safe_znear():
    from asdflow_gt.render.gl.capture import near_far
    K_ = np.array([[100.0, 0.0, 49.5], [0.0, 100.0, 39.5], [0.0, 0.0, 1.0]])
    boxes = np.array([[[-1.0, -1.0, 10.0], [1.0, 1.0, 12.0]]])        # 10 m ahead of a camera at the origin
    opts = RenderOptions(znear_min=0.05, znear_max=20.0, near_margin=0.9)
    znear, zfar = near_far(boxes, np.eye(4), K_, 100, 80, opts)
    ex, ey = 50.0 / 100.0, 40.0 / 100.0                               # tangents of the corner (pixel edges)
    assert znear == pytest.approx(0.9 * 10.0 / np.sqrt(1 + ex * ex + ey * ey))
    assert zfar > np.linalg.norm([1.0, 1.0, 12.0])
    assert near_far(boxes, np.eye(4), K_, 100, 80, RenderOptions(znear_max=2.0))[0] == 2.0    # clamped
    assert near_far(np.zeros((0, 2, 3)), np.eye(4), K_, 100, 80, opts) == (20.0, 40.0)        # empty world


def test_compare_crop_counts_on_a_hand_built_case():
    from asdflow_gt.capture.records import ObjectDepth
    from asdflow_gt.render.gl.capture import CropComparison, compare_crop
    full = np.zeros((4, 5), np.float32)
    full[1:3, 1:4] = [[2.0, 2.0, 2.0], [4.0, 4.0, 0.0]]
    crop = np.array([[2.0, 2.0, 2.0], [4.0, 4.001, 4.0]], np.float32)     # one extra pixel, one off by 1e-3
    c = compare_crop(full, ObjectDepth(1, 1, 1, crop))
    assert isinstance(c, CropComparison)
    assert (c.mask_mismatch_pixels, c.pixels_compared, c.pixels_over_1e4_relative) == (1, 5, 1)
    assert c.max_depth_difference_m == pytest.approx(1e-3, rel=1e-3)
    assert c.max_relative_depth_difference == pytest.approx(2.5e-4, rel=1e-3)
    assert compare_crop(np.zeros((4, 5), np.float32), ObjectDepth(1, 1, 1, crop)) == (6, 0.0, 0.0, 0, 0)
