"""A procedural town from a seed: the default scene of ``render-sequence``.

A main street along world +x (x = -60 .. 160 m) and a cross street along +y (-120 .. 140 m)
meeting at ``x_int`` (45 .. 70 m): roads of :data:`textures.ROAD_WIDTH_M` (parking strips, two lanes
each way, right-hand traffic: +x lanes at y < 0), raised sidewalks cut at the crossing, a zebra and
traffic lights before it, buildings (set back by the district's front yards), walls between them,
street lights, signs, trees and bushes, grass around; the buildings' facades in relief (recessed
windows, sills, doors, cornices, drainpipes, shop fronts, balconies), benches, bollards and
planters in the curb strips, hedges, parked bicycles (``detail``). A district (:data:`DISTRICTS`: ``city``,
``residential``, ``road``) sets setbacks, heights, gaps, trees and the share of trucks and buses.

The ego car (rig preset ``paper``'s four cameras, or ``kitti``'s one: :mod:`asdflow_gt.render.scene.rigs`) drives a
manoeuvre of :mod:`.drive`: cruising with speed changes, stopping at the red light, or turning
left or right at the crossing; the rendered window is drawn along the manoeuvre, and its
waypoints (one per frame, exact there) carry the body's pitch and roll. Traffic: moving cars,
trucks and buses in every lane of both streets (one speed per lane, so vehicles of a lane never
collide); the street whose light is red keeps out of the crossing and queues at its stop line;
a car ahead in the ego's lane half of the time; rows of parked cars; pedestrians on the
sidewalks, at the zebra while the main street is red, and jaywalking; cyclists and a
motorcyclist (rider and vehicle are separate instances moving together); nothing comes within
2.5 m of the ego car. Light and weather (:data:`WEATHER`): clear with shadows, dusk, overcast,
fog; the sun's azimuth and elevation; RGB supersampled 2x2. Participants are articulated
(``SceneObject.motion``): people swing their legs and arms as they walk, cyclists pedal, every
vehicle's wheels roll with its speed (a motorcyclist's legs stay still). Parked rows, pedestrians behind them
and traffic in several lanes make occlusion chains several levels deep in most frames.

Everything is drawn from ``numpy.random.default_rng(seed)`` in a fixed order: the same seed and
arguments give the same :class:`Scene`.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..scene import (CameraSpec, Lighting, Material, Rig, Scene, SceneObject, Shape, StaticItem,
                    Trajectory, Waypoint)
from ..scene.bend import Bend, BentPath
from .drive import MANOEUVRES, body_angles, manoeuvre
from ..scene.rigs import paper_cameras, preset_cameras
from ..shapes import facade_bays
from .textures import LANE_M, N_LANES, PARKING_M, ROAD_TILE_M, ROAD_WIDTH_M

X_MIN, X_MAX = -60.0, 160.0
HALF_ROAD = ROAD_WIDTH_M / 2
SIDEWALK_M = 4.0
CURB_M = 0.15
#: lane centres (y), +x direction first (right-hand traffic)
LANES_FORWARD = tuple(-HALF_ROAD + PARKING_M + LANE_M * (k + 0.5) for k in range(N_LANES // 2))
LANES_BACKWARD = tuple(HALF_ROAD - PARKING_M - LANE_M * (k + 0.5) for k in range(N_LANES // 2))
PARKING_Y = HALF_ROAD - PARKING_M / 2

__all__ = ["DISTRICTS", "HALF_ROAD", "LANES_BACKWARD", "LANES_FORWARD", "PARKING_Y", "SIDEWALK_M", "WEATHER", "X_MAX",
           "X_MIN", "crossing_scene", "default_rig", "town_scene"]

PAINT = [(0.75, 0.1, 0.1), (0.1, 0.2, 0.6), (0.85, 0.85, 0.85), (0.1, 0.1, 0.1), (0.5, 0.5, 0.55),
         (0.2, 0.45, 0.25), (0.85, 0.6, 0.1), (0.45, 0.2, 0.5), (0.6, 0.75, 0.85), (0.35, 0.2, 0.1)]
SHIRTS = [(0.8, 0.2, 0.2), (0.2, 0.3, 0.7), (0.9, 0.9, 0.85), (0.15, 0.15, 0.15), (0.2, 0.6, 0.3),
          (0.9, 0.7, 0.2), (0.5, 0.3, 0.6), (0.3, 0.6, 0.8)]


def default_rig(width: int = 480, height: int = 270, hfov_deg: float = 90.0) -> tuple:
    """Front, back, left and right cameras at 1.6 m on the ego car (the ``paper`` rig preset)."""
    return paper_cameras(width, height, hfov_deg)


def _rig_cameras(rig: str, width: int | None, height: int | None, hfov_deg: float) -> tuple:
    """The cameras of rig preset ``rig`` (:mod:`asdflow_gt.render.scene.rigs`) at ``width`` x ``height`` (None: the preset's own)."""
    if rig == "paper":
        return default_rig(width or 480, height or 270, hfov_deg)
    size = (width, height) if width and height else None
    return preset_cameras(rig, size)


class _Ids:
    def __init__(self):
        self.n = 0

    def __call__(self) -> int:
        self.n += 1
        return self.n


def _r(x, nd: int = 3) -> float:
    """Round generated numbers so that scene files stay short and readable."""
    return round(float(x), nd)


def _mover(ids, cls, shape, material, xyz, yaw, speed, t1, t0=0.0, motion="articulated") -> SceneObject:
    traj = Trajectory.constant(tuple(_r(v) for v in xyz), _r(yaw, 2), _r(speed, 2), t0, t1)
    traj = Trajectory(tuple(Waypoint(w.t, tuple(_r(v, 4) for v in w.xyz), w.yaw_deg) for w in traj.waypoints))
    return SceneObject(ids(), cls, shape, traj, material, motion)


def _ground(rng, x0: float, x1: float, road_gaps=(), walk_gaps=()) -> list:
    """The road from ``x0`` to ``x1`` (street frame) and both sidewalks, without ``road_gaps`` and
    ``walk_gaps`` ``[(a, b), ...]`` (where a cross street meets this one)."""
    bg = []
    road_seed = int(rng.integers(8))
    for a, b in _pieces(x0, x1, road_gaps):
        bg.append(StaticItem("road", Shape("slab", (_r(b - a), ROAD_WIDTH_M, 0.3)),
                             Material("road", (1.0, 1.0, 1.0), road_seed, (ROAD_TILE_M, ROAD_WIDTH_M),
                                      (0.0, 0.5)), (_r((a + b) / 2), 0.0, 0.0)))
    for side in (-1, 1):
        y = side * (HALF_ROAD + SIDEWALK_M / 2)
        walk_seed = int(rng.integers(8))
        for a, b in _pieces(x0, x1, walk_gaps):
            bg.append(StaticItem("sidewalk", Shape("slab", (_r(b - a), SIDEWALK_M, 0.3)),
                                 Material("sidewalk", (1.0, 1.0, 1.0), walk_seed), (_r((a + b) / 2), y, CURB_M)))
    return bg


def _pieces(x0: float, x1: float, gaps) -> list:
    """``[x0, x1]`` without the intervals ``gaps``, as ``[(a, b), ...]`` (pieces shorter than 0.5 m dropped)."""
    out, a = [], x0
    for g0, g1 in sorted(gaps):
        if g0 > a:
            out.append((a, min(g0, x1)))
        a = max(a, g1)
    if a < x1:
        out.append((a, x1))
    return [(p, q) for p, q in out if q - p > 0.5]


def _free(x: float, length: float, gaps, margin: float = 0.0) -> bool:
    return all(x + length + margin <= g0 or x - margin >= g1 for g0, g1 in gaps)


def _buildings(rng, x0: float, x1: float, gaps, district: dict, detail=None) -> list:
    """Rows of buildings along both sides (set back by the district's front yards), with gaps;
    walls in some gaps; none in ``gaps``. With ``detail`` (a generator of its own, so that the
    draws of ``rng`` stay those of a town without it) each building is a ``townhouse`` or, in
    the city, mostly a ``storefront`` (facade relief), its front to the street, and some carry
    stacks of balconies (:func:`_balcony_stacks`); without it, plain ``building`` boxes."""
    bg = []
    for side in (-1, 1):
        x = x0
        while x < x1:
            gap = _r(rng.choice([0.0, 0.0, 2.0, 4.0, 6.0]) * district["spacing"], 1)
            setback = _r(rng.uniform(*district["setback"]), 1)
            if gap > 0:
                if rng.random() < 0.6:
                    h = _r(rng.uniform(1.2, 2.6), 2)
                    if _free(x, gap, gaps):
                        bg.append(StaticItem("wall", Shape("box", (gap, 0.3, h + 0.2)),
                                             Material(str(rng.choice(["brick", "concrete"])), (1.0, 1.0, 1.0),
                                                      int(rng.integers(8))),
                                             (_r(x + gap / 2), _r(side * (HALF_ROAD + SIDEWALK_M + 0.4 + setback)),
                                              _r(h / 2 - 0.1))))
                x += gap
            length_b = _r(rng.uniform(8.0, 24.0), 1)
            depth_b = _r(rng.uniform(8.0, 16.0), 1)
            height_b = _r(rng.uniform(*district["height"]), 1)
            tint = tuple(_r(v, 2) for v in rng.uniform(0.75, 1.0, 3))
            seed_b = int(rng.integers(8))
            if _free(x, length_b, gaps) and rng.random() < district["built"]:
                xyz = (_r(x + length_b / 2), _r(side * (HALF_ROAD + SIDEWALK_M + 0.2 + setback + depth_b / 2)), -0.2)
                if detail is None:
                    bg.append(StaticItem("building", Shape("building", (length_b, depth_b, height_b)),
                                         Material("facade", tint, seed_b, (4.0, 3.5)), xyz))
                else:
                    bg.append(_relief_building(detail, (length_b, depth_b, height_b), tint, seed_b, xyz, side,
                                               district))
            x += length_b
    return bg


def _relief_building(detail, size, tint, seed_b: int, xyz, side: int, district: dict) -> StaticItem:
    """A building with facade relief (shape ``townhouse`` or ``storefront``, its -y front turned
    to the street): storey height and window reveal depth drawn from ``detail``."""
    shop = district["shops"] > 0 and detail.random() < district["shops"]
    floor_h = _r(detail.uniform(3.4, 3.9) if shop else detail.uniform(2.8, 3.3), 2)
    reveal = _r(detail.uniform(0.12, 0.25), 2)
    wall = str(detail.choice(["plaster", "plaster", "brick"]))
    return StaticItem("building", Shape("storefront" if shop else "townhouse", (*size, floor_h, reveal)),
                      Material(wall, tint, seed_b, (2.0, 2.0) if wall == "plaster" else (1.0, 1.0)), xyz,
                      0.0 if side > 0 else 180.0)


def _balcony_stacks(detail, buildings, district: dict) -> list:
    """Balconies on some of the relief ``buildings`` (placed items): a stack from the first floor
    up in front of every other bay, 1 .. 1.5 m deep, placed in each building's own frame (so
    they sit on its wall wherever the building stands)."""
    out = []
    for b in buildings:
        if b.shape.kind not in ("townhouse", "storefront") or detail.random() >= district["balconies"]:
            continue
        l, w, h, floor_h, _ = b.shape.size
        n_b, bay, n_f = facade_bays(l, h, floor_h)
        if n_f < 2:
            continue
        depth = _r(detail.uniform(1.0, 1.5), 2)
        first = int(detail.integers(2))
        seed = int(detail.integers(8))
        for k in range(first, n_b, 2):
            local = (-l / 2 + (k + 0.5) * bay, -w / 2, floor_h)
            out.append(_attached(b, local, Shape("balconies", (_r(bay - 0.5, 2), depth, floor_h, n_f - 1)),
                                 Material("concrete", (0.9, 0.9, 0.88), seed)))
    return out


def _attached(parent: StaticItem, local, shape: Shape, material: Material) -> StaticItem:
    """A building item at ``local`` (metres) in ``parent``'s frame, turned as it is."""
    c, s = np.cos(np.deg2rad(parent.yaw_deg)), np.sin(np.deg2rad(parent.yaw_deg))
    x, y, z = parent.xyz
    return StaticItem("building", shape, material,
                      (_r(x + c * local[0] - s * local[1], 4), _r(y + s * local[0] + c * local[1], 4), _r(z + local[2])),
                      parent.yaw_deg)


def _street_furniture(rng, x0: float, x1: float, gaps, district: dict) -> list:
    """Street lights, trees and signs on both sidewalks, near the curb (none in ``gaps``), and
    trees in the front yards of the district."""
    bg = []
    y_curb = HALF_ROAD + 0.6
    for side in (-1, 1):
        for x in np.arange(x0 + 5, x1, 25.0) + rng.uniform(-2, 2):
            if _free(x, 0.0, gaps, 1.0):
                bg.append(StaticItem("pole", Shape("pole", (7.0,)), Material("metal", (0.7, 0.7, 0.72)),
                                     (_r(x), side * y_curb, CURB_M)))
                bg.append(StaticItem("pole", Shape("box", (0.5, 0.25, 0.12)), Material("plain", (0.95, 0.9, 0.7)),
                                     (_r(x), side * (y_curb - 0.3), CURB_M + 6.9)))
        x = x0 + rng.uniform(5, 15)
        while x < x1:
            trunk = _r(rng.uniform(1.8, 3.0), 2)
            crown = _r(rng.uniform(1.1, 2.0), 2)
            seed_t = int(rng.integers(8))
            if _free(x, 0.0, gaps, 2.0):
                bg.append(StaticItem("vegetation", Shape("tree", (trunk, crown)),
                                     Material("foliage", (1.0, 1.0, 1.0), seed_t),
                                     (_r(x), _r(side * (y_curb + 0.3)), CURB_M)))
            x += rng.uniform(9.0, 22.0) / district["trees"]
        for x in np.arange(x0 + 17, x1, 40.0) + rng.uniform(-3, 3):
            sign_seed = int(rng.integers(3))
            if _free(x, 0.0, gaps, 1.0):
                bg.append(StaticItem("pole", Shape("pole", (2.9,)), Material("metal", (0.6, 0.6, 0.62)),
                                     (_r(x), side * (y_curb + 1.2), CURB_M)))
                bg.append(StaticItem("traffic sign", Shape("box", (0.05, 0.7, 0.7)), Material("sign", (1, 1, 1),
                                     sign_seed, (0.7, 0.7), (0.5, 0.5)),
                                     (_r(x + 0.06 * side), side * (y_curb + 1.2), CURB_M + 2.5), 0.0))
        if district["setback"][1] > 3.0:       # front yards: bushes (mostly) and trees between sidewalk and houses
            x = x0 + rng.uniform(0, 8)
            while x < x1:
                y = side * (HALF_ROAD + SIDEWALK_M + rng.uniform(1.0, district["setback"][0] + 1.5))
                bush = rng.random() < 0.75
                trunk = _r(rng.uniform(0.05, 0.4) if bush else rng.uniform(1.8, 3.5), 2)
                crown = _r(rng.uniform(0.5, 1.2) if bush else rng.uniform(1.2, 2.6), 2)
                seed_t = int(rng.integers(8))
                if _free(x, 0.0, gaps, 3.0):
                    bg.append(StaticItem("vegetation", Shape("tree", (trunk, crown)),
                                         Material("foliage", (1.0, 1.0, 1.0), seed_t), (_r(x), _r(y), 0.0)))
                x += rng.uniform(4.0, 14.0) / district["trees"]
    return bg


def _curb_furniture(detail, x0: float, x1: float, gaps, district: dict, taken) -> list:
    """Benches, bollards and planters in the curb strip of both sidewalks (between the curb and
    where people walk), clear of ``gaps`` and of the street lights, trees and sign poles at
    ``taken`` (street-frame x of each side: {side: [x, ...]}), and hedges along the front yards'
    edge where the district has front yards."""
    bg = []
    for side in (-1, 1):
        used = list(taken.get(side, []))
        x = x0 + detail.uniform(2.0, 10.0)
        while x < x1:
            kind = str(detail.choice(["bench", "bollards", "planter"], p=district["furniture"]))
            seed = int(detail.integers(8))
            length = 1.8 if kind == "bench" else (2.4 if kind == "bollards" else 1.2)
            if _free(x, length, gaps, 2.0) and all(abs(u - (x + length / 2)) > length / 2 + 1.2 for u in used):
                xc = x + length / 2
                if kind == "bench":
                    bg.append(StaticItem("fence", Shape("bench", (1.8,)), Material("paint", (0.45, 0.3, 0.18), seed),
                                         (_r(xc), _r(side * (HALF_ROAD + 0.6)), CURB_M), 0.0 if side > 0 else 180.0))
                elif kind == "bollards":
                    for k in range(4):
                        bg.append(StaticItem("pole", Shape("bollard", (0.9,)), Material("metal", (0.25, 0.25, 0.27)),
                                             (_r(x + 0.3 + 0.6 * k), _r(side * (HALF_ROAD + 0.35)), CURB_M)))
                else:
                    bg.append(StaticItem("vegetation", Shape("planter", (1.2, 0.8, 0.5)),
                                         Material("concrete", (0.8, 0.8, 0.78), seed),
                                         (_r(xc), _r(side * (HALF_ROAD + 0.65)), CURB_M)))
                used.append(xc)
            x += length + detail.uniform(6.0, 18.0) / district["furniture_density"]
        if district["setback"][0] >= 3.0:       # hedges along the front yards' edge, with openings
            x = x0 + detail.uniform(0.0, 4.0)
            while x < x1:
                length = _r(detail.uniform(4.0, 12.0), 1)
                height = _r(detail.uniform(0.8, 1.5), 2)
                width = _r(detail.uniform(0.6, 0.9), 2)
                if _free(x, length, gaps, 3.0):
                    bg.append(StaticItem("vegetation", Shape("hedge", (length, width, height)),
                                         Material("foliage", (0.85, 0.95, 0.8), int(detail.integers(8))),
                                         (_r(x + length / 2), _r(side * (HALF_ROAD + SIDEWALK_M + 0.2 + width / 2)), 0.0)))
                x += length + detail.uniform(1.5, 8.0)
    return bg


def _parked_bicycles(detail, ids, x0: float, x1: float, gaps, t1: float, district: dict, taken) -> list:
    """Groups of two to four bicycles parked side by side in the curb strip (standing
    participants, rigid), clear of ``gaps`` and of the street furniture at ``taken``."""
    objects = []
    for side in (-1, 1):
        used = list(taken.get(side, []))
        x = x0 + detail.uniform(0.0, 20.0)
        while x < x1:
            n = int(detail.integers(2, 5))
            span = 0.7 * (n - 1)
            paints = [_paint(detail) for _ in range(n)]
            if _free(x, span, gaps, 3.0) and all(abs(u - (x + span / 2)) > span / 2 + 1.6 for u in used):
                for k in range(n):
                    # across the strip, front wheel to the curb, handlebars 0.7 m apart
                    objects.append(_mover(ids, "bicycle", Shape("bicycle", (1.75, 1.05)), paints[k],
                                          (x + 0.7 * k, side * (HALF_ROAD + 1.0), CURB_M),
                                          -90.0 * side + detail.uniform(-6, 6), 0.0, t1, motion="rigid"))
                used.append(x + span / 2)
            x += span + detail.uniform(15.0, 45.0) / district["bicycles"]
    return objects


def _curb_x(items) -> dict:
    """{side: [street-frame x, ...]} of the ``items`` standing in a curb strip (street frame)."""
    out: dict = {-1: [], 1: []}
    for it in items:
        if abs(it.xyz[1]) <= HALF_ROAD + 2.0:
            out[1 if it.xyz[1] > 0 else -1].append(float(it.xyz[0]))
    return out


def _crossing(x_cw: float) -> list:
    """The zebra crossing at ``x_cw`` and a traffic light on each side (no random draws)."""
    items = [StaticItem("road", Shape("plane", (4.0, 2 * HALF_ROAD - 0.2)),
                        Material("crosswalk", (1, 1, 1), 0, (1.0, 1.0)), (x_cw, 0.0, 0.005))]
    for side in (-1, 1):
        items.append(StaticItem("pole", Shape("pole", (3.4,)), Material("metal", (0.3, 0.3, 0.3)),
                                (_r(x_cw - side * 3.0), side * (HALF_ROAD + 0.4), CURB_M)))
        items.append(StaticItem("traffic light", Shape("box", (0.3, 0.3, 0.9)),
                                Material("plain", (0.15, 0.15, 0.12)),
                                (_r(x_cw - side * 3.0), side * (HALF_ROAD + 0.4), CURB_M + 3.4 + 0.45)))
    return items


def _vehicle(rng, kind: str) -> Shape:
    if kind == "car":
        return Shape("car", (_r(rng.uniform(4.0, 4.9), 2), _r(rng.uniform(1.7, 1.95), 2),
                             _r(rng.uniform(1.38, 1.65), 2)))
    if kind == "truck":
        return Shape("truck", (_r(rng.uniform(6.5, 9.0), 2), 2.45, _r(rng.uniform(3.0, 3.6), 2)))
    return Shape("bus", (_r(rng.uniform(10.5, 12.0), 2), 2.55, 3.1))


def _paint(rng) -> Material:
    return Material("paint", PAINT[int(rng.integers(len(PAINT)))], int(rng.integers(8)))


def _person_material(rng) -> Material:
    return Material("cloth", SHIRTS[int(rng.integers(len(SHIRTS)))], int(rng.integers(8)))


def _moving_traffic(rng, ids, x0: float, x1: float, t1: float, density: float, heavy: float) -> list:
    """Cars, trucks and buses in every lane of a street (street frame), one speed per lane, so
    vehicles of a lane never collide."""
    objects = []
    for lanes, yaw in ((LANES_FORWARD, 0.0), (LANES_BACKWARD, 180.0)):
        for lane in lanes:
            speed = _r(rng.uniform(5.0, 13.0), 2)
            x = x0 + rng.uniform(0, 10)
            while x < x1 - 10:
                kind = "car" if rng.random() >= heavy else str(rng.choice(["truck", "bus"]))
                shape = _vehicle(rng, kind)
                length = shape.size[0]
                if rng.random() < 0.75 * density:
                    objects.append(_mover(ids, kind, shape, _paint(rng), (x + length / 2, lane, 0.0), yaw, speed, t1))
                x += length + rng.uniform(8.0, 30.0) / max(density, 0.1)
    return objects


def _parked_cars(rng, ids, x0: float, x1: float, gaps, t1: float, density: float) -> list:
    """Rows of parked cars (a few trucks) on both sides, facing their side's traffic, none in ``gaps``."""
    objects = []
    for side, yaw in ((-1, 0.0), (1, 180.0)):
        x = x0 + rng.uniform(0, 4)
        while x < x1:
            shape = _vehicle(rng, "car" if rng.random() < 0.92 else "truck")
            if _free(x, shape.size[0], gaps) and rng.random() < 0.8 * min(density, 1.0):
                y = side * (PARKING_Y + rng.uniform(-0.15, 0.15))
                objects.append(_mover(ids, "car" if shape.kind == "car" else "truck", shape, _paint(rng),
                                      (x + shape.size[0] / 2, y, 0.0), yaw + rng.uniform(-3, 3), 0.0, t1))
            x += shape.size[0] + rng.uniform(0.8, 3.0)
    return objects


def _queue(rng, ids, x_stop: float, lanes, t1: float) -> list:
    """Cars waiting at a red light: standing in ``lanes`` behind the stop line ``x_stop`` (street
    frame, traffic heading +x)."""
    objects = []
    for lane in lanes:
        x = x_stop
        for _ in range(int(rng.integers(0, 4))):
            shape = _vehicle(rng, "car")
            x -= shape.size[0] + rng.uniform(1.5, 3.0)
            objects.append(_mover(ids, "car", shape, _paint(rng), (x + shape.size[0] / 2, lane, 0.0), 0.0, 0.0, t1))
    return objects


def _sidewalk_pedestrians(rng, ids, x0: float, x1: float, t1: float, density: float) -> list:
    """People walking (or standing) along both sidewalks."""
    objects = []
    n = int(round(14 * density * (x1 - x0) / 140.0))
    for side in (-1, 1):
        for _ in range(n):
            x = rng.uniform(x0, x1)
            y = side * rng.uniform(HALF_ROAD + 1.2, HALF_ROAD + SIDEWALK_M - 0.4)
            yaw = float(rng.choice([0.0, 180.0])) + rng.uniform(-8, 8)
            speed = rng.uniform(0.0, 1.7) if rng.random() < 0.85 else 0.0
            objects.append(_mover(ids, "person", Shape("person", (_r(rng.uniform(1.5, 1.95), 2),)),
                                  _person_material(rng), (x, y, CURB_M), yaw, speed, t1))
    return objects


def _crossing_pedestrians(rng, ids, x_cw: float | None, x0: float, x1: float, t1: float, density: float) -> list:
    """People crossing the road: at the zebra ``x_cw`` (None: no one there) and jaywalking."""
    objects = []
    for k in range(int(round(5 * density))):
        at_zebra = k < 3
        x = x_cw + rng.uniform(-1.5, 1.5) if at_zebra and x_cw is not None else rng.uniform(x0, x1)
        side = float(rng.choice([-1.0, 1.0]))
        y = side * rng.uniform(1.0, HALF_ROAD + 0.5)
        z = CURB_M if abs(y) > HALF_ROAD else 0.0
        speed = rng.uniform(1.0, 1.6)
        yaw = (-90.0 if side > 0 else 90.0) + rng.uniform(-10, 10)
        objects.append(_mover(ids, "person", Shape("person", (_r(rng.uniform(1.5, 1.95), 2),)),
                              _person_material(rng), (x, y, z), yaw, speed, t1))
    return objects


def _riders(rng, ids, x0: float, x1: float, t1: float) -> list:
    """Cyclists near the right edge of the outer lanes, a motorcyclist in the opposite lane (rider
    and vehicle are separate instances moving together)."""
    objects = []
    riders = [("bicycle", LANES_FORWARD[0] - 1.1, 0.0), ("bicycle", LANES_BACKWARD[0] + 1.1, 180.0),
              ("motorcycle", LANES_BACKWARD[-1], 180.0)]
    for vehicle_kind, y, yaw in riders:
        x = rng.uniform(x0, x1)
        speed = rng.uniform(3.5, 6.0) if vehicle_kind == "bicycle" else rng.uniform(8.0, 12.0)
        length = 1.75 if vehicle_kind == "bicycle" else 2.1
        vshape = Shape(vehicle_kind, (length, 1.05 if vehicle_kind == "bicycle" else 1.15))
        objects.append(_mover(ids, "rider", Shape("rider", (_r(rng.uniform(1.6, 1.9), 2),)),
                              _person_material(rng), (x, y, 0.0), yaw, speed, t1,
                              motion="articulated" if vehicle_kind == "bicycle" else "rigid"))
        objects.append(_mover(ids, vehicle_kind, vshape, _paint(rng), (x, y, 0.0), yaw, speed, t1))
    return objects


# -- the street frame of the cross street, the ego's drive, conflicts ------------------------------

def _to_world(origin_x: float, street_yaw: float):
    """``(x, y, z, yaw) -> world`` for a street whose frame is turned by ``street_yaw`` (0 or 90
    degrees) about (origin_x, 0): the main street (0) is the world frame, the cross street's +x is
    world +y."""
    c, s = np.cos(np.deg2rad(street_yaw)), np.sin(np.deg2rad(street_yaw))

    def f(xyz, yaw):
        x, y, z = xyz
        return (_r(origin_x + c * x - s * y, 4), _r(s * x + c * y, 4), z), _r(yaw + street_yaw, 2)
    return f


def _place_item(item: StaticItem, f) -> StaticItem:
    xyz, yaw = f(item.xyz, item.yaw_deg)
    return dataclasses.replace(item, xyz=xyz, yaw_deg=yaw)


def _place_object(ob: SceneObject, f) -> SceneObject:
    wps = []
    for w in ob.trajectory.waypoints:
        xyz, yaw = f(w.xyz, w.yaw_deg)
        wps.append(Waypoint(w.t, xyz, yaw))
    return dataclasses.replace(ob, trajectory=Trajectory(tuple(wps)))


#: the main street's approach to the crossing curves in this share of towns, with a radius
#: drawn from this range (m), ending this far before the crossing's sidewalks (m)
CURVE_SHARE, CURVE_RADIUS_M, CURVE_END_M = 0.5, (80.0, 300.0), 15.0


def _curve(seed: int, x_int: float, curve: bool | None) -> Bend | None:
    """The bend of the main street's approach (:class:`asdflow_gt.render.scene.Bend`; None: straight), drawn from its
    own generator ``default_rng((seed, 19))`` (the town's other draws are those of a town without
    it): in :data:`CURVE_SHARE` of towns (``curve`` True / False: always / never) the street before
    ``x_int - (HALF_ROAD + SIDEWALK_M) - CURVE_END_M`` is an arc curving left or right."""
    r = np.random.default_rng((int(seed), 19))
    drawn, radius, side = r.random() < CURVE_SHARE, _r(r.uniform(*CURVE_RADIUS_M), 1), float(r.choice([-1.0, 1.0]))
    if not (drawn if curve is None else curve):
        return None
    return Bend(_r(x_int - HALF_ROAD - SIDEWALK_M - CURVE_END_M, 2), radius, side)


def _bent(thing, bend: Bend, times):
    """A thing of the main street (a static item or an object, laid out in its straight frame)
    on the bent street: roads and sidewalks bend (``StaticItem.bend``), other items move to the
    warped place and heading, moving objects too at every frame time (their waypoints, one per
    frame; an object that keeps still keeps its waypoints).
    Things wholly at or after ``bend.x_end`` are returned as they are."""
    if isinstance(thing, StaticItem):
        if thing.class_name in ("road", "sidewalk") and thing.shape.kind in ("slab", "box"):
            reach = abs(thing.shape.size[0] * np.cos(np.deg2rad(thing.yaw_deg))) / 2 + \
                abs(thing.shape.size[1] * np.sin(np.deg2rad(thing.yaw_deg))) / 2
            return dataclasses.replace(thing, bend=bend.to_tuple()) if thing.xyz[0] - reach < bend.x_end else thing
        if thing.xyz[0] >= bend.x_end:
            return thing
        xyz, yaw = bend.place(thing.xyz, thing.yaw_deg)
        return dataclasses.replace(thing, xyz=tuple(_r(v, 4) for v in xyz), yaw_deg=_r(yaw, 3))
    traj = thing.trajectory
    t0, t1 = traj.waypoints[0].t, traj.waypoints[-1].t
    still = len({(w.xyz, w.yaw_deg) for w in traj.waypoints}) == 1      # parked, standing: its own waypoints
    ts = [w.t for w in traj.waypoints] if still else sorted({float(t) for t in times if t0 <= t <= t1} | {t0, t1})
    if all(traj.pose(t)[0, 3] >= bend.x_end for t in ts) and all(w.xyz[0] >= bend.x_end for w in traj.waypoints):
        return thing
    wps = []
    for t in ts:
        pose = traj.pose(t)
        yaw = float(np.degrees(np.arctan2(pose[1, 0], pose[0, 0])))
        xyz, yaw = bend.place(pose[:3, 3], yaw)
        wps.append(Waypoint(t, tuple(_r(v, 4) for v in xyz), _r(yaw, 3)))
    return dataclasses.replace(thing, trajectory=Trajectory(tuple(wps)))


def _inside(xy: np.ndarray, box) -> np.ndarray:
    x0, y0, x1, y1 = box
    return (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)


def _positions(ob: SceneObject, times) -> np.ndarray:
    return np.array([ob.trajectory.pose(t)[:2, 3] for t in times])


def _keep(ob: SceneObject, times, ego_xy: np.ndarray, boxes, clearance: float) -> bool:
    """False where ``ob`` comes within ``clearance`` of the ego car or enters one of ``boxes`` at a frame."""
    xy = _positions(ob, times)
    if np.min(np.linalg.norm(xy - ego_xy, axis=1)) < clearance + ob.shape.size[0] / 2:
        return False
    return not any(_inside(xy, b).any() for b in boxes)


def _ego_drive(rng, kind: str, x_int: float, t1: float, frame_rate_hz: float):
    """The ego's drive (:func:`.drive.manoeuvre`) at the crossing ``x_int`` and the start of the
    rendered window within it (``t_off``), chosen so that the window lies in the town."""
    x_stop = x_int - HALF_ROAD - 5.5
    if kind == "cruise":
        start_x = float(rng.uniform(-25.0, 10.0))
        change = None
        if rng.random() < 0.5:      # a lane change to the outer lane on the way, over 30 .. 60 m
            change = (LANES_FORWARD[0] - LANES_FORWARD[-1], float(rng.uniform(5.0, 60.0)), float(rng.uniform(30.0, 60.0)))
        drive = manoeuvre(rng, kind, start=(start_x, LANES_FORWARD[-1]), event_s=0.0, lane_change=change)
        s_max = x_int + 45.0 - start_x
    elif kind == "stop":
        event = float(rng.uniform(15.0, 45.0))
        drive = manoeuvre(rng, kind, start=(x_stop - event, LANES_FORWARD[-1]), event_s=event)
        s_max = event + 60.0
    else:
        left = kind == "left"
        y0 = LANES_FORWARD[-1] if left else LANES_FORWARD[0]
        x_end = x_int + (abs(LANES_FORWARD[-1]) if left else -abs(LANES_BACKWARD[0]))
        radius = x_end - (x_int - HALF_ROAD)
        event = float(rng.uniform(15.0, 45.0))
        drive = manoeuvre(rng, kind, start=(x_int - HALF_ROAD - event, y0), event_s=event, radius_m=radius)
        s_max = event + drive.path.arc_m + 55.0
    total = drive.speed.duration + 1.0
    offsets = np.arange(0.0, max(total - t1, 0.0) + 1e-9, 1.0 / frame_rate_hz)
    s_end, _, _ = drive.speed.state(offsets + t1)
    ok = offsets[s_end <= s_max]
    t_off = float(ok[int(rng.integers(ok.size))]) if ok.size else 0.0
    return drive, round(t_off, 6)


def _ego_trajectory(rng, drive, t_off: float, n_frames: int, frame_rate_hz: float) -> Trajectory:
    """Waypoints of the ego car at every frame time (exact there): position and heading on the
    path, pitch and roll of its body (:func:`.drive.body_angles`)."""
    t = np.arange(n_frames) / frame_rate_hz
    s, _, _ = drive.speed.state(t_off + t)
    x, y, yaw, _ = drive.path.pose(s)
    pitch, roll = body_angles(drive, t_off + t, rng)
    return Trajectory(tuple(Waypoint(float(ti), (_r(xi, 4), _r(yi, 4), 0.0), _r(h, 3), _r(p, 4), _r(q, 4))
                            for ti, xi, yi, h, p, q in zip(t, x, y, yaw, pitch, roll)))


def _lead_car(rng, ids, drive, t_off: float, n_frames: int, frame_rate_hz: float, gap: float) -> SceneObject:
    """A car ``gap`` metres ahead of the ego on its path, driving as it does."""
    t = np.arange(n_frames) / frame_rate_hz
    s, _, _ = drive.speed.state(t_off + t)
    x, y, yaw, _ = drive.path.pose(s + gap)
    traj = Trajectory(tuple(Waypoint(float(ti), (_r(xi, 4), _r(yi, 4), 0.0), _r(h, 3))
                            for ti, xi, yi, h in zip(t, x, y, yaw)))
    return SceneObject(ids(), "car", _vehicle(rng, "car"), traj, _paint(rng), "articulated")


#: weather -> its share of sequences
WEATHER = {"clear": 0.45, "dusk": 0.15, "overcast": 0.25, "fog": 0.15}


def _weather(rng) -> Lighting:
    """Time of day and weather: the sun's position (azimuth and elevation), colour and strength,
    the sky, ambient light, shadows (clear and dusk) and fog from depth."""
    kind = str(rng.choice(list(WEATHER), p=list(WEATHER.values())))
    azimuth = np.deg2rad(rng.uniform(0.0, 360.0))
    elevation = np.deg2rad(rng.uniform(4.0, 12.0) if kind == "dusk" else rng.uniform(20.0, 65.0))
    sun = tuple(_r(v) for v in (np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                                np.sin(elevation)))
    if kind == "clear":
        return Lighting(sun, _r(rng.uniform(2.6, 3.4), 2), _r(rng.uniform(0.3, 0.4), 2), (0.62, 0.75, 0.92),
                        shadows=1)
    if kind == "dusk":
        return Lighting(sun, _r(rng.uniform(2.0, 2.8), 2), 0.18, (0.85, 0.6, 0.45), (1.0, 0.62, 0.35), shadows=1,
                        fog_density=0.004, fog_color=(0.8, 0.6, 0.5))
    if kind == "overcast":
        return Lighting(sun, _r(rng.uniform(0.6, 1.0), 2), _r(rng.uniform(0.6, 0.75), 2), (0.72, 0.74, 0.77),
                        fog_density=_r(rng.uniform(0.0, 0.006), 4), fog_color=(0.72, 0.74, 0.77))
    return Lighting(sun, _r(rng.uniform(0.5, 0.9), 2), 0.7, (0.78, 0.79, 0.8),
                    fog_density=_r(rng.uniform(0.008, 0.02), 4), fog_color=(0.78, 0.79, 0.8))


#: the kinds of street (KITTI's own categories are city, residential and road): building setback
#: (front yards, m), heights (m), gaps between buildings (x), the share of building plots built on,
#: trees (x density), the share of trucks and buses in moving traffic; and for the detail: the
#: share of storefronts among the buildings and of buildings with balconies, the shares of benches,
#: bollards and planters in the curb strips and how densely they stand (x), parked bicycles (x density)
DISTRICTS = {"city": {"setback": (0.0, 0.5), "height": (6.0, 24.0), "spacing": 1.0, "built": 1.0, "trees": 1.0,
                      "heavy": 0.25, "shops": 0.8, "balconies": 0.35, "furniture": (0.3, 0.4, 0.3),
                      "furniture_density": 1.5, "bicycles": 1.5},
             "residential": {"setback": (4.0, 12.0), "height": (5.0, 10.0), "spacing": 1.6, "built": 0.8,
                             "trees": 1.6, "heavy": 0.1, "shops": 0.0, "balconies": 0.4, "furniture": (0.4, 0.3, 0.3),
                             "furniture_density": 0.6, "bicycles": 0.8},
             "road": {"setback": (6.0, 25.0), "height": (4.0, 8.0), "spacing": 3.0, "built": 0.25, "trees": 1.5,
                      "heavy": 0.12, "shops": 0.0, "balconies": 0.25, "furniture": (0.3, 0.5, 0.2),
                      "furniture_density": 0.4, "bicycles": 0.4}}


def _check_town_args(*, density, curve, manoeuvre_kind, hfov_deg, frame_rate_hz, camera_model) -> None:
    """ValueError naming the argument for a value :func:`town_scene` cannot use."""

    def number(name, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ValueError(f"{name}: expected a number, got {v!r}")
    number("density", density)
    if density < 0:
        raise ValueError(f"density: must be >= 0, got {density!r}")
    number("hfov_deg", hfov_deg)
    if not 0 < hfov_deg < 180:
        raise ValueError(f"hfov_deg: must be in (0, 180), got {hfov_deg!r}")
    number("frame_rate_hz", frame_rate_hz)
    if frame_rate_hz <= 0:
        raise ValueError(f"frame_rate_hz: must be > 0, got {frame_rate_hz!r}")
    if curve not in (None, True, False):
        raise ValueError(f"curve: expected true, false or null (drawn), got {curve!r}")
    if manoeuvre_kind is not None and manoeuvre_kind not in MANOEUVRES:
        raise ValueError(f"manoeuvre_kind: expected one of {', '.join(MANOEUVRES)} or null (drawn), "
                         f"got {manoeuvre_kind!r}")
    if camera_model is not None and not isinstance(camera_model, dict):
        raise ValueError(f"camera_model: expected a mapping of exposure_ev, vignetting, noise, got {camera_model!r}")


def town_scene(seed: int = 0, *, n_frames: int = 10, frame_rate_hz: float = 10.0, width: int | None = None,
               height: int | None = None, hfov_deg: float = 90.0, density: float = 0.7,
               rig: str = "paper", manoeuvre_kind: str | None = None, camera_model: dict | None = None,
               curve: bool | None = None, detail: bool = True) -> Scene:
    """The town of ``seed`` (see the module docstring); ``density`` scales the traffic.
    ``rig`` names a rig preset (:mod:`asdflow_gt.render.scene.rigs`); ``width`` x ``height`` resize its cameras (default:
    480x270 for ``paper``, the preset's own size otherwise); ``hfov_deg`` is the ``paper`` rig's.
    ``manoeuvre_kind`` forces the ego's manoeuvre (:data:`.drive.MANOEUVRES`; default: drawn).
    ``camera_model`` sets every camera's RGB camera model (:mod:`asdflow_gt.render.finish`; default: none).
    ``curve`` forces (True) or forbids (False) the curve of the main street's approach (default:
    drawn, :func:`_curve`). ``detail`` (default True): facade relief (``townhouse`` and
    ``storefront`` buildings, balconies), curb furniture (benches, bollards, planters), hedges and
    parked bicycles; False gives the town of the same seed as it was before they existed (plain
    ``building`` boxes, none of the rest).

    The steps below draw from one generator in a fixed order; reordering them changes every scene.
    The curve draws from a second one, so a town without it is the town of the same seed before
    curves existed; the detail from two more (one per street), likewise."""
    _check_town_args(density=density, curve=curve, manoeuvre_kind=manoeuvre_kind, hfov_deg=hfov_deg,
                     frame_rate_hz=frame_rate_hz, camera_model=camera_model)
    rng = np.random.default_rng(int(seed))
    t1 = (n_frames - 1) / frame_rate_hz
    times = np.arange(n_frames) / frame_rate_hz
    ids = _Ids()
    district = DISTRICTS[str(rng.choice(list(DISTRICTS)))]
    x_int = _r(rng.uniform(45.0, 70.0), 1)
    kind = str(rng.choice(["cruise", "cruise", "stop", "left", "right"])) if manoeuvre_kind is None \
        else manoeuvre_kind
    bend = _curve(seed, x_int, curve)
    drive, t_off = _ego_drive(rng, kind, x_int, t1, frame_rate_hz)
    if bend is not None:
        drive = dataclasses.replace(drive, path=BentPath(drive.path, bend))
    rig_traj = _ego_trajectory(rng, drive, t_off, n_frames, frame_rate_hz)
    ego_xy = np.array([w.xyz[:2] for w in rig_traj.waypoints])
    main_green = kind != "stop"
    box = (x_int - HALF_ROAD - 1.0, -HALF_ROAD - 1.0, x_int + HALF_ROAD + 1.0, HALF_ROAD + 1.0)
    walk = HALF_ROAD + SIDEWALK_M
    x_cw = _r(x_int - HALF_ROAD - 2.5, 2)
    # the main street (world frame) and the cross street (its +x = world +y) at x_int
    cross = _to_world(x_int, 90.0)
    main_gap = [(x_int - walk - 1.0, x_int + walk + 1.0)]
    cross_gap = [(-walk - 1.0, walk + 1.0)]
    # the main street's things are laid out straight, then bent with its approach (``curved``)
    curved = (lambda things: things) if bend is None else (lambda things: [_bent(t, bend, times) for t in things])
    background = curved(_ground(rng, X_MIN, X_MAX, (), [(x_int - HALF_ROAD, x_int + HALF_ROAD)]))
    background += [_place_item(b, cross) for b in _ground(rng, -120.0, 140.0, [(-HALF_ROAD, HALF_ROAD)],
                                                           [(-walk, walk)])]
    # facade relief and street furniture draw from generators of their own (one per street)
    details = (np.random.default_rng((int(seed), 23, 0)), np.random.default_rng((int(seed), 23, 1))) if detail \
        else (None, None)
    main_houses = curved(_buildings(rng, X_MIN, X_MAX, main_gap, district, details[0]))
    cross_houses = [_place_item(b, cross) for b in _buildings(rng, -120.0, 140.0, cross_gap, district, details[1])]
    background += main_houses + cross_houses
    main_furniture = _street_furniture(rng, X_MIN, X_MAX, main_gap, district)
    cross_furniture = _street_furniture(rng, -120.0, 140.0, cross_gap, district)
    background += curved(main_furniture)
    background += [_place_item(b, cross) for b in cross_furniture]
    if detail:
        background += _balcony_stacks(details[0], main_houses, district)
        background += _balcony_stacks(details[1], cross_houses, district)
        main_curb = _curb_furniture(details[0], X_MIN, X_MAX, main_gap, district, _curb_x(main_furniture))
        cross_curb = _curb_furniture(details[1], -120.0, 140.0, cross_gap, district, _curb_x(cross_furniture))
        background += curved(main_curb) + [_place_item(b, cross) for b in cross_curb]
    background.append(StaticItem("terrain", Shape("slab", (600.0, 600.0, 0.5)),
                                 Material("grass", (0.9, 0.95, 0.85), 0, (4.0, 4.0)), (50.0, 0.0, -0.05)))
    background += curved(_crossing(x_cw))
    # traffic: the red street's vehicles stay out of the crossing (a queue waits at its stop line)
    main = _moving_traffic(rng, ids, X_MIN, X_MAX, t1, density, district["heavy"])
    oncoming = {o.instance_id for o in main if o.trajectory.waypoints[0].yaw_deg == 180.0}
    main = curved(main)
    side = [_place_object(o, cross) for o in _moving_traffic(rng, ids, -120.0, 140.0, t1, density, district["heavy"])]
    if main_green:
        side = [o for o in side if _keep(o, times, ego_xy, [box], 6.0)]
        main = [o for o in main if _keep(o, times, ego_xy, [box] if kind == "left" and o.instance_id in oncoming
                                         else [], 6.0)]
        queue = [_place_object(o, cross) for o in _queue(rng, ids, -walk - 1.5, LANES_FORWARD, t1)]
        queue += [_place_object(o, _to_world(x_int, -90.0)) for o in _queue(rng, ids, -walk - 1.5, LANES_FORWARD, t1)]
    else:
        main = [o for o in main if _keep(o, times, ego_xy, [box], 6.0)]
        side = [o for o in side if _keep(o, times, ego_xy, [], 6.0)]
        queue = curved(_queue(rng, ids, x_cw - 2.5, LANES_FORWARD[:1], t1))
        queue += [_place_object(o, _to_world(x_int, 180.0)) for o in _queue(rng, ids, -walk - 1.5, LANES_FORWARD, t1)]
    queue = [o for o in queue if _keep(o, times, ego_xy, [], 4.0)]
    standing = [_positions(q, times[:1]) for q in queue]
    objects = [o for o in main + side if all(_keep(o, times, xy, [], 3.0) for xy in standing)] + queue
    parked = curved(_parked_cars(rng, ids, -40.0, 120.0, [(x_cw - 6.0, x_int + walk + 4.0)], t1, density))
    parked += [_place_object(o, cross) for o in _parked_cars(rng, ids, -90.0, 110.0, [(-walk - 4.0, walk + 4.0)],
                                                                 t1, density)]
    objects += [o for o in parked if _keep(o, times, ego_xy, [], 2.5)]
    people = curved(_sidewalk_pedestrians(rng, ids, -30.0, 110.0, t1, density))
    people += [_place_object(o, cross) for o in _sidewalk_pedestrians(rng, ids, -80.0, 100.0, t1, density)]
    people += curved(_crossing_pedestrians(rng, ids, None if main_green else x_cw, -20.0, x_int - walk, t1, density))
    people += curved(_riders(rng, ids, -10.0, 70.0, t1))
    objects += [o for o in people if _keep(o, times, ego_xy, [], 3.0)]
    if kind != "stop" and rng.random() < 0.5:       # a car ahead in the ego's lane, driving as it does
        lead = _lead_car(rng, ids, drive, t_off, n_frames, frame_rate_hz, float(rng.uniform(9.0, 25.0)))
        if all(_keep(lead, times, _positions(o, times), [], 1.0) for o in objects
               if o.class_name in ("car", "truck", "bus")):
            objects.append(lead)
    if detail:       # bicycles parked in the curb strips, clear of everything standing there
        bikes = curved(_parked_bicycles(details[0], ids, X_MIN, X_MAX, main_gap, t1, district,
                                        _curb_x(main_furniture + main_curb)))
        bikes += [_place_object(o, cross) for o in _parked_bicycles(details[1], ids, -120.0, 140.0, cross_gap, t1,
                                                                    district, _curb_x(cross_furniture + cross_curb))]
        objects += [o for o in bikes if _keep(o, times, ego_xy, [], 2.5)]
    lighting = _weather(rng)
    cams = tuple(dataclasses.replace(c, rgb_supersampling=2) for c in _rig_cameras(rig, width, height, hfov_deg))
    scene = Scene(name=f"town_{int(seed):04d}", rig=Rig(rig_traj, cams, None if rig == "paper" else rig),
                  background=tuple(background), objects=tuple(objects), frame_rate_hz=frame_rate_hz,
                  n_frames=n_frames, lighting=lighting, seed=int(seed))
    return scene.with_overrides(camera_model=camera_model) if camera_model else scene


def crossing_scene(*, width: int = 160, height: int = 90, n_frames: int = 3, frame_rate_hz: float = 10.0) -> Scene:
    """A small hand-placed crossing seen by a slowly driving camera, to show and test articulation: a
    person (id 1) walking across 6 m ahead, a cyclist (rider 2 on bicycle 3) and a car (4) crossing
    behind, the person in front of the cyclist in front of the car (three levels), ground and a
    wall. Deterministic, no seed."""
    t1 = (n_frames - 1) / frame_rate_hz
    rig = Rig(Trajectory((Waypoint(0.0, (0.0, 0.0, 0.0)), Waypoint(t1, (1.0 * t1, 0.0, 0.0), 1.0 * t1))),
              (CameraSpec("front", (0.0, 0.0, 1.3), 0.0, -4.0, 60.0, width, height),))
    background = (StaticItem("road", Shape("plane", (80.0, 40.0)), Material("asphalt", (0.5, 0.5, 0.5)), (20.0, 0.0, 0.0)),
                  StaticItem("building", Shape("building", (1.0, 40.0, 8.0)), Material("brick", (0.7, 0.5, 0.4)),
                             (30.0, 0.0, 0.0)))
    shirt, paint = Material("cloth", (0.8, 0.2, 0.2), 1), Material("paint", (0.1, 0.2, 0.6), 2)
    objects = (_mover(lambda: 1, "person", Shape("person", (1.8,)), shirt, (6.0, 0.45, 0.0), -90.0, 1.5, t1),
               _mover(lambda: 2, "rider", Shape("rider", (1.75,)), shirt, (9.0, 1.2, 0.0), -90.0, 5.0, t1),
               _mover(lambda: 3, "bicycle", Shape("bicycle", (1.75, 1.05)), paint, (9.0, 1.2, 0.0), -90.0, 5.0, t1),
               _mover(lambda: 4, "car", Shape("car", (4.4, 1.8, 1.5)), paint, (13.0, 2.5, 0.0), -90.0, 8.0, t1))
    return Scene(name="crossing_0000", rig=rig, background=background, objects=objects,
                 frame_rate_hz=frame_rate_hz, n_frames=n_frames)
