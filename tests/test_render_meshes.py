"""The renderer's mesh primitives equal trimesh's, and rendering starts without trimesh's package."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from asdflow_gt.render import shapes as meshes

REPO = Path(__file__).resolve().parents[1]


def triangles(m) -> np.ndarray:
    return np.asarray(m.vertices, np.float64)[np.asarray(m.faces)]


@pytest.mark.parametrize("extent,centre", [((1.0, 2.0, 3.0), (0, 0, 0)), ((4.3, 1.8, 0.42), (0.1, -0.2, 0.3)),
                                           ((0.04, 0.2, 0.08), (2.26, -0.63, 0.67))])
def test_box_is_trimesh_box_bit_for_bit(extent, centre):
    import trimesh
    ref = trimesh.creation.box(extents=extent, transform=trimesh.transformations.translation_matrix(centre))
    ours = meshes._box(extent, centre)
    assert np.array_equal(ours.faces, ref.faces) and np.array_equal(ours.vertices, ref.vertices)


@pytest.mark.parametrize("sections", [10, 16, 20, 48, 7])
@pytest.mark.parametrize("axis", ["z", "y", "x"])
def test_cylinder_is_trimesh_cylinder_bit_for_bit(sections, axis):
    import trimesh
    tf = trimesh.transformations
    r, h, c = 0.33, 0.22, (1.4, -0.7, 0.33)
    T = tf.translation_matrix(c)
    if axis == "y":
        T = T @ tf.rotation_matrix(np.pi / 2, [1, 0, 0])
    elif axis == "x":
        T = T @ tf.rotation_matrix(np.pi / 2, [0, 1, 0])
    ref = trimesh.creation.cylinder(radius=r, height=h, sections=sections, transform=T)
    ours = meshes._cyl(r, h, c, axis, sections=sections)      # 7 sections: not in the file, made by trimesh
    assert np.array_equal(ours.faces, ref.faces) and np.array_equal(ours.vertices, ref.vertices)


@pytest.mark.parametrize("subdivisions", [2, 4, 1])
@pytest.mark.parametrize("radius", [0.065 * 1.75, 2.3])
def test_sphere_is_trimesh_icosphere_bit_for_bit(subdivisions, radius):
    import trimesh
    ref = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    ref.apply_translation((0.1, 0.2, 1.6))
    ours = meshes._sphere(radius, (0.1, 0.2, 1.6), subdivisions)       # 1: not in the file, made by trimesh
    assert np.array_equal(ours.faces, ref.faces) and np.array_equal(ours.vertices, ref.vertices)


def test_every_town_shape_gives_the_triangles_trimesh_gives():
    """Whole shapes (cars, people, trees, ...), as parts: the triangles the renderer draws."""
    from asdflow_gt.render.scene import Shape
    shapes = [Shape("car", (4.3, 1.8, 1.5)), Shape("truck", (8.0, 2.5, 3.4)), Shape("bus", (11.0, 2.6, 3.1)),
              Shape("person", (1.75,)), Shape("rider", (1.7,)), Shape("bicycle", (1.8, 1.1)),
              Shape("motorcycle", (2.1, 1.2)), Shape("tree", (2.5, 1.8)), Shape("pole", (4.0,)),
              Shape("sphere", (0.8,)), Shape("cylinder", (0.5, 1.2)), Shape("box", (1.0, 2.0, 0.5))]
    import trimesh
    tf = trimesh.transformations

    def ref_box(extent, centre):
        return trimesh.creation.box(extents=extent, transform=tf.translation_matrix(centre))

    def ref_cyl(radius, height, centre, axis="z", sections=16):
        T = tf.translation_matrix(centre)
        if axis == "y":
            T = T @ tf.rotation_matrix(np.pi / 2, [1, 0, 0])
        elif axis == "x":
            T = T @ tf.rotation_matrix(np.pi / 2, [0, 1, 0])
        return trimesh.creation.cylinder(radius=radius, height=height, sections=sections, transform=T)

    def ref_sphere(radius, centre, subdivisions=2):
        m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
        m.apply_translation(centre)
        return m

    for shape in shapes:
        ours = meshes._parts(shape)
        saved = meshes._box, meshes._cyl, meshes._sphere
        meshes._box, meshes._cyl, meshes._sphere = ref_box, ref_cyl, ref_sphere
        try:
            ref = meshes._parts(shape)
        finally:
            meshes._box, meshes._cyl, meshes._sphere = saved
        assert sorted(ours) == sorted(ref), shape
        for role in ours:       # lofted bodies are ours on both sides; every primitive is trimesh's in ref
            a = np.concatenate([triangles(m) for m in ours[role]])
            b = np.concatenate([triangles(m) for m in ref[role]])
            assert np.array_equal(a, b), f"{shape.kind} {role}"


@pytest.mark.slow
def test_rendering_starts_without_trimesh_package_and_trimesh_still_works(tmp_path):
    """A process of ours (the CLI, a split worker) renders a frame without running trimesh's
    __init__ (nor importing scipy); trimesh used afterwards is the whole package."""
    code = """
