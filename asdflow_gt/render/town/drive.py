"""How the ego car drives: a path on the road, a speed profile along it, and the body's pitch and
roll that follow from its accelerations (the town's ego motion, :mod:`.generate`).

* **Path** (:class:`Path`): straight along the heading ``yaw0`` from ``start`` for ``straight_m``,
  then optionally a circular arc of ``radius_m`` turning by ``turn_deg`` (> 0 left), then straight
  on. On the straight part an optional lane change moves the car ``shift_m`` to the left (< 0:
  right) between ``shift_start_m`` and ``shift_start_m + shift_length_m`` along a half cosine
  (``shift (1 - cos(pi f)) / 2``; ``s`` counts along the straight there, which is 0.2 % shorter
  than the curve for a 3.5 m change over 40 m). ``pose(s)`` gives position, heading and curvature at
  arc length ``s`` (metres).
* **Speed profile** (:class:`SpeedProfile`): phases of constant acceleration from ``v0``
  (``[(duration_s, accel_mps2), ...]``), evaluated exactly (``s = s_k + v_k t + a t^2 / 2``).
  :func:`manoeuvre` builds the four manoeuvres of the town: ``cruise`` (speeding up and slowing
  down between 2 and 16 m/s), ``stop`` (braking to a standstill at a stop line, waiting, moving
  off), ``left`` and ``right`` (braking to the turning speed, the arc at that speed, accelerating
  out of it).
* **Body motion** (:func:`body_angles`): pitch follows the longitudinal acceleration (nose down
  when braking, :data:`PITCH_DEG_PER_MPS2`), roll the lateral one ``v^2 * curvature`` (leaning out
  of the turn, :data:`ROLL_DEG_PER_MPS2`), both through a first-order suspension lag of
  :data:`SUSPENSION_S`, plus a small road vibration (three sinusoids each, from the seed; none at
  standstill).

Angles follow :func:`asdflow_gt.render.scene.placement`: yaw about +z, pitch > 0 nose up, roll > 0 left side up.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MANOEUVRES", "PITCH_DEG_PER_MPS2", "ROLL_DEG_PER_MPS2", "SUSPENSION_S", "Drive", "Path",
           "SpeedProfile", "body_angles", "manoeuvre"]

MANOEUVRES = ("cruise", "stop", "left", "right")
#: pitch per longitudinal acceleration (deg per m/s^2; about 2.5 deg per g: nose down when braking)
PITCH_DEG_PER_MPS2 = 0.25
#: roll per lateral acceleration (deg per m/s^2; about 5 deg per g, leaning out of the turn)
ROLL_DEG_PER_MPS2 = 0.5
#: time constant of the body's response (first-order lag), seconds
SUSPENSION_S = 0.3
#: amplitude (deg) of each of the three vibration sinusoids of pitch and of roll at speed
VIBRATION_DEG = 0.05


@dataclass(frozen=True)
class Path:
    """Straight, optional arc, straight (see the module doc); metres and degrees, world frame."""
    start: tuple
    yaw0_deg: float
    straight_m: float
    radius_m: float = 0.0
    turn_deg: float = 0.0
    shift_m: float = 0.0
    shift_start_m: float = 0.0
    shift_length_m: float = 0.0

    def __post_init__(self):
        if self.shift_m and not (self.shift_length_m > 0 and self.shift_start_m >= 0
                                 and self.shift_start_m + self.shift_length_m <= self.straight_m):
            raise ValueError("a lane change needs a positive length and must lie on the straight part")

    @property
    def arc_m(self) -> float:
        return abs(np.deg2rad(self.turn_deg)) * self.radius_m

    def pose(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(x, y, yaw_deg, curvature)`` at arc lengths ``s`` (array, metres); curvature in 1/m, > 0 left."""
        s = np.asarray(s, np.float64)
        x0, y0 = float(self.start[0]), float(self.start[1])
        h0 = np.deg2rad(self.yaw0_deg)
        d0 = np.array([np.cos(h0), np.sin(h0)])
        s1 = np.minimum(s, self.straight_m)
        x, y = x0 + s1 * d0[0], y0 + s1 * d0[1]
        yaw = np.full_like(s, h0)
        kappa = np.zeros_like(s)
        if self.shift_m:
            left = np.array([-d0[1], d0[0]])
            f = np.clip((s - self.shift_start_m) / self.shift_length_m, 0.0, 1.0)
            inside = (f > 0) & (f < 1)
            k = np.pi / self.shift_length_m
            off = self.shift_m * (1 - np.cos(np.pi * f)) / 2
            slope = np.where(inside, self.shift_m * k / 2 * np.sin(np.pi * f), 0.0)
            x, y = x + off * left[0], y + off * left[1]
            yaw = yaw + np.arctan(slope)
            kappa = np.where(inside, self.shift_m * k * k / 2 * np.cos(np.pi * f) / (1 + slope ** 2) ** 1.5, 0.0)
        if self.turn_deg != 0 and self.radius_m > 0:
            sign = np.sign(self.turn_deg)
            R = self.radius_m
            n = sign * np.array([-d0[1], d0[0]])              # towards the centre
            cx, cy = x0 + self.straight_m * d0[0] + R * n[0], y0 + self.straight_m * d0[1] + R * n[1]
            on_arc = s > self.straight_m
            phi = np.clip(s - self.straight_m, 0.0, self.arc_m) / R     # angle turned
            ang = np.arctan2(-n[1], -n[0]) + sign * phi          # from the centre to the car
            ax, ay = cx + R * np.cos(ang), cy + R * np.sin(ang)
            x, y = np.where(on_arc, ax, x), np.where(on_arc, ay, y)
            yaw = np.where(on_arc, h0 + sign * phi, yaw)
            kappa = np.where(on_arc & (s < self.straight_m + self.arc_m), sign / R, 0.0)
            after = s > self.straight_m + self.arc_m
            h1 = h0 + np.deg2rad(self.turn_deg)
            rest = s - self.straight_m - self.arc_m
            ex, ey = cx + R * np.cos(ang), cy + R * np.sin(ang)   # ang clipped at the arc's end
            x = np.where(after, ex + rest * np.cos(h1), x)
            y = np.where(after, ey + rest * np.sin(h1), y)
            yaw = np.where(after, h1, yaw)
        return x, y, np.rad2deg(yaw), kappa


