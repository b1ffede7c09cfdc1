"""Facade relief and street furniture of the town: closed meshes wound outwards with the volumes
their sizes give, present in every district kind, deterministic, and the towns of files written
before them unchanged."""
import numpy as np
import pytest

from asdflow_gt.render.scene import Material, Shape, scene_hash
from asdflow_gt.render.shapes import facade_bays, shape_parts
from asdflow_gt.render.town import town_scene
from asdflow_gt.render.town.generate import DISTRICTS

NEW_KINDS = [Shape("townhouse", (13.0, 9.0, 10.0, 3.1, 0.2)), Shape("storefront", (16.0, 10.0, 15.0, 3.6, 0.15)),
             Shape("balconies", (2.5, 1.2, 3.2, 3)), Shape("bench", (1.8,)), Shape("bollard", (0.9,)),
             Shape("planter", (1.2, 0.8, 0.5)), Shape("hedge", (6.0, 0.7, 1.1))]


def _signed_volume(part) -> float:
    t = part.vertices.astype(np.float64)[part.faces]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


@pytest.mark.parametrize("shape", NEW_KINDS, ids=lambda s: s.kind)
def test_new_shapes_are_closed_outward_and_not_degenerate(shape):
    for part in shape_parts(shape, Material("concrete")):
        t = part.vertices.astype(np.float64)[part.faces]
        area = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1) / 2
        assert area.min() > 1e-6, (shape.kind, part.role)
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        assert (np.einsum("ij,ij->i", n, part.normals[::3]) > 0).all()        # normals agree with the winding
        if part.role in ("glass", "door"):       # panes: quads at the back of the openings, facing the street
            assert (part.normals[:, 1] < -0.999).all()
            continue
        # closed and consistently wound: every directed edge is matched by its reverse
        key = {tuple(v): i for i, v in enumerate(np.unique(np.round(t.reshape(-1, 3), 5), axis=0).tolist())}
        idx = np.array([key[tuple(v)] for v in np.round(t.reshape(-1, 3), 5).tolist()]).reshape(-1, 3)
        edges = np.concatenate([idx[:, [0, 1]], idx[:, [1, 2]], idx[:, [2, 0]]])
        fwd = {tuple(e) for e in edges.tolist()}
        assert all((b, a) in fwd for a, b in fwd), (shape.kind, part.role)
        # the winding encloses a positive volume (outward normals)
        assert _signed_volume(part) > 0, (shape.kind, part.role)


def test_relief_building_volume_is_the_box_less_its_openings():
    """Core box set back by the reveal + wall layer minus the openings: computed from the size."""
    l, w, h, floor_h, reveal = 13.0, 9.0, 10.0, 3.1, 0.2
    n_b, bay, n_f = facade_bays(l, h, floor_h)
    assert (n_b, n_f) == (4, 3) and bay == pytest.approx(3.25)
    win = min(1.5, 0.45 * bay) * min(1.6, floor_h - 1.4)
    door = 1.2 * 2.4
    openings = (n_b * n_f - 1) * win + door
    body = next(p for p in shape_parts(Shape("townhouse", (l, w, h, floor_h, reveal)), Material()) if p.role == "body")
    assert _signed_volume(body) == pytest.approx(l * (w - reveal) * h + reveal * (l * h - openings), rel=1e-5)
    # the panes sit at the back of the openings, the front wall at y = -w / 2
    parts = {p.role: p for p in shape_parts(Shape("townhouse", (l, w, h, floor_h, reveal)), Material())}
    assert parts["glass"].vertices[:, 1].max() == pytest.approx(-w / 2 + reveal - 0.01, abs=1e-5)
    glass = parts["glass"].vertices.astype(np.float64)[parts["glass"].faces]
    area = np.linalg.norm(np.cross(glass[:, 1] - glass[:, 0], glass[:, 2] - glass[:, 0]), axis=1).sum() / 2
    assert area == pytest.approx((n_b * n_f - 1) * win, rel=1e-5)
    assert body.vertices[:, 1].min() == pytest.approx(-w / 2, abs=1e-5)


def _district_seeds() -> dict:
    """The first seed of each district kind (the town's first draw picks it)."""
    out = {}
    for seed in range(40):
        name = str(np.random.default_rng(seed).choice(list(DISTRICTS)))
        out.setdefault(name, seed)
    return out


@pytest.fixture(scope="module")
def towns():
    return {name: town_scene(seed, n_frames=2, width=32, height=24) for name, seed in _district_seeds().items()}


def test_every_district_kind_has_relief_and_furniture(towns):
    assert set(towns) == set(DISTRICTS)
    for name, scene in towns.items():
        kinds = {b.shape.kind for b in scene.background}
        assert "building" not in kinds and "townhouse" in kinds, name
        assert kinds & {"bench", "bollard", "planter"}, name
        assert any(o.class_name == "bicycle" and o.trajectory.distance(1.0) == 0 for o in scene.objects), name
        if name == "city":
            assert "storefront" in kinds and "balconies" in kinds
        else:
            assert "hedge" in kinds, name


def test_detail_is_deterministic_and_adds_to_the_old_town(towns):
    name, scene = "city", towns["city"]
    seed = _district_seeds()[name]
    assert scene_hash(town_scene(seed, n_frames=2, width=32, height=24)) == scene_hash(scene)
    old = town_scene(seed, n_frames=2, width=32, height=24, detail=False)
    # the same draws for everything else: plain boxes where the relief buildings stand, the rest added
    relief = [b for b in scene.background if b.shape.kind in ("townhouse", "storefront")]
    boxes = [b for b in old.background if b.shape.kind == "building"]
    assert [b.shape.size[:3] for b in relief] == [b.shape.size for b in boxes]
    assert [b.xyz for b in relief] == [b.xyz for b in boxes]
    assert scene.objects[:len(old.objects)] == old.objects
    added = {"townhouse", "storefront", "balconies", "bench", "bollard", "planter", "hedge"}
    assert [b for b in scene.background if b.shape.kind not in added] == \
        [b for b in old.background if b.shape.kind != "building"]
    assert scene.lighting == old.lighting and scene.rig == old.rig
