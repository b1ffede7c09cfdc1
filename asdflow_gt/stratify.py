"""Occlusion-order stratification: which occlusion level each traffic participant belongs to.

Rules (``sample-format.md``): object a occludes b where their amodal masks overlap and a is in
front (d_a < d_b; ties count for the smaller instance id), weighted by pixel count.

Cycles are broken by the greedy rule: edges are taken heaviest first (ties: occluder id, then
occluded id, ascending) and each is kept unless it closes a cycle with the edges kept so far; the
left-out edges are the broken ones. The rule keeps the strongest evidence, does not depend on
how objects are numbered (except for exact ties of pixel counts), and needs no added edges: a
left-out edge a -> b means b already reaches a, so overlapping objects never share a level.

Level 1 = no occluder; a level is 1 + the highest level of the object's occluders (longest path
over the kept edges). Levels beyond the format's last are dropped (recorded) or raise, per policy.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import LevelOverflowError, Suggestion
from .schema import check_overflow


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


def _reaches(succ: dict, src: int, dst: int) -> bool:
    """Whether ``dst`` is reachable from ``src`` along the edges of ``succ`` (iterative DFS)."""
    seen, todo = {src}, [src]
    while todo:
        n = todo.pop()
        if n == dst:
            return True
        for m in succ[n]:
            if m not in seen:
                seen.add(m)
                todo.append(m)
    return False


def greedy_acyclic(nodes: list[int], edges: list[Edge]) -> tuple[dict, list[Edge]]:
    """The spec's cycle rule: keep edges heaviest first (ties: occluder id, then occluded id,
    ascending), each unless it closes a cycle with those kept so far.

    Returns ``(succ, broken)``: the kept graph as ``{id: set of occluded ids}`` and the left-out
    edges sorted by (occluder, occluded). A left-out edge a -> b closes a cycle, so the kept graph
    has a path b -> a: the two objects still end up on different levels.
    """
    succ = {n: set() for n in nodes}
    broken = []
    for e in sorted(edges, key=lambda e: (-e.pixels, e.occluder, e.occluded)):
        if _reaches(succ, e.occluded, e.occluder):
            broken.append(e)
        else:
            succ[e.occluder].add(e.occluded)
    return succ, sorted(broken, key=lambda e: (e.occluder, e.occluded))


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
    """Assign occlusion levels 1..max_level to the objects of ``footprints`` (see module doc).

    Parameters
    ----------
    footprints : list of Footprint
        Each object's amodal depth crop: ``depth`` (h, w) float32 metres at (x0, y0), 0 outside
        the amodal mask.
    max_level : int
        The last level the format holds (7 for M1..M7).
    overflow : str
        'drop' (objects beyond ``max_level`` are recorded in ``dropped``) or 'error'
        (:class:`~asdflow_gt.errors.LevelOverflowError`).

    Returns
    -------
    Stratification
        ``levels`` {id: level}, ``edges`` (every occlusion found, pixel-weighted), ``broken``
        (left out by the greedy cycle rule), ``dropped`` [(id, level it would have had)].

    Examples
    --------
    Two overlapping objects, the nearer one (id 2) in front, and a third far away:

    >>> import numpy as np
    >>> near = Footprint(2, 0, 0, np.full((2, 4), 5.0, np.float32))
    >>> far = Footprint(1, 2, 0, np.full((2, 4), 9.0, np.float32))
    >>> alone = Footprint(3, 20, 0, np.ones((2, 2), np.float32))
    >>> stratify([near, far, alone]).levels
    {1: 2, 2: 1, 3: 1}
    """
    check_overflow(overflow)
    nodes = sorted(f.instance_id for f in footprints)
    edges = occlusion_edges(footprints)
    succ, broken = greedy_acyclic(nodes, edges)
    order = _topological(nodes, succ)
    level = {}
    for n in order:
        level.setdefault(n, 1)
        for m in succ[n]:
            level[m] = max(level.get(m, 1), level[n] + 1)
    result = Stratification(edges=edges, broken=broken)
    for n in nodes:
        if level[n] > max_level:
            if overflow == "error":
                raise LevelOverflowError(f"object {n} lands at occlusion level {level[n]}, beyond the "
                                         f"last level {max_level}",
                                         suggestion=Suggestion("overflow", "drop", "drops and records such objects"))
            result.dropped.append((n, level[n]))
        else:
            result.levels[n] = level[n]
    return result


__all__ = ["Edge", "Footprint", "Stratification", "greedy_acyclic", "occlusion_edges", "stratify"]