@dataclass(frozen=True)
class SpeedProfile:
    """Speed ``v0`` (m/s) at t = 0, then ``phases`` ``((duration_s, accel_mps2), ...)``; constant
    speed after the last phase. Phases never make the speed negative (checked)."""
    v0: float
    phases: tuple

    def __post_init__(self):
        v = self.v0
        for d, a in self.phases:
            if d < 0:
                raise ValueError(f"phase durations must be >= 0, got {d}")
            v += d * a
            if v < -1e-9:
                raise ValueError(f"the speed profile goes negative ({v:.3f} m/s)")

    @property
    def duration(self) -> float:
        return float(sum(d for d, _ in self.phases))

    def state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, v, a)`` at times ``t`` (array, s >= 0): distance (m), speed (m/s), acceleration (m/s^2)."""
        t = np.asarray(t, np.float64)
        s = np.zeros_like(t)
        v = np.full_like(t, self.v0)
        a = np.zeros_like(t)
        t0, s0, v0 = 0.0, 0.0, float(self.v0)
        done = np.zeros(t.shape, bool)
        for d, acc in self.phases:
            inside = ~done & (t <= t0 + d)
            tau = t - t0
            s = np.where(inside, s0 + v0 * tau + 0.5 * acc * tau ** 2, s)
            v = np.where(inside, np.maximum(v0 + acc * tau, 0.0), v)
            a = np.where(inside, acc, a)
            done |= inside
            s0, v0, t0 = s0 + v0 * d + 0.5 * acc * d * d, max(v0 + acc * d, 0.0), t0 + d
        tau = t - t0
        s = np.where(done, s, s0 + v0 * tau)
        v = np.where(done, v, v0)
        a = np.where(done, a, 0.0)
        return s, v, a


@dataclass(frozen=True)
class Drive:
    """A manoeuvre: its ``kind``, path, speed profile, and where its notable point lies (``event_s``:
    the stop line for ``stop``, the start of the arc for turns, None for ``cruise``)."""
    kind: str
    path: Path
    speed: SpeedProfile
    event_s: float | None = None


def manoeuvre(rng, kind: str, *, start=(0.0, 0.0), event_s: float, radius_m: float = 10.0,
              turn_deg: float = 90.0, lane_change: tuple | None = None) -> Drive:
    """A drive of ``kind`` (:data:`MANOEUVRES`) from ``start`` heading +x whose notable point (stop
    line, arc start) is ``event_s`` metres along the path; speeds and accelerations from ``rng``.
    ``lane_change`` ``(shift_m, start_m, length_m)``: a cruise changes lanes on the way (:class:`Path`)."""
    if kind not in MANOEUVRES:
        raise ValueError(f"manoeuvre {kind!r} is unknown; known: {', '.join(MANOEUVRES)}")
    if kind == "cruise":
        shift = lane_change or (0.0, 0.0, 0.0)
        v = float(rng.uniform(2.0, 14.0))
        v0, phases = v, []
        for _ in range(8):
            acc = float(rng.uniform(-1.8, 1.8))
            d = float(rng.uniform(1.5, 4.0))
            lo, hi = 2.0, 16.0
            if v + acc * d < lo:
                d = (v - lo) / -acc if acc < 0 else d
            if v + acc * d > hi:
                d = (hi - v) / acc
            d = max(d, 0.0)
            phases.append((d, acc))
            v += acc * d
        return Drive(kind, Path(start, 0.0, 1e4, shift_m=shift[0], shift_start_m=shift[1], shift_length_m=shift[2]),
                     SpeedProfile(v0, tuple(phases)), None)
    v0 = float(rng.uniform(7.0, 13.0))
    brake = float(rng.uniform(1.8, 3.5))
    accel = float(rng.uniform(1.2, 2.5))
    if kind == "stop":
        wait = float(rng.uniform(0.5, 2.5))
        braking_m = v0 ** 2 / (2 * brake)
        cruise_s = max(event_s - braking_m, 0.0) / v0
        phases = ((cruise_s, 0.0), (v0 / brake, -brake), (wait, 0.0), ((v0 - 0.0) / accel, accel))
        return Drive(kind, Path(start, 0.0, 1e4), SpeedProfile(v0, phases), event_s)
    sign = 1.0 if kind == "left" else -1.0
    v_turn = float(min(rng.uniform(3.0, 6.0), np.sqrt(3.0 * radius_m)))     # lateral <= 3 m/s^2
    braking_m = (v0 ** 2 - v_turn ** 2) / (2 * brake)
    cruise_s = max(event_s - braking_m, 0.0) / v0
    path = Path(start, 0.0, event_s, radius_m, sign * abs(turn_deg))
    phases = ((cruise_s, 0.0), ((v0 - v_turn) / brake, -brake), (path.arc_m / v_turn, 0.0),
              ((v0 - v_turn) / accel, accel))
    return Drive(kind, path, SpeedProfile(v0, phases), event_s)


def body_angles(drive: Drive, t, rng, *, dt: float = 0.005) -> tuple[np.ndarray, np.ndarray]:
    """``(pitch_deg, roll_deg)`` of the body at times ``t`` (array, >= 0; see the module doc).
    The lag is integrated on a grid of ``dt`` from t = 0 (at rest in its steady state there)."""
    t = np.asarray(t, np.float64)
    grid = np.arange(0.0, float(t.max(initial=0.0)) + 2 * dt, dt)
    s, v, a = drive.speed.state(grid)
    _, _, _, kappa = drive.path.pose(s)
    target_p = PITCH_DEG_PER_MPS2 * a
    target_r = ROLL_DEG_PER_MPS2 * v ** 2 * kappa
    k = 1.0 - np.exp(-dt / SUSPENSION_S)
    p = np.empty_like(grid)
    r = np.empty_like(grid)
    p[0], r[0] = target_p[0], target_r[0]
    for i in range(1, grid.size):
        p[i] = p[i - 1] + k * (target_p[i] - p[i - 1])
        r[i] = r[i - 1] + k * (target_r[i] - r[i - 1])
    pitch, roll = np.interp(t, grid, p), np.interp(t, grid, r)
    _, vt, _ = drive.speed.state(t)
    moving = np.minimum(vt / 5.0, 1.0)
    for angles in (pitch, roll):
        f = rng.uniform(0.7, 2.5, 3)
        ph = rng.uniform(0, 2 * np.pi, 3)
        angles += moving * VIBRATION_DEG * np.sin(2 * np.pi * f[:, None] * t[None, :] + ph[:, None]).sum(0)
    return pitch, roll
