"""The greedy cycle rule of the sample spec: properties, an independent oracle, and end to end
through compute_sample and from-capture on captures of tilted sticks."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from asdflow_gt.capture import write_capture
from asdflow_gt.cli import main
from asdflow_gt.flow import compute_sample
from asdflow_gt.stratify import Edge, Footprint, greedy_acyclic, occlusion_edges, stratify

from stick_scenes import capture_from_depths, random_sticks, reference_levels, three_sticks


def footprints_of(depths: dict) -> list[Footprint]:
    return [Footprint(i, 0, 0, d) for i, d in depths.items()]


def reaches(edges: set, src: int, dst: int) -> bool:
    seen, todo = {src}, [src]
    while todo:
        n = todo.pop()
        if n == dst:
            return True
        for a, b in edges:
            if a == n and b not in seen:
                seen.add(b)
                todo.append(b)
    return False


@pytest.mark.parametrize("ids", [(3, 4, 6), (4, 3, 6)])
def test_three_sticks_under_both_numberings(ids):
    A, B, C = ids
    r = stratify(footprints_of(three_sticks(ids)))
    assert {(e.occluder, e.occluded): e.pixels for e in r.edges} == {(A, B): 103, (B, C): 17, (C, B): 73, (C, A): 2}
    assert [(e.occluder, e.occluded) for e in r.broken] == [(B, C)]
    assert r.levels == {C: 1, A: 2, B: 3}


def test_greedy_keeps_heaviest_and_breaks_only_cycle_closers():
    # a 4-cycle 1->2->3->4->1 plus a chord 3->1: heaviest first keeps 1->2 (9), 2->3 (8), 3->4 (7),
    # then 4->1 (6) closes 1->2->3->4 and 3->1 (5) closes 1->2->3
    edges = [Edge(1, 2, 9), Edge(2, 3, 8), Edge(3, 4, 7), Edge(4, 1, 6), Edge(3, 1, 5)]
    succ, broken = greedy_acyclic([1, 2, 3, 4], edges)
    assert [(e.occluder, e.occluded) for e in broken] == [(3, 1), (4, 1)]
    assert succ == {1: {2}, 2: {3}, 3: {4}, 4: set()}


@st.composite
def tilted(draw):
    """Random overlapping tilted rectangles with distinct ids and continuous depths."""
    n = draw(st.integers(2, 8))
    ids = draw(st.lists(st.integers(1, 500), min_size=n, max_size=n, unique=True))
    out = []
    for oid in ids:
        w, h = draw(st.integers(2, 16)), draw(st.integers(1, 10))
        x0, y0 = draw(st.integers(0, 14)), draw(st.integers(0, 10))
        base = draw(st.floats(1.0, 20.0))
        sx, sy = draw(st.floats(-1.5, 1.5)), draw(st.floats(-1.5, 1.5))
        d = base + sx * np.arange(w)[None, :] + sy * np.arange(h)[:, None]
        out.append(Footprint(oid, x0, y0, np.maximum(d, 0.05).astype(np.float32)))
    return out


def renumbered(fps, perm_seed):
    rng = np.random.default_rng(perm_seed)
    new = rng.choice(np.arange(1, 1000), size=len(fps), replace=False)
    mapping = {f.instance_id: int(n) for f, n in zip(fps, new)}
    return [Footprint(mapping[f.instance_id], f.x0, f.y0, f.depth) for f in fps], mapping


def no_ties(fps) -> bool:
    """No depth ties between overlapping objects and no two edges with the same pixel count."""
    for i, a in enumerate(fps):
        for b in fps[i + 1:]:
            ca, cb = np.zeros((40, 40)), np.zeros((40, 40))
            ca[a.y0:a.y0 + a.depth.shape[0], a.x0:a.x0 + a.depth.shape[1]] = a.depth
            cb[b.y0:b.y0 + b.depth.shape[0], b.x0:b.x0 + b.depth.shape[1]] = b.depth
            if np.any((ca > 0) & (ca == cb)):
                return False
    counts = [e.pixels for e in occlusion_edges(fps)]
    return len(counts) == len(set(counts))


@settings(max_examples=200, deadline=None)
@given(tilted(), st.integers(0, 2**31))
def test_greedy_properties(fps, perm_seed):
    r = stratify(fps, max_level=100)
    levels = r.levels
    assert len(levels) == len(fps)
    kept = {(e.occluder, e.occluded) for e in r.edges} - {(e.occluder, e.occluded) for e in r.broken}
    # every kept edge goes from a lower level to a higher one
    for a, b in kept:
        assert levels[a] < levels[b]
    # every broken edge closes a cycle of kept edges
    for e in r.broken:
        assert reaches(kept, e.occluded, e.occluder), e
    # overlapping objects never share a level
    for e in r.edges:
        assert levels[e.occluder] != levels[e.occluded]
    # the independent oracle agrees
    ref_levels, ref_broken = reference_levels({f.instance_id: _canvas(f) for f in fps})
    assert levels == ref_levels and {(e.occluder, e.occluded) for e in r.broken} == ref_broken
    # without exact ties, renumbering changes nothing
    if no_ties(fps):
        fps2, mapping = renumbered(fps, perm_seed)
        r2 = stratify(fps2, max_level=100)
        assert {i: r2.levels[mapping[i]] for i in levels} == levels
        assert {(mapping[e.occluder], mapping[e.occluded]) for e in r.broken} == \
            {(e.occluder, e.occluded) for e in r2.broken}


def _canvas(f: Footprint, size=40) -> np.ndarray:
    c = np.zeros((size, size), np.float32)
    c[f.y0:f.y0 + f.depth.shape[0], f.x0:f.x0 + f.depth.shape[1]] = f.depth
    return c


def stick_scenes_with_broken_edges(count: int, min_broken: int = 2):
    """The first ``count`` random stick scenes whose rule breaks at least ``min_broken`` edges."""
    found, seed = [], 0
    while len(found) < count:
        depths = random_sticks(seed)
        levels, broken = reference_levels(depths)
        if len(broken) >= min_broken and max(levels.values()) <= 7:
            found.append((seed, depths, levels, broken))
        seed += 1
        assert seed < 5000, "too few stick scenes with broken edges"
    return found


def test_compute_sample_levels_equal_the_rule_on_40_stick_scenes():
    for seed, depths, levels, broken in stick_scenes_with_broken_edges(40):
        cap = capture_from_depths(depths)
        s = compute_sample(cap, "000000", "000001", "cam")
        got = {o["instance_id"]: o["level"] for o in s.meta["objects"]}
        assert got == levels, seed
        assert {(e["occluder"], e["occluded"]) for e in s.meta["broken_cycle_edges"]} == broken, seed
        assert "implied_edges" not in s.meta
        # renumbered: the same levels (float depths: no ties)
        rng = np.random.default_rng(seed)
        new = rng.choice(np.arange(1, 5000), size=len(depths), replace=False)
        mapping = dict(zip(depths, (int(n) for n in new)))
        s2 = compute_sample(capture_from_depths({mapping[i]: d for i, d in depths.items()}), "000000", "000001", "cam")
        got2 = {o["instance_id"]: o["level"] for o in s2.meta["objects"]}
        assert {i: got2[mapping[i]] for i in got} == got, seed


@pytest.mark.parametrize("ids", [(3, 4, 6), (4, 3, 6)])
def test_from_capture_three_sticks(tmp_path, ids, capsys):
    A, B, C = ids
    cap = write_capture(capture_from_depths(three_sticks(ids)), tmp_path / "cap")
    assert main(["from-capture", str(cap), "--out", str(tmp_path / "out")]) == 0
    meta = json.loads((tmp_path / "out/sticks/cam/000000.meta.json").read_text())
    assert {o["instance_id"]: o["level"] for o in meta["objects"]} == {C: 1, A: 2, B: 3}
    assert [(e["occluder"], e["occluded"], e["pixels"]) for e in meta["broken_cycle_edges"]] == [(B, C, 17)]
    assert main(["verify", str(tmp_path / "out")]) == 0
