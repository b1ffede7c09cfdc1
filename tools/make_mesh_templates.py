"""Write ``asdflow_gt/render/mesh_templates.npz``: trimesh's unit cylinders and icospheres, so that
the renderer builds its primitives without importing trimesh (whose package import pulls in
scipy.spatial and more: a third of a second at the start of every rendering process).

    python tools/make_mesh_templates.py

A cylinder of radius r and height h is the unit cylinder scaled by (r, r, h): bit-identical to
``trimesh.creation.cylinder(r, h, sections)``. A sphere is the icosahedron subdivided at the
stored edge midpoints and pushed out to its radius after each step, with trimesh's arithmetic:
bit-identical to ``trimesh.creation.icosphere(subdivisions, r)``.
tests/test_render_meshes.py holds both to trimesh.
"""
from pathlib import Path

import numpy as np
import trimesh

CYLINDER_SECTIONS = (8, 10, 16, 20, 48)
ICOSPHERE_SUBDIVISIONS = (1, 2, 4)
OUT = Path(__file__).resolve().parents[1] / "asdflow_gt" / "render" / "mesh_templates.npz"


def main():
    arrays = {}
    for n in CYLINDER_SECTIONS:
        m = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=n)
        arrays[f"cylinder_{n}_vertices"], arrays[f"cylinder_{n}_faces"] = m.vertices, m.faces.astype(np.int32)
    ico = trimesh.creation.icosahedron()
    arrays["icosahedron_vertices"] = ico.vertices
    for k in ICOSPHERE_SUBDIVISIONS:
        m = trimesh.creation.icosphere(subdivisions=k, radius=1.0)
        arrays[f"icosphere_{k}_faces"] = m.faces.astype(np.int32)
        faces = ico.faces
        for level in range(1, k + 1):       # the edges whose midpoints each subdivision adds, in order
            edges = np.sort(trimesh.geometry.faces_to_edges(faces), axis=1)
            unique, _ = trimesh.grouping.unique_rows(edges)
            arrays[f"icosphere_{k}_mid_edges_{level}"] = edges[unique].astype(np.int32)
            faces = trimesh.remesh.subdivide(np.zeros((faces.max() + 1, 3)), faces)[1]
        assert np.array_equal(faces, m.faces)
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes, trimesh {trimesh.__version__})")


if __name__ == "__main__":
    main()
