"""A procedural town street from a seed: the default scene of ``render-sequence``.

One straight street along world +x (x = -60 .. 160 m): a road of :data:`textures.ROAD_WIDTH_M`
(parking strips, two lanes each way, right-hand traffic: +x lanes at y < 0), raised sidewalks,
a zebra crossing ahead of the ego car, buildings, walls between them, street lights, signs, a
traffic light and trees on the sidewalks, grass around. Traffic: the ego car in the right inner
lane with a four-camera rig; moving cars, trucks and buses in both directions (one speed per lane,
so vehicles of a lane never collide); rows of parked cars on both sides; pedestrians walking
along both sidewalks and crossing at the zebra and elsewhere; cyclists and a motorcyclist (rider
and vehicle are separate instances moving together). Parked rows, pedestrians behind them and
traffic in several lanes make occlusion chains several levels deep in most frames.

Everything is drawn from ``numpy.random.default_rng(seed)`` in a fixed order: the same seed and
arguments give the same :class:`Scene`.
"""
from __future__ import annotations

import numpy as np

from .scene import (Lighting, Material, Rig, Scene, SceneObject, Shape, StaticItem,
                    Trajectory, Waypoint)
from .rigs import paper_cameras, preset_cameras
from .textures import LANE_M, N_LANES, PARKING_M, ROAD_TILE_M, ROAD_WIDTH_M

