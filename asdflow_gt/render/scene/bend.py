"""A street that curves: the warp that bends a straight street frame into a circular arc.

The town is laid out in a straight *street frame* (x along the main street, y to its left). A
:class:`Bend` bends the part of it before ``x_end`` into a circular arc of radius ``radius`` that
ends at ``(x_end, 0)`` heading +x, curving ``side`` (+1: to the left as one drives +x, -1: to the
right); from ``x_end`` on nothing moves. A street-frame point ``(x, y)`` with ``x < x_end`` lies at
arc length ``d = x_end - x`` before the end, ``y`` to the left of the centreline:

    phi = d / radius,  heading = -side * phi
    X = x_end - (radius - side * y) * sin(phi),  Y = side * radius * (1 - cos(phi)) + y * cos(phi)

so lines of constant y (lanes, kerbs) become concentric arcs about ``(x_end, side * radius)`` of
radius ``radius - side * y``, and lines of constant x (the street's cross-sections) radial lines:
the warp is continuous with its first derivatives at ``x_end``. Rigid things (buildings, poles,
trees, vehicles) are placed at the warped point with the warped heading
(:meth:`Bend.place`); ground slabs (roads, sidewalks) are bent vertex by vertex
(:func:`asdflow_gt.render.shapes.bent_parts`), cut into pieces of at most
:data:`SEGMENT_M` along x first, so that two slabs that meet in the street frame meet, vertex for
vertex, on the arc.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SEGMENT_M", "Bend", "BentPath"]

#: the longest piece (metres along x) of a bent slab: a chord of 1 m on an arc of 80 m is 1.6 mm
#: inside it
SEGMENT_M = 1.0


@dataclass(frozen=True)
class Bend:
    """The warp of the module doc: ``x_end`` (m), ``radius`` (m, > 0), ``side`` (+1 or -1)."""
    x_end: float
    radius: float
    side: float

    def __post_init__(self):
        if not (np.isfinite(self.x_end) and self.radius > 0 and np.isfinite(self.radius)):
            raise ValueError(f"bend: need a finite x_end and a positive radius, got {self.x_end}, {self.radius}")
        if self.side not in (1, -1):
            raise ValueError(f"bend: side must be 1 (left) or -1 (right), got {self.side}")
        object.__setattr__(self, "x_end", float(self.x_end))
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "side", float(self.side))

    def warp(self, x, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ``(X, Y, heading_rad)`` of street-frame points ``(x, y)`` (arrays, metres); the
        heading is the street's direction there (0 from ``x_end`` on)."""
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        phi = np.maximum(self.x_end - x, 0.0) / self.radius
        on = x < self.x_end
        X = np.where(on, self.x_end - (self.radius - self.side * y) * np.sin(phi), x)
        Y = np.where(on, self.side * self.radius * (1.0 - np.cos(phi)) + y * np.cos(phi), y)
        return X, Y, -self.side * phi

    def points(self, pts: np.ndarray) -> np.ndarray:
        """(N, 3) street-frame points -> world (z unchanged)."""
        pts = np.asarray(pts, np.float64)
        X, Y, _ = self.warp(pts[:, 0], pts[:, 1])
        return np.stack([X, Y, pts[:, 2]], axis=1)

    def place(self, xyz, yaw_deg: float) -> tuple[tuple, float]:
        """A rigid thing at street-frame ``xyz`` heading ``yaw_deg`` -> its world position and heading."""
        X, Y, h = self.warp(xyz[0], xyz[1])
        return (float(X), float(Y), float(xyz[2])), float(yaw_deg) + float(np.rad2deg(h))

    def curvature(self, x, y) -> np.ndarray:
        """Curvature (1/m, > 0 left) that the bend adds to a path along the street at ``(x, y)``:
        ``side / (radius - side * y)`` before ``x_end``, 0 after."""
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        return np.where(x < self.x_end, self.side / (self.radius - self.side * y), 0.0)

    def to_tuple(self) -> tuple:
        return (self.x_end, self.radius, self.side)


class BentPath:
    """A :class:`asdflow_gt.render.town.drive.Path` laid out in the street frame, driven on the bent street: ``pose(s)``
    gives world position and heading, and the path's own curvature plus the street's
    (:meth:`Bend.curvature`; exact on lanes, to first order in a lane change); ``s`` is the
    street-frame arc length (the speed profile's)."""

    def __init__(self, path, bend: Bend):
        self.path, self.bend = path, bend

    @property
    def arc_m(self) -> float:
        return self.path.arc_m

    def pose(self, s):
        x, y, yaw, kappa = self.path.pose(s)
        X, Y, h = self.bend.warp(x, y)
        return X, Y, yaw + np.rad2deg(h), kappa + self.bend.curvature(x, y)
