"""Occlusion-order stratification: which occlusion level each traffic participant belongs to.

Rules (``sample-format.md``): object a occludes b where their amodal masks overlap and a is in
front (d_a < d_b; ties count for the smaller instance id), weighted by pixel count. Cycles are
broken by dropping, in each cycle found, the edge with the fewest pixels (ties: the edge whose
occluder has the larger id is dropped, so the smaller id wins). Level 1 = no occluder; a level is
1 + the highest level of the object's occluders (longest path). Levels beyond the format's last
are dropped (recorded) or raise, per policy.

After cycle breaking, two overlapping objects may have lost their only edge; to keep the
guarantee that objects of one level never overlap, such a pair gets an edge in the direction of
the (deterministic) topological order, recorded as ``implied`` (it never creates a cycle).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import LevelOverflowError


@dataclass(frozen=True)
class Footprint:
    """An object's amodal footprint: ``depth`` (h, w) float32 at (x0, y0); mask = depth > 0."""
    instance_id: int
    x0: int
    y0: int
    depth: np.ndarray


@dataclass(frozen=True)
class Edge:
    occluder: int
    occluded: int
    pixels: int


@dataclass
class Stratification:
    levels: dict = field(default_factory=dict)       # id -> level (1 .. max_level)
    edges: list = field(default_factory=list)        # every occlusion edge found (Edge)
    broken: list = field(default_factory=list)       # edges dropped to break cycles
    implied: list = field(default_factory=list)      # edges added after cycle breaking (see module doc)
    dropped: list = field(default_factory=list)      # (id, level it would have had)


def occlusion_edges(footprints: list[Footprint]) -> list[Edge]:
    """Pixel-weighted occlusion edges between every pair of overlapping footprints (sorted)."""
    fps = sorted(footprints, key=lambda f: f.instance_id)
    boxes = [(f.x0, f.y0, f.x0 + f.depth.shape[1], f.y0 + f.depth.shape[0]) for f in fps]
    edges = []
    for i, a in enumerate(fps):
        ax0, ay0, ax1, ay1 = boxes[i]
        for j in range(i + 1, len(fps)):
            b = fps[j]
            bx0, by0, bx1, by1 = boxes[j]
            x0, y0, x1, y1 = max(ax0, bx0), max(ay0, by0), min(ax1, bx1), min(ay1, by1)
            if x0 >= x1 or y0 >= y1:
                continue
            da = a.depth[y0 - a.y0:y1 - a.y0, x0 - a.x0:x1 - a.x0]
            db = b.depth[y0 - b.y0:y1 - b.y0, x0 - b.x0:x1 - b.x0]
            both = (da > 0) & (db > 0)
            if not both.any():
                continue
            da, db = da[both], db[both]
            a_front = int(np.count_nonzero(da <= db))   # a has the smaller id: ties count for a
            b_front = int(da.size - a_front)
            if a_front:
                edges.append(Edge(a.instance_id, b.instance_id, a_front))
            if b_front:
                edges.append(Edge(b.instance_id, a.instance_id, b_front))
    return sorted(edges, key=lambda e: (e.occluder, e.occluded))


def _find_cycle(nodes: list[int], succ: dict) -> list[tuple[int, int]] | None:
    """The first cycle met by a DFS in id order, as a list of (from, to) edges; None if acyclic."""
    state = {n: 0 for n in nodes}   # 0 new, 1 on stack, 2 done
    for root in nodes:
        if state[root]:
            continue
        stack = [(root, iter(sorted(succ[root])))]
        path = [root]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state[nxt] == 1:
                cyc = path[path.index(nxt):] + [nxt]
                return list(zip(cyc[:-1], cyc[1:]))
            elif state[nxt] == 0:
                state[nxt] = 1
                path.append(nxt)
                stack.append((nxt, iter(sorted(succ[nxt]))))
    return None


def _topological(nodes: list[int], succ: dict) -> list[int]:
    """Kahn's order, smallest id first among the ready ones."""
    import heapq
    indeg = {n: 0 for n in nodes}
    for n in nodes:
        for m in succ[n]:
            indeg[m] += 1
    ready = [n for n in nodes if indeg[n] == 0]
    heapq.heapify(ready)
    order = []
    while ready:
        n = heapq.heappop(ready)
        order.append(n)
        for m in sorted(succ[n]):
            indeg[m] -= 1
            if indeg[m] == 0:
                heapq.heappush(ready, m)
    return order


def stratify(footprints: list[Footprint], max_level: int = 7, overflow: str = "drop") -> Stratification:
    """Assign occlusion levels 1..max_level to the objects of ``footprints`` (see module doc)."""
    if overflow not in ("drop", "error"):
        raise ValueError(f"overflow policy must be 'drop' or 'error', got {overflow!r}")
    nodes = sorted(f.instance_id for f in footprints)
    edges = occlusion_edges(footprints)
    weight = {(e.occluder, e.occluded): e.pixels for e in edges}
    succ = {n: set() for n in nodes}
    for a, b in weight:
        succ[a].add(b)
    broken = []
    while (cycle := _find_cycle(nodes, succ)) is not None:
        # fewest pixels first; on a tie drop the edge whose occluder has the larger id
        a, b = min(cycle, key=lambda e: (weight[e], -e[0], -e[1]))
        succ[a].discard(b)
        broken.append(Edge(a, b, weight[(a, b)]))
    order = _topological(nodes, succ)
    rank = {n: i for i, n in enumerate(order)}
    implied = []
    for e in broken:
        a, b = e.occluder, e.occluded
        if b not in succ[a] and a not in succ[b]:
            first, second = (a, b) if rank[a] < rank[b] else (b, a)
            succ[first].add(second)
            implied.append(Edge(first, second, 0))
    level = {}
    for n in order:
        level.setdefault(n, 1)
        for m in succ[n]:
            level[m] = max(level.get(m, 1), level[n] + 1)
    result = Stratification(edges=edges, broken=broken, implied=implied)
    for n in nodes:
        if level[n] > max_level:
            if overflow == "error":
                raise LevelOverflowError(f"object {n} lands at occlusion level {level[n]}, beyond the "
                                         f"last level {max_level} (use --overflow drop to drop it)")
            result.dropped.append((n, level[n]))
        else:
            result.levels[n] = level[n]
    return result