X_MIN, X_MAX = -60.0, 160.0
HALF_ROAD = ROAD_WIDTH_M / 2
SIDEWALK_M = 4.0
CURB_M = 0.15
#: lane centres (y), +x direction first (right-hand traffic)
LANES_FORWARD = tuple(-HALF_ROAD + PARKING_M + LANE_M * (k + 0.5) for k in range(N_LANES // 2))
LANES_BACKWARD = tuple(HALF_ROAD - PARKING_M - LANE_M * (k + 0.5) for k in range(N_LANES // 2))
PARKING_Y = HALF_ROAD - PARKING_M / 2

__all__ = ["HALF_ROAD", "LANES_BACKWARD", "LANES_FORWARD", "PARKING_Y", "SIDEWALK_M", "X_MAX", "X_MIN",
           "default_rig", "town_scene"]

PAINT = [(0.75, 0.1, 0.1), (0.1, 0.2, 0.6), (0.85, 0.85, 0.85), (0.1, 0.1, 0.1), (0.5, 0.5, 0.55),
         (0.2, 0.45, 0.25), (0.85, 0.6, 0.1), (0.45, 0.2, 0.5), (0.6, 0.75, 0.85), (0.35, 0.2, 0.1)]
SHIRTS = [(0.8, 0.2, 0.2), (0.2, 0.3, 0.7), (0.9, 0.9, 0.85), (0.15, 0.15, 0.15), (0.2, 0.6, 0.3),
          (0.9, 0.7, 0.2), (0.5, 0.3, 0.6), (0.3, 0.6, 0.8)]


def default_rig(width: int = 480, height: int = 270, hfov_deg: float = 90.0) -> tuple:
    """Front, back, left and right cameras at 1.6 m on the ego car (the ``paper`` rig preset)."""
    return paper_cameras(width, height, hfov_deg)


def _rig_cameras(rig: str, width: int | None, height: int | None, hfov_deg: float) -> tuple:
    """The cameras of rig preset ``rig`` (:mod:`.rigs`) at ``width`` x ``height`` (None: the preset's own)."""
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


def _mover(ids, cls, shape, material, xyz, yaw, speed, t1, t0=0.0) -> SceneObject:
    traj = Trajectory.constant(tuple(_r(v) for v in xyz), _r(yaw, 2), _r(speed, 2), t0, t1)
    traj = Trajectory(tuple(Waypoint(w.t, tuple(_r(v, 4) for v in w.xyz), w.yaw_deg) for w in traj.waypoints))
    return SceneObject(ids(), cls, shape, traj, material)


def _background(rng) -> list:
    """The static street (see the module doc) without the crossing: ground, buildings and walls,
    street furniture."""
    return _ground(rng) + _buildings(rng) + _street_furniture(rng)


def _ground(rng) -> list:
    """Grass, the road and both sidewalks."""
    bg = []
    length = X_MAX - X_MIN
    xc = (X_MIN + X_MAX) / 2
    bg.append(StaticItem("terrain", Shape("slab", (600.0, 600.0, 0.5)),
                         Material("grass", (0.9, 0.95, 0.85), 0, (4.0, 4.0)), (xc, 0.0, -0.05)))
    bg.append(StaticItem("road", Shape("slab", (length, ROAD_WIDTH_M, 0.3)),
                         Material("road", (1.0, 1.0, 1.0), int(rng.integers(8)), (ROAD_TILE_M, ROAD_WIDTH_M),
                                  (0.0, 0.5)), (xc, 0.0, 0.0)))
    for side in (-1, 1):
        y = side * (HALF_ROAD + SIDEWALK_M / 2)
        bg.append(StaticItem("sidewalk", Shape("slab", (length, SIDEWALK_M, 0.3)),
                             Material("sidewalk", (1.0, 1.0, 1.0), int(rng.integers(8))), (xc, y, CURB_M)))
    return bg


def _buildings(rng) -> list:
    """Rows of buildings along both sides, with gaps; walls in some gaps."""
    bg = []
    for side in (-1, 1):
        x = X_MIN
        while x < X_MAX:
            gap = _r(rng.choice([0.0, 0.0, 2.0, 4.0, 6.0]), 1)
            if gap > 0:
                if rng.random() < 0.6:
                    h = _r(rng.uniform(1.2, 2.6), 2)
                    bg.append(StaticItem("wall", Shape("box", (gap, 0.3, h + 0.2)),
                                         Material(str(rng.choice(["brick", "concrete"])), (1.0, 1.0, 1.0),
                                                  int(rng.integers(8))),
                                         (_r(x + gap / 2), side * (HALF_ROAD + SIDEWALK_M + 0.4), _r(h / 2 - 0.1))))
                x += gap
            length_b = _r(rng.uniform(8.0, 24.0), 1)
            depth_b = _r(rng.uniform(8.0, 16.0), 1)
            height_b = _r(rng.uniform(6.0, 24.0), 1)
            tint = tuple(_r(v, 2) for v in rng.uniform(0.75, 1.0, 3))
            bg.append(StaticItem("building", Shape("building", (length_b, depth_b, height_b)),
                                 Material("facade", tint, int(rng.integers(8)), (4.0, 3.5)),
                                 (_r(x + length_b / 2), _r(side * (HALF_ROAD + SIDEWALK_M + 0.2 + depth_b / 2)), -0.2)))
            x += length_b
    return bg


def _street_furniture(rng) -> list:
    """Street lights, trees and signs on both sidewalks, near the curb."""
    bg = []
    y_curb = HALF_ROAD + 0.6
    for side in (-1, 1):
        for x in np.arange(X_MIN + 5, X_MAX, 25.0) + rng.uniform(-2, 2):
            bg.append(StaticItem("pole", Shape("pole", (7.0,)), Material("metal", (0.7, 0.7, 0.72)),
                                 (_r(x), side * y_curb, CURB_M)))
            bg.append(StaticItem("pole", Shape("box", (0.5, 0.25, 0.12)), Material("plain", (0.95, 0.9, 0.7)),
                                 (_r(x), side * (y_curb - 0.3), CURB_M + 6.9)))
        x = X_MIN + rng.uniform(5, 15)
        while x < X_MAX:
            trunk = _r(rng.uniform(1.8, 3.0), 2)
            crown = _r(rng.uniform(1.1, 2.0), 2)
            bg.append(StaticItem("vegetation", Shape("tree", (trunk, crown)),
                                 Material("foliage", (1.0, 1.0, 1.0), int(rng.integers(8))),
                                 (_r(x), _r(side * (y_curb + 0.3)), CURB_M)))
            x += rng.uniform(9.0, 22.0)
        for x in np.arange(X_MIN + 17, X_MAX, 40.0) + rng.uniform(-3, 3):
            bg.append(StaticItem("pole", Shape("pole", (2.9,)), Material("metal", (0.6, 0.6, 0.62)),
                                 (_r(x), side * (y_curb + 1.2), CURB_M)))
            bg.append(StaticItem("traffic sign", Shape("box", (0.05, 0.7, 0.7)), Material("sign", (1, 1, 1),
                                 int(rng.integers(3)), (0.7, 0.7), (0.5, 0.5)),
                                 (_r(x + 0.06 * side), side * (y_curb + 1.2), CURB_M + 2.5), 0.0))
    return bg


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


def _moving_traffic(rng, ids, v_ego: float, t1: float, density: float) -> list:
    """Cars, trucks and buses in every lane, one speed per lane (the ego's lane at the ego's
    speed, leaving room around the ego car)."""
    ego_lane = LANES_FORWARD[-1]
    objects = []
    for lanes, yaw in ((LANES_FORWARD, 0.0), (LANES_BACKWARD, 180.0)):
        for lane in lanes:
            speed = v_ego if lane == ego_lane else _r(rng.uniform(5.0, 12.0), 2)
            x = X_MIN + rng.uniform(0, 10)
            while x < X_MAX - 10:
                kind = str(rng.choice(["car"] * 6 + ["truck", "bus"]))
                shape = _vehicle(rng, kind)
                length = shape.size[0]
                xc = x + length / 2
                clear = lane != ego_lane or (xc - length / 2 > 6.0 + 2.0) or (xc + length / 2 < -4.0)
                if clear and rng.random() < 0.75 * density:
                    objects.append(_mover(ids, kind, shape, _paint(rng), (xc, lane, 0.0), yaw, speed, t1))
                x += length + rng.uniform(8.0, 30.0) / max(density, 0.1)
    return objects


def _parked_cars(rng, ids, x_cw: float, t1: float, density: float) -> list:
    """Rows of parked cars (a few trucks) on both sides, facing their side's traffic, none on the crossing."""
    objects = []
    for side, yaw in ((-1, 0.0), (1, 180.0)):
        x = -40.0 + rng.uniform(0, 4)
        while x < 120.0:
            shape = _vehicle(rng, "car" if rng.random() < 0.92 else "truck")
            if abs(x + shape.size[0] / 2 - x_cw) > 6.0 and rng.random() < 0.8 * min(density, 1.0):
                y = side * (PARKING_Y + rng.uniform(-0.15, 0.15))
                objects.append(_mover(ids, "car" if shape.kind == "car" else "truck", shape, _paint(rng),
                                      (x + shape.size[0] / 2, y, 0.0), yaw + rng.uniform(-3, 3), 0.0, t1))
            x += shape.size[0] + rng.uniform(0.8, 3.0)
    return objects


def _sidewalk_pedestrians(rng, ids, t1: float, density: float) -> list:
    """People walking (or standing) along both sidewalks."""
    objects = []
    for side in (-1, 1):
        for _ in range(int(round(14 * density))):
            x = rng.uniform(-30.0, 110.0)
            y = side * rng.uniform(HALF_ROAD + 1.2, HALF_ROAD + SIDEWALK_M - 0.4)
            yaw = float(rng.choice([0.0, 180.0])) + rng.uniform(-8, 8)
            speed = rng.uniform(0.0, 1.7) if rng.random() < 0.85 else 0.0
            objects.append(_mover(ids, "person", Shape("person", (_r(rng.uniform(1.5, 1.95), 2),)),
                                  _person_material(rng), (x, y, CURB_M), yaw, speed, t1))
    return objects


def _crossing_pedestrians(rng, ids, x_cw: float, t1: float, density: float) -> list:
    """People crossing the road: at the zebra and jaywalking between parked cars."""
    objects = []
    for k in range(int(round(5 * density))):
        at_zebra = k < 3
        x = x_cw + rng.uniform(-1.5, 1.5) if at_zebra else rng.uniform(x_cw + 8.0, 90.0)
        side = float(rng.choice([-1.0, 1.0]))
        y = side * rng.uniform(1.0, HALF_ROAD + 0.5)
        z = CURB_M if abs(y) > HALF_ROAD else 0.0
        speed = rng.uniform(1.0, 1.6)
        yaw = (-90.0 if side > 0 else 90.0) + rng.uniform(-10, 10)
        objects.append(_mover(ids, "person", Shape("person", (_r(rng.uniform(1.5, 1.95), 2),)),
                              _person_material(rng), (x, y, z), yaw, speed, t1))
    return objects


def _riders(rng, ids, t1: float) -> list:
    """Cyclists near the right edge of the outer lanes, a motorcyclist in the opposite lane (rider
    and vehicle are separate instances moving together)."""
    objects = []
    riders = [("bicycle", LANES_FORWARD[0] - 1.1, 0.0), ("bicycle", LANES_BACKWARD[0] + 1.1, 180.0),
              ("motorcycle", LANES_BACKWARD[-1], 180.0)]
    for vehicle_kind, y, yaw in riders:
        x = rng.uniform(-10.0, 70.0)
        speed = rng.uniform(3.5, 6.0) if vehicle_kind == "bicycle" else rng.uniform(8.0, 12.0)
        length = 1.75 if vehicle_kind == "bicycle" else 2.1
        vshape = Shape(vehicle_kind, (length, 1.05 if vehicle_kind == "bicycle" else 1.15))
        objects.append(_mover(ids, "rider", Shape("rider", (_r(rng.uniform(1.6, 1.9), 2),)),
                              _person_material(rng), (x, y, 0.0), yaw, speed, t1))
        objects.append(_mover(ids, vehicle_kind, vshape, _paint(rng), (x, y, 0.0), yaw, speed, t1))
    return objects


def town_scene(seed: int = 0, *, n_frames: int = 10, frame_rate_hz: float = 10.0, width: int | None = None,
               height: int | None = None, hfov_deg: float = 90.0, density: float = 0.7,
               rig: str = "paper") -> Scene:
    """The town street of ``seed`` (see the module docstring); ``density`` scales the traffic.
    ``rig`` names a rig preset (:mod:`.rigs`); ``width`` x ``height`` resize its cameras (default:
    480x270 for ``paper``, the preset's own size otherwise); ``hfov_deg`` is the ``paper`` rig's.

    The steps below draw from one generator in a fixed order; reordering them changes every scene."""
    rng = np.random.default_rng(int(seed))
    t1 = (n_frames - 1) / frame_rate_hz
    ids = _Ids()
    background = _background(rng)
    # ego car: right inner lane (next to the centre line), heading +x
    v_ego = _r(rng.uniform(6.0, 10.0), 2)
    rig_traj = Trajectory.constant((0.0, LANES_FORWARD[-1], 0.0), 0.0, v_ego, 0.0, t1)
    # crossing ahead of the ego car's reach, with a traffic light
    x_cw = _r(max(24.0, v_ego * t1 + 16.0) + rng.uniform(0, 6), 1)
    background += _crossing(x_cw)
    objects = _moving_traffic(rng, ids, v_ego, t1, density)
    objects += _parked_cars(rng, ids, x_cw, t1, density)
    objects += _sidewalk_pedestrians(rng, ids, t1, density)
    objects += _crossing_pedestrians(rng, ids, x_cw, t1, density)
    objects += _riders(rng, ids, t1)
    sun = tuple(_r(v) for v in (rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), 0.8))
    cams = _rig_cameras(rig, width, height, hfov_deg)
    return Scene(name=f"town_{int(seed):04d}", rig=Rig(rig_traj, cams, None if rig == "paper" else rig),
                 background=tuple(background), objects=tuple(objects), frame_rate_hz=frame_rate_hz,
                 n_frames=n_frames, lighting=Lighting(sun_direction=sun), seed=int(seed))
