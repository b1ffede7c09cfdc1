"""Captures of tilted sticks: flat bands across the image whose depth changes along their length,
so that two sticks can cross in front of each other in one place and behind in another. Built
without the renderer or the analytic ray caster, and an independent oracle for the levels."""
from __future__ import annotations

import networkx as nx
import numpy as np

from asdflow_gt.capture.records import (CameraFrame, CaptureInfo, FramePoses, InMemoryCapture, Intrinsics,
                                        ObjectDepth, ObjectPose)

CAR = 26


def stick_depth(shape, p0, p1, radius, d0, d1) -> np.ndarray:
    """(H, W) float32 z-depth of a stick from pixel p0 to p1 (depth d0 -> d1), 0 outside it."""
    H, W = shape
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    s = ((xs - p0[0]) * d[0] + (ys - p0[1]) * d[1]) / (d @ d)
    perp = np.abs((xs - p0[0]) * d[1] - (ys - p0[1]) * d[0]) / np.sqrt(d @ d)
    inside = (s >= 0) & (s <= 1) & (perp <= radius)
    return np.where(inside, d0 + s * (d1 - d0), 0.0).astype(np.float32)


def capture_from_depths(depths: dict, *, sequence="sticks", background_z=60.0, moved=None) -> InMemoryCapture:
    """A two-frame capture: one camera at the world origin, ``depths`` maps instance id -> (H, W)
    amodal z-depth at both frames; ``moved`` (id -> world_from_object at frame 1) moves objects
    (the depths of frame 1 stay those of frame 0: only frame 0's matter for the flow)."""
    H, W = next(iter(depths.values())).shape
    K = np.array([[80.0, 0.0, (W - 1) / 2], [0.0, 80.0, (H - 1) / 2], [0.0, 0.0, 1.0]])
    cam = Intrinsics(W, H, K)
    bg = np.full((H, W), background_z, np.float32)
    full, inst = bg.copy(), np.zeros((H, W), np.uint32)
    for oid in sorted(depths):                       # a depth tie shows the smaller id
        z = depths[oid]
        front = (z > 0) & (z < full)
        full[front], inst[front] = z[front], oid
    objects = {}
    for oid, z in depths.items():
        od = ObjectDepth(oid, 0, 0, z).tight()
        if od is not None:
            objects[oid] = od
    frames = ("000000", "000001")
    info = CaptureInfo(sequence=sequence, cameras={"cam": cam}, frames=frames, classes={CAR: "car"})
    moved = moved or {}
    cap = InMemoryCapture(info=info)
    for k, f in enumerate(frames):
        cap.frame_poses[f] = FramePoses({"cam": np.eye(4)}, {
            oid: ObjectPose(moved.get(oid, np.eye(4)) if k else np.eye(4), CAR) for oid in depths})
        cap.frames_by_camera[(f, "cam")] = CameraFrame("cam", f, cam, full, inst, bg, dict(objects))
    return cap


def random_sticks(seed: int, shape=(90, 120), n: int = 7) -> dict:
    """``n`` random tilted sticks (ids drawn at random), as id -> (H, W) depth."""
    rng = np.random.default_rng(seed)
    H, W = shape
    ids = rng.choice(np.arange(1, 200), size=n, replace=False)
    out = {}
    for oid in ids:
        p0 = rng.uniform([0, 0], [W, H])
        ang = rng.uniform(0, np.pi)
        length = rng.uniform(0.5, 1.2) * max(H, W)
        p1 = p0 + length * np.array([np.cos(ang), np.sin(ang)])
        d0, d1 = rng.uniform(3.0, 30.0, size=2)
        out[int(oid)] = stick_depth(shape, p0, p1, rng.uniform(2.0, 6.0), d0, d1)
    return out


def three_sticks(ids=(3, 4, 6)) -> dict:
    """The issue's smallest case, on a 1-pixel-high canvas: A over B on 103 px, B over C on 17,
    C over B on 73, C over A on 2. ``ids`` numbers A, B, C."""
    a, b, c = (np.zeros((4, 200), np.float32) for _ in range(3))
    row = slice(0, 1)
    a[row, 0:103], b[row, 0:103] = 1.0, 2.0
    b[row, 103:120], c[row, 103:120] = 1.0, 2.0
    c[row, 120:193], b[row, 120:193] = 1.0, 2.0
    c[row, 193:195], a[row, 193:195] = 1.0, 2.0
    return dict(zip(ids, (a, b, c)))


def reference_levels(depths: dict) -> tuple[dict, set]:
    """The spec's rule, computed independently from the full-frame depths with networkx:
    (id -> level, set of broken (occluder, occluded) pairs)."""
    ids = sorted(depths)
    weight = {}
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            da, db = depths[a], depths[b]
            both = (da > 0) & (db > 0)
            n_a = int(np.count_nonzero(both & (da <= db)))       # ties count for the smaller id
            n_b = int(np.count_nonzero(both)) - n_a
            if n_a:
                weight[(a, b)] = n_a
            if n_b:
                weight[(b, a)] = n_b
    g = nx.DiGraph()
    g.add_nodes_from(ids)
    broken = set()
    for (a, b), _w in sorted(weight.items(), key=lambda kv: (-kv[1], kv[0][0], kv[0][1])):
        if nx.has_path(g, b, a):
            broken.add((a, b))
        else:
            g.add_edge(a, b)
    level = {}
    for n in nx.topological_sort(g):
        level[n] = 1 + max((level[p] for p in g.predecessors(n)), default=0)
    return level, broken