import json, sys
from asdflow_gt.render import defer_trimesh_init
defer_trimesh_init()
from asdflow_gt.render.town import town_scene
from asdflow_gt.render.gl.capture import render_capture
scene = town_scene(3, n_frames=2, width=48, height=32).with_overrides(cameras=["front"])
render_capture(scene)
before = {"scipy": "scipy.spatial" in sys.modules, "trimesh_init": "Trimesh" in vars(sys.modules["trimesh"]),
          "deferred": type(sys.modules["trimesh"]).__name__}
import trimesh
box = trimesh.creation.box(extents=(1, 2, 3))
print(json.dumps({**before, "volume": float(box.volume), "is_trimesh": isinstance(box, trimesh.Trimesh),
                  "version": trimesh.__version__, "plain_module": type(trimesh).__name__}))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["scipy"] is False and out["trimesh_init"] is False and out["deferred"] == "DeferredPackage"
    assert out["volume"] == pytest.approx(6.0) and out["is_trimesh"] and out["version"]
    assert out["plain_module"] == "module"


def test_library_imports_leave_trimesh_alone():
    code = ("import sys, asdflow_gt.render.gl.backend, asdflow_gt.render.shapes; "
            "print(type(sys.modules['trimesh']).__name__, 'Trimesh' in vars(sys.modules['trimesh']))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-2:] == ["module", "True"]


def test_cli_defers_trimesh_and_still_reads_mesh_files(tmp_path):
    """The executable defers trimesh's package; the example scene with a mesh file (read by
    trimesh.load) renders all the same."""
    import shutil
    examples = REPO / "examples" / "scenes"
    shutil.copy(examples / "box.obj", tmp_path / "box.obj")
    shutil.copy(examples / "by_hand.yaml", tmp_path / "scene.yaml")
    r = subprocess.run([sys.executable, "-m", "asdflow_gt.cli", "render-sequence", "--scene", str(tmp_path / "scene.yaml"),
                        "--resolution", "64x48", "--out", str(tmp_path / "out")], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr[-2000:]
    report = json.loads(next((tmp_path / "out").glob("*/report.json")).read_text())
    assert report["samples"] > 0 and report["consistency"]["sequence"]["depth_ok"]


@pytest.mark.parametrize("size", [(4.5, 1.8, 1.5), (4.0, 1.7, 1.38), (4.9, 1.95, 1.65)])
def test_car_body_is_a_closed_outward_loft_of_the_shapes_size_with_slanted_faces(size):
    """The car's body and glass together are one closed surface wound outwards, exactly as long,
    wide and high as the shape (headlights 1.5 cm proud); most of its area is neither vertical nor
    horizontal (a box car had none: under forward motion a vertical plane has du/dy = 0)."""
    import trimesh
    from asdflow_gt.render.scene import Shape
    parts = meshes._parts(Shape("car", size))
    body = [m for role in ("body", "glass") for m in parts[role]]
    tri = np.concatenate([triangles(m) for m in body])
    mesh = trimesh.Trimesh(tri.reshape(-1, 3), np.arange(len(tri) * 3).reshape(-1, 3), process=True)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    lo, hi = tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)
    l, w, h = size
    np.testing.assert_allclose(hi - lo, (l, w, 0.82 * h), atol=1e-9)       # the body from 0.18 h (wheels below)
    np.testing.assert_allclose([lo[0], hi[0], lo[1], hi[1], hi[2]], [-l / 2, l / 2, -w / 2, w / 2, h], atol=1e-9)
    n = mesh.face_normals
    slanted = (np.abs(n[:, 2]) > 0.05) & (np.abs(n[:, 2]) < 0.95)
    assert mesh.area_faces[slanted].sum() > 0.5 * mesh.area
    assert 0.1 * mesh.area < sum(trimesh.Trimesh(*map(np.asarray, (m.vertices, m.faces))).area for m in parts["glass"])
    every = np.concatenate([triangles(m) for role in parts for m in parts[role]]).reshape(-1, 3)
    assert every[:, 0].max() == pytest.approx(l / 2 + 0.015) and every[:, 2].min() == 0.0     # lights, wheels


def test_truck_cab_leans_back_and_crowns_are_lumpy():
    import trimesh
    from asdflow_gt.render.scene import Shape
    l, w, h = 8.0, 2.45, 3.3
    parts = meshes._parts(Shape("truck", (l, w, h)))
    cab = trimesh.Trimesh(*map(np.asarray, (parts["body"][0].vertices, parts["body"][0].faces)))
    glass = trimesh.Trimesh(*map(np.asarray, (parts["glass"][0].vertices, parts["glass"][0].faces)))
    both = trimesh.util.concatenate([cab, glass])
    both.merge_vertices()
    assert both.is_watertight and both.volume > 0
    front = glass.face_normals[:, 0] > 0.5                       # the windshield faces forward and up
    assert front.any() and np.all(glass.face_normals[front, 2] > 0.2)
    assert both.bounds[1][0] == pytest.approx(l / 2) and both.bounds[1][2] == pytest.approx(0.67 * h)
    crown = meshes._parts(Shape("tree", (2.5, 1.8)))["body"][0]
    r = np.linalg.norm(crown.vertices - (0, 0, 2.5 + 1.8 * 0.9), axis=1)
    top = crown.vertices[:, 2] >= 2.5 + 1.8 * 0.9
    assert r[top].min() < 0.9 * 1.8 < 1.1 * 1.8 < r[top].max() <= 1.15 * 1.8 + 1e-9


def test_unique_rows_is_numpys_unique_of_rows():
    """The geometry's row deduplication (hulls, plane groups) gives exactly what np.unique(axis=0)
    gives: rows, first occurrences, inverse, also for ties of 0.0 and -0.0."""
    from asdflow_gt.render.shapes import unique_rows
    rng = np.random.default_rng(0)
    for trial in range(200):
        n, k = int(rng.integers(1, 2000)), int(rng.integers(1, 5))
        a = rng.integers(-3, 3, size=(n, k)).astype(np.int64 if trial % 2 else np.float64)
        if trial % 4 == 0:
            a[rng.random(a.shape) < 0.2] = -0.0
        rows, first, inverse = np.unique(a, axis=0, return_index=True, return_inverse=True)
        mine = unique_rows(a)
        assert np.array_equal(mine[0], rows) and np.array_equal(np.signbit(mine[0]), np.signbit(rows)), trial
        assert np.array_equal(mine[1], first) and np.array_equal(mine[2], inverse.ravel()), trial
