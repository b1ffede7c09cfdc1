"""Occlusion-order stratification: chains, cycles, overflow, and a property test."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from asdflow_gt.errors import LevelOverflowError
from asdflow_gt.stratify import Footprint, occlusion_edges, stratify


def rect(i, x0, y0, w, h, depth):
    d = np.full((h, w), depth, np.float32) if np.isscalar(depth) else np.asarray(depth, np.float32)
    return Footprint(i, x0, y0, d)


def test_staircase_chain_gives_longest_path_levels():
    fps = [rect(i + 1, 3 * i, 0, 5, 4, 1.0 + i) for i in range(4)]
    r = stratify(fps)
    assert r.levels == {1: 1, 2: 2, 3: 3, 4: 4}
    assert [(e.occluder, e.occluded, e.pixels) for e in r.edges] == [(1, 2, 8), (2, 3, 8), (3, 4, 8)]


def test_longest_path_not_shortest():
    # 1 occludes 2 and 3; 2 occludes 3: 3 must be at level 3
    fps = [rect(1, 0, 0, 10, 10, 1.0), rect(2, 5, 0, 10, 10, 2.0), rect(3, 8, 0, 10, 10, 3.0)]
    assert stratify(fps).levels == {1: 1, 2: 2, 3: 3}


def test_depth_tie_counts_for_smaller_id():
    r = stratify([rect(7, 0, 0, 4, 4, 5.0), rect(3, 2, 0, 4, 4, 5.0)])
    assert [(e.occluder, e.occluded) for e in r.edges] == [(3, 7)]
    assert r.levels == {3: 1, 7: 2}


def test_two_cycle_drops_the_edge_with_fewer_pixels():
    # overlap of 2 columns x 4 rows: a in front on 3 pixels, b in front on 5
    a = np.full((4, 4), 5.0)
    a[:, 2:] = [[1, 9], [1, 9], [1, 9], [9, 9]]
    fa, fb = rect(1, 0, 0, 4, 4, a), rect(2, 2, 0, 4, 4, 4.0)
    r = stratify([fa, fb])
    assert {(e.occluder, e.occluded): e.pixels for e in r.edges} == {(1, 2): 3, (2, 1): 5}
    assert [(e.occluder, e.occluded, e.pixels) for e in r.broken] == [(1, 2, 3)]
    assert r.levels == {2: 1, 1: 2}


def test_cycle_tie_keeps_the_smaller_id_in_front():
    a = np.full((1, 4), 5.0)
    a[0, 2:] = [1.0, 9.0]
    r = stratify([rect(1, 0, 0, 4, 1, a), rect(2, 2, 0, 4, 1, 4.0)])   # 1 pixel each way
    assert [(e.occluder, e.occluded) for e in r.broken] == [(2, 1)]
    assert r.levels == {1: 1, 2: 2}


def test_three_cycle_drops_its_weakest_edge():
    # A (top bar), B (right column), C (an L: bottom bar + left column); overlaps are separate:
    # A over B on 4 px, B over C on 4 px, C over A on 2 px -> the cycle loses C -> A
    a = np.zeros((6, 6))
    a[0:2, :] = 5.0
    a[0:2, 4:6] = 1.0
    c = np.zeros((6, 6))
    c[4:6, :] = 3.0
    c[1:6, 0:2] = 1.0
    fa, fb, fc = Footprint(1, 0, 0, a.astype(np.float32)), rect(2, 4, 0, 2, 6, 2.0), Footprint(3, 0, 0, c.astype(np.float32))
    r = stratify([fa, fb, fc])
    assert {(e.occluder, e.occluded): e.pixels for e in r.edges} == {(1, 2): 4, (2, 3): 4, (3, 1): 2}
    assert [(e.occluder, e.occluded, e.pixels) for e in r.broken] == [(3, 1, 2)]
    assert r.levels == {1: 1, 2: 2, 3: 3}


def test_nine_levels_overflow_drop_records_and_error_raises():
    fps = [rect(i + 1, 2 * i, 0, 3, 3, 1.0 + i) for i in range(9)]
    r = stratify(fps, max_level=7, overflow="drop")
    assert r.dropped == [(8, 8), (9, 9)]
    assert max(r.levels.values()) == 7 and 8 not in r.levels
    with pytest.raises(LevelOverflowError, match="object 8 lands at occlusion level 8"):
        stratify(fps, max_level=7, overflow="error")


def test_disjoint_objects_share_level_one():
    r = stratify([rect(1, 0, 0, 2, 2, 1.0), rect(2, 10, 0, 2, 2, 9.0)])
    assert r.levels == {1: 1, 2: 1} and r.edges == []


def test_no_footprints():
    r = stratify([])
    assert r.levels == {} and r.edges == []


@st.composite
def footprints(draw):
    n = draw(st.integers(2, 9))
    out = []
    for i in range(n):
        w, h = draw(st.integers(1, 8)), draw(st.integers(1, 8))
        x0, y0 = draw(st.integers(0, 12)), draw(st.integers(0, 12))
        base = draw(st.floats(1.0, 20.0))
        slope = draw(st.floats(-2.0, 2.0))      # tilted depth creates cycles
        d = base + slope * np.arange(w)[None, :] + 0 * np.arange(h)[:, None]
        d = np.maximum(d, 0.1)
        hole = draw(st.integers(0, 3))
        if hole and w > 2 and h > 2:
            d[1, 1] = 0.0                        # a pixel outside the amodal mask
        out.append(Footprint(draw(st.integers(1, 50)) * 10 + i, x0, y0, d.astype(np.float32)))
    return out


@settings(max_examples=150, deadline=None)
@given(footprints())
def test_objects_of_one_level_never_overlap(fps):
    r = stratify(fps, max_level=7)
    canvas = {}
    for f in fps:
        if f.instance_id not in r.levels:
            continue
        lv = r.levels[f.instance_id]
        c = canvas.setdefault(lv, np.zeros((30, 30), int))
        m = f.depth > 0
        region = c[f.y0:f.y0 + m.shape[0], f.x0:f.x0 + m.shape[1]]
        assert not (region[m] > 0).any(), f"level {lv} overlap"
        region[m] = f.instance_id
    # every object at level n >= 2 is occluded (kept edge) by one of level n - 1
    edges = {(e.occluder, e.occluded) for e in r.edges} - {(e.occluder, e.occluded) for e in r.broken}
    for i, lv in r.levels.items():
        if lv >= 2:
            assert any(r.levels.get(a) == lv - 1 for a, b in edges if b == i)
    # determinism: input order does not matter
    assert stratify(list(reversed(fps)), max_level=7).levels == r.levels


def test_edges_only_where_masks_overlap():
    d = np.zeros((3, 3), np.float32)
    d[0, 0] = 1.0
    e = occlusion_edges([Footprint(1, 0, 0, d), Footprint(2, 1, 1, np.ones((3, 3), np.float32))])
    assert e == []
