"""Triangle meshes of scene shapes, in the item's own frame, with normals and texture coordinates.

A shape becomes a list of :class:`MeshPart` (one per material role: ``body`` takes the item's
material, the others — glass, tyre, skin, ... — fixed materials of :data:`ROLE_MATERIALS`). Faces
are flat-shaded (vertices unshared), texture coordinates are a box projection in metres: a face
whose normal is mostly along z uses (x, y), along x uses (y, z), along y uses (x, z), then
``uv = coords / uv_scale + uv_offset``. Everything is deterministic (no random state).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np

import trimesh.transformations as tf

from .scene.bend import SEGMENT_M
from .scene.mesh_files import read_mesh
from .scene.records import Material, Shape

__all__ = ["ROLE_MATERIALS", "Joint", "MeshPart", "Tris", "articulated_parts", "bent_parts", "facade_bays", "hull_points",
           "part_material", "shape_parts", "unique_rows"]

ROLE_MATERIALS = {
    "glass": Material("glass", (1.0, 1.0, 1.0)),
    "tyre": Material("tyre", (1.0, 1.0, 1.0)),
    "skin": Material("skin", (1.0, 1.0, 1.0)),
    "pants": Material("cloth", (0.22, 0.26, 0.4)),
    "metal": Material("metal", (1.0, 1.0, 1.0)),
    "bark": Material("bark", (1.0, 1.0, 1.0), uv_scale=(0.5, 1.0)),
    "light": Material("plain", (0.95, 0.9, 0.6)),
    "door": Material("paint", (0.33, 0.22, 0.14)),
    "shop_sign": Material("paint", (0.8, 0.78, 0.72)),
    "stone": Material("concrete", (0.85, 0.83, 0.8)),
    "leaves": Material("foliage", (1.0, 1.0, 1.0)),
}


@dataclass(frozen=True)
class MeshPart:
    """One material's triangles: vertices/normals (N, 3) float32 metres (item frame), uv (N, 2)
    float32, faces (M, 3) uint32 (N = 3 M, flat shading); ``role`` picks the material."""
    role: str
    vertices: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    faces: np.ndarray


class Tris(NamedTuple):
    """Indexed triangles: vertices (N, 3) float64 metres, faces (M, 3) int (a trimesh mesh has
    the same two attributes, so loaded meshes pass for one)."""
    vertices: np.ndarray
    faces: np.ndarray


#: trimesh.creation.box's unit cube (vertices minus 0.5) and faces, in its order
_BOX_VERTICES = np.array([[-0.5, -0.5, -0.5], [-0.5, -0.5, 0.5], [-0.5, 0.5, -0.5], [-0.5, 0.5, 0.5],
                          [0.5, -0.5, -0.5], [0.5, -0.5, 0.5], [0.5, 0.5, -0.5], [0.5, 0.5, 0.5]])
_BOX_FACES = np.array([[1, 3, 0], [4, 1, 0], [0, 3, 2], [2, 4, 0], [1, 7, 3], [5, 1, 4], [5, 7, 1], [3, 7, 2],
                       [6, 4, 2], [2, 7, 6], [6, 5, 4], [7, 5, 6]])
_TEMPLATES = Path(__file__).with_name("mesh_templates.npz")


@lru_cache(maxsize=None)
def _unit_cylinder(sections: int) -> Tris:
    """trimesh's cylinder of radius 1 and height 1, from ``mesh_templates.npz`` (written by
    tools/make_mesh_templates.py; made by trimesh on the spot for a count the file lacks)."""
    with np.load(_TEMPLATES) as z:
        if f"cylinder_{sections}_vertices" in z:
            return Tris(z[f"cylinder_{sections}_vertices"], z[f"cylinder_{sections}_faces"].astype(np.int64))
    import trimesh
    m = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=sections)
    return Tris(np.asarray(m.vertices), np.asarray(m.faces, np.int64))


@lru_cache(maxsize=None)
def _icosphere_steps(subdivisions: int):
    """The icosahedron, the edges whose midpoints each subdivision adds, and the final faces."""
    with np.load(_TEMPLATES) as z:
        if f"icosphere_{subdivisions}_faces" in z:
            return (z["icosahedron_vertices"], [z[f"icosphere_{subdivisions}_mid_edges_{k}"]
                                                for k in range(1, subdivisions + 1)],
                    z[f"icosphere_{subdivisions}_faces"].astype(np.int64))
    return None


def _box(extent, centre):
    """= ``trimesh.creation.box(extents=extent, transform=translation(centre))``, bit for bit."""
    v = _BOX_VERTICES * np.asarray(extent, np.float64)
    return Tris(tf.transform_points(v, tf.translation_matrix(centre)), _BOX_FACES)


def _cyl(radius, height, centre, axis="z", sections=16):
    """= ``trimesh.creation.cylinder(radius, height, sections, transform)``, bit for bit: the unit
    cylinder scaled by (r, r, h) is exactly what trimesh computes."""
    T = tf.translation_matrix(centre)
    if axis == "y":
        T = T @ tf.rotation_matrix(np.pi / 2, [1, 0, 0])
    elif axis == "x":
        T = T @ tf.rotation_matrix(np.pi / 2, [0, 1, 0])
    unit = _unit_cylinder(sections)
    v = unit.vertices * np.array([radius, radius, height], np.float64)
    return Tris(tf.transform_points(v, T), unit.faces)


def _sphere(radius, centre, subdivisions=2):
    """= ``trimesh.creation.icosphere(subdivisions, radius)`` moved to ``centre``, bit for bit:
    trimesh's steps (midpoints, then each vertex pushed out to the radius) replayed on the stored
    edges."""
    steps = _icosphere_steps(subdivisions)
    if steps is None:
        import trimesh
        m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
        v, faces = np.asarray(m.vertices), np.asarray(m.faces, np.int64)
    else:
        v, mid_edges, faces = steps
        radius = float(radius)
        for edges in mid_edges:
            v = np.vstack((v, v[edges].mean(axis=1)))
            scalar = np.sqrt(np.dot(v ** 2, [1, 1, 1]))
            unit = v / scalar.reshape((-1, 1))
            v = v + unit * (radius - scalar).reshape((-1, 1))
    return Tris(tf.transform_points(v, tf.translation_matrix(centre)), faces)


def _wheels(length, width, r, x_front, x_back, thickness=0.22):
    y = width / 2 - thickness / 2 - 0.02
    return [_cyl(r, thickness, (x, s * y, r), "y") for x in (x_front, x_back) for s in (-1, 1)]


class Body(NamedTuple):
    """A lofted vehicle body, all as fractions (x of the length, rear -0.5 .. front +0.5; z of the
    height; half-widths of half the width): the side profile's ``top`` and ``bottom`` (x, z)
    polylines, the ``plan`` (x, half-width factor) rounding the corners, the ``stations`` (x of
    each cross-section), the ``belt`` line (z), one half of a cross-section as (t, half-width
    factor) pairs, ``lower`` from the bottom (t = 0) to the belt (t = 1) and ``upper`` from the belt
    to the top, and the windows: x ranges of glass on the sides above the belt (``side_glass``) and
    on the top (``top_glass``: windshield, rear window)."""
    top: tuple
    bottom: tuple
    plan: tuple
    stations: tuple
    belt: float
    lower: tuple
    upper: tuple
    side_glass: tuple
    top_glass: tuple


#: a car: trunk, rear window, roof, windshield and hood, bumpers rounded under and over; sides
#: bulging out below the belt line, the greenhouse leaning in (tumblehome) and rounding over
CAR = Body(top=((-0.5, 0.55), (-0.46, 0.62), (-0.37, 0.66), (-0.22, 0.96), (-0.12, 1.0), (0.02, 0.99),
                (0.19, 0.66), (0.45, 0.58), (0.5, 0.5)),
           bottom=((-0.5, 0.26), (-0.46, 0.18), (0.45, 0.18), (0.5, 0.27)),
           plan=((-0.5, 0.88), (-0.485, 0.95), (-0.45, 0.99), (-0.4, 1.0), (0.4, 1.0), (0.45, 0.985), (0.485, 0.95),
                 (0.5, 0.87)),
           stations=(-0.5, -0.485, -0.46, -0.42, -0.37, -0.3, -0.22, -0.12, 0.02, 0.1, 0.19, 0.3, 0.4, 0.45, 0.485,
                     0.5),
           belt=0.63, lower=((0.0, 0.90), (0.3, 0.985), (0.65, 1.0), (1.0, 0.965)),
           upper=((0.45, 0.86), (0.85, 0.76), (1.0, 0.66)),
           side_glass=((-0.33, 0.16),), top_glass=((0.02, 0.19), (-0.37, -0.22)))
#: a truck's cab (cab-over): a flat back, a roof rounded at its edges, a windshield leaning back
#: (16 .. 22 degrees for the town's trucks) over a vertical grille, the front corners rounded
CAB = Body(top=((-0.5, 1.0), (0.3, 1.0), (0.36, 0.985), (0.5, 0.6)),
           bottom=((-0.5, 0.0), (0.46, 0.0), (0.5, 0.06)),
           plan=((-0.5, 1.0), (0.42, 1.0), (0.47, 0.98), (0.5, 0.92)),
           stations=(-0.5, 0.0, 0.3, 0.36, 0.42, 0.47, 0.5),
           belt=0.55, lower=((0.0, 0.99), (0.5, 1.0), (1.0, 1.0)), upper=((0.5, 0.99), (0.85, 0.97), (1.0, 0.9)),
           side_glass=((-0.1, 0.3),), top_glass=((0.36, 0.5),))


def _body_sections(body: Body, l, w, h) -> np.ndarray:
    """(len(stations), 2 * (len(lower) + len(upper)) + 2, 3) closed cross-sections of ``body``
    (item frame, x forward, metres), each from the bottom centre up the +y side, over the top's
    centre and down the -y side."""
    def at(profile, x):
        xs, vs = zip(*profile)
        return float(np.interp(x, xs, vs))
    rings = []
    for xf in body.stations:
        top, bottom = at(body.top, xf) * h, at(body.bottom, xf) * h
        belt = min(body.belt * h, top)
        half = at(body.plan, xf) * w / 2
        side = ([(half * f, bottom + t * (belt - bottom)) for t, f in body.lower]
                + [(half * f, belt + t * (top - belt)) for t, f in body.upper])
        ring = [(0.0, bottom)] + side + [(0.0, top)] + [(-y, z) for y, z in reversed(side)]
        rings.append([(xf * l, y, z) for y, z in ring])
    return np.array(rings, np.float64)


def _loft(rings: np.ndarray, role_of, bulge: float = 0.0) -> dict:
    """A closed body through cross-sections ``rings`` (S, P, 3) along +x (each a closed loop at
    one x, all in the same order and sense), faces wound outwards, capped at both ends by a fan
    around the ring's centre pushed ``bulge`` metres out along x (a shallow cone: no end is a
    flat wall); ``role_of(s, p)`` names the role of the quad between sections s, s + 1 and ring
    points p, p + 1 (caps: ``body``). Returns role -> [Tris]."""
    n_s, n_p, _ = rings.shape
    ends = [rings[0].mean(axis=0) - (bulge, 0, 0), rings[-1].mean(axis=0) + (bulge, 0, 0)]
    v = np.vstack([rings.reshape(-1, 3)] + ends)
    faces: dict = {}
    for s in range(n_s - 1):
        for p in range(n_p):
            a, b = s * n_p + p, s * n_p + (p + 1) % n_p
            faces.setdefault(role_of(s, p), []).extend([[a, b, a + n_p], [b, b + n_p, a + n_p]])
    ring = np.arange(n_p)
    c0, c1, last = n_s * n_p, n_s * n_p + 1, (n_s - 1) * n_p
    faces.setdefault("body", []).extend(np.stack([np.full(n_p, c0), (ring + 1) % n_p, ring], -1).tolist()
                                        + np.stack([np.full(n_p, c1), last + ring, last + (ring + 1) % n_p], -1).tolist())
    out = {}
    for role, f in faces.items():
        f = np.asarray(f, np.int64)
        tri = v[f]
        keep = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) > 1e-12
        out[role] = [Tris(v, f[keep])]
    return out


def _lofted(body: Body, l, w, h, bulge: float, origin=(0.0, 0.0, 0.0)) -> dict:
    """``body`` as {'body': [Tris], 'glass': [Tris]}, ``l`` long overall (its ends domes of
    ``bulge`` metres: see :func:`_loft`), moved by ``origin``."""
    mid = [(a + b) / 2 for a, b in zip(body.stations, body.stations[1:])]
    n_low, n_side = len(body.lower), len(body.lower) + len(body.upper)
    sides = {n_low, n_low + 1, 2 * n_side - n_low, 2 * n_side - n_low + 1}     # belt .. second upper point
    tops = set(range(n_low + 2, 2 * n_side - n_low))

    def inside(x, ranges):
        return any(lo < x < hi for lo, hi in ranges)

    def role_of(s, p):
        x = mid[s]
        window = (p in sides and inside(x, body.side_glass)) or (p in tops and inside(x, body.top_glass))
        return "glass" if window else "body"
    parts = _loft(_body_sections(body, l - 2 * bulge, w, h), role_of, bulge)
    return {role: [Tris(t.vertices + np.asarray(origin, np.float64), t.faces) for t in tris]
            for role, tris in parts.items()}


def _car(l, w, h):
    """A car: the lofted :data:`CAR` body (windows of glass), four wheels, two headlights."""
    r = 0.21 * h
    body = _lofted(CAR, l, w, h, 0.015 * l, (0.0, 0.0, 0.0))
    lights = [_box((0.04, 0.2 * w, 0.08 * h), (l / 2 - 0.005, s * 0.3 * w, 0.42 * h)) for s in (-1, 1)]
    return {"body": body["body"], "glass": body["glass"], "tyre": _wheels(l, w, r, 0.33 * l, -0.33 * l),
            "light": lights}


def _truck(l, w, h):
    """A truck: the lofted :data:`CAB` in front (its windshield and side windows of glass), a box
    cargo body, six wheels."""
    r = 0.16 * h
    cab_l = 0.22 * l
    cab = _lofted(CAB, cab_l, w, 0.55 * h, 0.01 * l, (l / 2 - cab_l / 2, 0, 0.12 * h))
    cargo = _box((0.74 * l, w, 0.82 * h), (-l / 2 + 0.37 * l, 0, 0.15 * h + 0.41 * h))
    return {"body": cab["body"] + [cargo], "glass": cab["glass"],
            "tyre": _wheels(l, w, r, 0.36 * l, -0.3 * l) + _wheels(l, w, r, 0.36 * l, -0.15 * l)[2:]}


def _bus(l, w, h):
    r = 0.15 * h
    body = _box((l, w, 0.82 * h), (0, 0, 0.13 * h + 0.41 * h))
    band = _box((0.96 * l, w + 0.04, 0.25 * h), (0, 0, 0.65 * h))
    front = _box((0.04, 0.9 * w, 0.35 * h), (l / 2 + 0.01, 0, 0.62 * h))
    return {"body": [body], "glass": [band, front], "tyre": _wheels(l, w, r, 0.35 * l, -0.3 * l)}


def _person(h):
    leg_h, torso_h, head_r = 0.47 * h, 0.31 * h, 0.065 * h
    legs = [_box((0.15, 0.13, leg_h), (0, s * 0.09, leg_h / 2)) for s in (-1, 1)]
    torso = _box((0.22, 0.38, torso_h), (0, 0, leg_h + torso_h / 2))
    arms = [_box((0.1, 0.08, 0.33 * h), (0, s * 0.24, leg_h + torso_h - 0.165 * h)) for s in (-1, 1)]
    head = _sphere(head_r, (0, 0, leg_h + torso_h + 0.02 * h + head_r))
    return {"pants": legs, "body": [torso] + arms, "skin": [head]}


def _rider(h):
    seat = 0.95
    thigh = _box((0.42, 0.34, 0.14), (0.05, 0, seat + 0.05))
    shins = [_box((0.12, 0.11, 0.5), (0.25, s * 0.14, seat - 0.2)) for s in (-1, 1)]
    torso_h = 0.31 * h
    torso = _box((0.22, 0.38, torso_h), (-0.05, 0, seat + 0.12 + torso_h / 2))
    arms = [_box((0.45, 0.08, 0.08), (0.2, s * 0.22, seat + 0.12 + torso_h - 0.1)) for s in (-1, 1)]
    head_r = 0.065 * h
    head = _sphere(head_r, (-0.03, 0, seat + 0.12 + torso_h + 0.02 * h + head_r))
    return {"pants": [thigh] + shins, "body": [torso] + arms, "skin": [head]}


def _bicycle(l, h):
    r = 0.34
    wheels = [_cyl(r, 0.05, (x, 0, r), "y", sections=20) for x in (l / 2 - r, -l / 2 + r)]
    frame = [_box((l - 2 * r, 0.05, 0.05), (0, 0, r + 0.12)),
             _box((0.05, 0.05, h - r - 0.1), (l / 2 - r - 0.05, 0, (h + r) / 2)),
             _box((0.06, 0.06, 0.45), (-0.1, 0, r + 0.35)),
             _box((0.25, 0.12, 0.05), (-0.1, 0, 0.88)),
             _box((0.06, 0.55, 0.04), (l / 2 - r - 0.05, 0, h))]
    return {"tyre": wheels, "body": frame}


def _motorcycle(l, h):
    r = 0.32
    wheels = [_cyl(r, 0.14, (x, 0, r), "y", sections=20) for x in (l / 2 - r, -l / 2 + r)]
    body = [_box((l - 2 * r + 0.2, 0.32, 0.35), (0, 0, r + 0.25)),
            _box((0.7, 0.3, 0.12), (-0.15, 0, 0.85)),
            _box((0.08, 0.7, 0.05), (l / 2 - r - 0.1, 0, h))]
    return {"tyre": wheels, "body": body, "metal": [_box((0.5, 0.1, 0.1), (-0.4, 0.18, 0.35))]}


def _crown(radius, centre, subdivisions=2):
    """A tree's crown: an icosphere (2 subdivisions, 320 faces; 1: 80) whose surface is lumpy (the
    radius varies by +-15 % with the direction, a fixed smooth pattern) and whose underside is flattened."""
    t = _sphere(1.0, (0, 0, 0), subdivisions=subdivisions)
    d = t.vertices
    lump = (0.5 * np.sin(4.3 * d[:, 0] + 1.7 * d[:, 2] + 0.3) + 0.35 * np.sin(5.9 * d[:, 1] - 2.2 * d[:, 0] + 0.5)
            + 0.25 * np.sin(7.7 * d[:, 2] + 3.1 * d[:, 1] + 1.9))
    v = d * (radius * (1.0 + 0.15 / 1.1 * lump))[:, None]        # |lump| <= 1.1
    v[:, 2] = np.where(v[:, 2] < 0, 0.7 * v[:, 2], v[:, 2])
    return Tris(v + np.asarray(centre, np.float64), t.faces)


def _tree(trunk_h, crown_r):
    trunk = _cyl(0.13, trunk_h + 0.3 * crown_r, (0, 0, (trunk_h + 0.3 * crown_r) / 2), sections=10)
    crown = _crown(crown_r, (0, 0, trunk_h + crown_r * 0.9))
    return {"bark": [trunk], "body": [crown]}


def _wall_layer(length, y0, y1, height, openings) -> list:
    """Boxes filling the slab ``-length/2 <= x <= length/2``, ``y0 <= y <= y1``, ``0 <= z <= height``
    but for the rectangular ``openings`` ``(x0, x1, z0, z1)``: the slab cut into horizontal bands
    at every opening's bottom and top, each band into the runs between the openings it crosses."""
    zs = sorted({0.0, float(height)} | {z for o in openings for z in o[2:] if 0.0 < z < height})
    out = []
    for za, zb in zip(zs[:-1], zs[1:]):
        cut = sorted((o[0], o[1]) for o in openings if o[2] <= za + 1e-9 and o[3] >= zb - 1e-9)
        for a, b in _runs(-length / 2, length / 2, cut):
            out.append(_box((b - a, y1 - y0, zb - za), ((a + b) / 2, (y0 + y1) / 2, (za + zb) / 2)))
    return out


def _runs(x0, x1, cuts) -> list:
    """``[x0, x1]`` without the intervals ``cuts`` (sorted), pieces under 1 mm dropped."""
    out, a = [], x0
    for c0, c1 in cuts:
        if c0 > a:
            out.append((a, c0))
        a = max(a, c1)
    if a < x1:
        out.append((a, x1))
    return [(p, q) for p, q in out if q - p > 1e-3]


def facade_bays(length, height, floor_h) -> tuple[int, float, int]:
    """(bays, bay width, floors) of a facade: bays of about 3.6 m, floors of ``floor_h`` up to
    0.6 m under the top (the parapet)."""
    n_b = max(1, int(round(length / 3.6)))
    return n_b, length / n_b, max(1, int((height - 0.6) // floor_h))


def _relief_building(l, w, h, floor_h, reveal, shop: bool) -> dict:
    """A building whose front (-y face) has relief: a core box set back by ``reveal``, in front
    of it a wall layer ``reveal`` thick with the openings cut out (windows 0.9 m over each
    floor, a door in the middle bay of the ground floor; a storefront's ground floor has shop
    windows instead of windows), a glass pane (door leaf; one quad) at the back of each opening, a sill
    under each window, a string course over the ground floor, a cornice at the top and a
    drainpipe at the right end; a storefront also has a sign band over its shop windows and a
    blade sign standing out from the wall. No random state: the layout follows the size."""
    n_b, b, n_f = facade_bays(l, h, floor_h)
    front, back = -w / 2, -w / 2 + reveal
    win_w, win_h = min(1.5, 0.45 * b), min(1.6, floor_h - 1.4)
    door_bay = n_b // 2
    openings, panes, doors, stone = [], [], [], []
    for f in range(n_f):
        for k in range(n_b):
            xc = -l / 2 + (k + 0.5) * b
            if f == 0 and k == door_bay:
                o = (xc - 0.6, xc + 0.6, 0.0, min(2.4, floor_h - 0.5))
                doors.append(o)
            elif f == 0 and shop:
                o = (xc - b / 2 + 0.4, xc + b / 2 - 0.4, 0.5, floor_h - 0.85)
                panes.append(o)
            else:
                o = (xc - win_w / 2, xc + win_w / 2, f * floor_h + 0.9, f * floor_h + 0.9 + win_h)
                panes.append(o)
                stone.append(_box((win_w + 0.12, 0.08, 0.05), (xc, front - 0.04, o[2] - 0.025)))
            openings.append(o)
    def leaf(o):            # a quad facing -y, 1 cm in front of the core's face
        y = back - 0.01
        v = np.array([[o[0], y, o[2]], [o[1], y, o[2]], [o[1], y, o[3]], [o[0], y, o[3]]], np.float64)
        return Tris(v, np.array([[0, 1, 2], [0, 2, 3]]))
    body = [_box((l, w - reveal, h), (0.0, reveal / 2, h / 2))] + _wall_layer(l, front, back, h, openings)
    stone.append(_box((l + 0.3, 0.35, 0.35), (0.0, front - 0.175, h - 0.175)))                 # cornice
    if n_f > 1:
        stone.append(_box((l, 0.1, 0.18), (0.0, front - 0.05, floor_h - 0.09)))               # string course
    parts = {"body": body, "glass": [leaf(o) for o in panes], "door": [leaf(o) for o in doors], "stone": stone,
             "metal": [_box((0.1, 0.1, h - 0.35), (l / 2 - 0.2, front - 0.07, (h - 0.35) / 2))]}
    if shop:
        parts["shop_sign"] = [_box((0.9 * l, 0.12, 0.45), (0.0, front - 0.06, floor_h - 0.5)),
                              _box((0.06, 0.7, 0.6), (-l / 2 + min(1.0, b / 2 - 0.2), front - 0.4, floor_h + 0.6))]
    return parts


def _balconies(l, d, floor_h, floors):
    """A stack of ``floors`` balconies ``floor_h`` apart (its origin at the foot of the lowest, on
    the wall; the balconies stand out along -y): a slab 0.15 m thick, a railing 1 m high
    along the front and both sides."""
    slabs, rails = [], []
    for k in range(max(1, int(round(floors)))):
        z = k * floor_h
        slabs.append(_box((l, d, 0.15), (0.0, -d / 2, z - 0.075)))
        rails += [_box((l, 0.05, 1.0), (0.0, -d + 0.025, z + 0.5)),
                  _box((0.05, d - 0.05, 1.0), (-l / 2 + 0.025, -d / 2 + 0.025, z + 0.5)),
                  _box((0.05, d - 0.05, 1.0), (l / 2 - 0.025, -d / 2 + 0.025, z + 0.5))]
    return {"body": slabs, "metal": rails}


def _bench(l):
    """A bench: a seat 0.45 m high and a backrest (its back at +y) on two legs."""
    seat = _box((l, 0.42, 0.06), (0.0, 0.0, 0.45))
    backrest = _box((l, 0.05, 0.4), (0.0, 0.2, 0.72))
    legs = [_box((0.06, 0.42, 0.42), (s * (l / 2 - 0.15), 0.0, 0.21)) for s in (-1, 1)]
    return {"body": [seat, backrest], "metal": legs}


def _planter(l, w, h):
    """A concrete planter box with a shrub on it."""
    r = 0.45 * min(l, w)
    shrub = _crown(r, (0.0, 0.0, h + 0.6 * r), subdivisions=1)
    return {"body": [_box((l, w, h), (0.0, 0.0, h / 2))], "leaves": [shrub]}


def _hedge(l, w, h):
    """A hedge along x: a closed loft through rounded cross-sections every 0.5 m or less, its
    height and width waving by a few per cent along it (a fixed smooth pattern)."""
    n = max(2, int(np.ceil(l / 0.5)) + 1)
    xs = np.linspace(-l / 2, l / 2, n)
    lower = ((0.0, 0.85), (0.5, 1.0), (1.0, 1.0))
    upper = ((0.6, 0.85), (1.0, 0.45))
    rings = []
    for x in xs:
        hh = h * (1.0 + 0.06 * np.sin(2.1 * x + 0.4) + 0.04 * np.sin(5.3 * x + 1.1))
        half = w / 2 * (1.0 + 0.05 * np.sin(3.7 * x + 2.0))
        belt = 0.75 * hh
        side = [(half * f, t * belt) for t, f in lower] + [(half * f, belt + t * (hh - belt)) for t, f in upper]
        ring = [(0.0, 0.0)] + side + [(0.0, hh)] + [(-y, z) for y, z in reversed(side)]
        rings.append([(x, y, z) for y, z in ring])
    return _loft(np.array(rings, np.float64), lambda s, p: "body", 0.0)


def _parts(shape: Shape) -> dict:
    k, s = shape.kind, shape.size
    if k == "box":
        return {"body": [_box(s, (0, 0, 0))]}
    if k == "slab":
        return {"body": [_box(s, (0, 0, -s[2] / 2))]}
    if k == "sphere":
        return {"body": [_sphere(s[0], (0, 0, 0), subdivisions=4)]}
    if k == "cylinder":
        return {"body": [_cyl(s[0], s[1], (0, 0, 0), sections=48)]}
    if k == "plane":
        lx, wy = s[0] / 2, s[1] / 2
        v = np.array([[-lx, -wy, 0], [lx, -wy, 0], [lx, wy, 0], [-lx, wy, 0]], float)
        return {"body": [Tris(v, np.array([[0, 1, 2], [0, 2, 3]]))]}
    if k == "building":
        return {"body": [_box(s, (0, 0, s[2] / 2))]}
    if k == "pole":
        return {"body": [_cyl(0.07, s[0], (0, 0, s[0] / 2), sections=10)]}
    if k == "mesh":
        return {"body": [read_mesh(shape.mesh)]}
    if k in ("townhouse", "storefront"):
        return _relief_building(*s, shop=k == "storefront")
    if k == "bollard":
        return {"body": [_cyl(0.08, s[0], (0, 0, s[0] / 2), sections=8)]}
    return {"balconies": _balconies, "bench": _bench, "planter": _planter, "hedge": _hedge, "car": _car, "truck": _truck, "bus": _bus, "person": _person, "rider": _rider,
            "bicycle": _bicycle, "motorcycle": _motorcycle, "tree": _tree}[k](*s)


def _finish(role: str, meshes: list, material: Material) -> MeshPart:
    tri = np.concatenate([np.asarray(m.vertices, np.float64)[np.asarray(m.faces)] for m in meshes])  # (M, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    axis = np.argmax(np.abs(n), axis=1)
    pairs = np.array([[1, 2], [0, 2], [0, 1]])[axis]                        # (M, 2)
    coords = np.take_along_axis(tri, np.repeat(pairs[:, None, :], 3, axis=1), axis=2)
    uv = coords / np.asarray(material.uv_scale) + np.asarray(material.uv_offset)
    verts = tri.reshape(-1, 3)
    return MeshPart(role, verts.astype(np.float32), np.repeat(n, 3, axis=0).astype(np.float32),
                    uv.reshape(-1, 2).astype(np.float32),
                    np.arange(len(verts), dtype=np.uint32).reshape(-1, 3))


def _strip_box(extent, centre, stations) -> Tris:
    """A box of ``extent`` about ``centre`` whose four long faces are cut at ``stations`` (item-frame
    x, increasing, from ``centre[0] - extent[0] / 2`` to ``centre[0] + extent[0] / 2``): quads of
    the cross-section's corners at consecutive stations, both ends capped, wound outwards."""
    cx, cy, cz = (float(c) for c in centre)
    hy, hz = extent[1] / 2, extent[2] / 2
    ring = np.array([[cy - hy, cz - hz], [cy + hy, cz - hz], [cy + hy, cz + hz], [cy - hy, cz + hz]])
    xs = np.asarray(stations, np.float64)
    v = np.concatenate([np.column_stack([np.full(4, x), ring]) for x in xs])
    faces = []
    for k in range(len(xs) - 1):
        for p in range(4):
            a, b = 4 * k + p, 4 * k + (p + 1) % 4
            faces += [[a, b, a + 4], [b, b + 4, a + 4]]
    last = 4 * (len(xs) - 1)
    faces += [[0, 2, 1], [0, 3, 2], [last, last + 1, last + 2], [last, last + 2, last + 3]]
    return Tris(v, np.asarray(faces, np.int64))


def bent_parts(shape: Shape, material: Material, world_from_item: np.ndarray, bend) -> tuple:
    """The mesh parts of a ``slab`` or ``box`` item bent by ``bend`` (:class:`.scene.bend.Bend`), in
    world coordinates: the box cut along its x into pieces of at most :data:`.scene.bend.SEGMENT_M` (at
    street-frame multiples of it when the item lies along the street, so that slabs side by side
    share their stations), texture coordinates from the unbent box (as :func:`shape_parts` has
    them), then every vertex moved by the item's pose and the bend; flat normals of the bent faces."""
    if shape.kind not in ("slab", "box"):
        raise ValueError(f"only slab and box items can be bent, not {shape.kind!r}")
    lx = shape.size[0]
    centre = (0.0, 0.0, -shape.size[2] / 2) if shape.kind == "slab" else (0.0, 0.0, 0.0)
    T = np.asarray(world_from_item, np.float64)
    along = abs(T[1, 0]) < 1e-9                         # the item's x is the street's x (or -x)
    if along:
        x0 = T[0, 3] + T[0, 0] * -lx / 2
        x1 = T[0, 3] + T[0, 0] * lx / 2
        lo, hi = min(x0, x1), max(x0, x1)
        grid = np.arange(np.floor(lo / SEGMENT_M) + 1, np.ceil(hi / SEGMENT_M)) * SEGMENT_M
        street = np.concatenate([[lo], grid[(grid > lo + 1e-6) & (grid < hi - 1e-6)], [hi]])
        local = np.sort((street - T[0, 3]) / T[0, 0])
        local[0], local[-1] = -lx / 2, lx / 2
    else:
        local = np.linspace(-lx / 2, lx / 2, int(np.ceil(lx / SEGMENT_M)) + 1)
    flat = _finish("body", [_strip_box(shape.size, centre, local)], material)
    world = bend.points(flat.vertices.astype(np.float64) @ T[:3, :3].T + T[:3, 3])
    tri = world.reshape(-1, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return (MeshPart("body", world.astype(np.float32), np.repeat(n, 3, axis=0).astype(np.float32), flat.uv,
                     flat.faces),)


@dataclass(frozen=True)
class Joint:
    """A piece of an articulated shape that turns relative to the item: about ``axis`` (unit
    vector, item frame) through ``pivot`` (metres, item frame), by an angle that depends on the
    distance the item has travelled along its trajectory (metres). ``kind='spin'``: a wheel
    rolling without slipping, ``angle = distance / radius``; ``kind='swing'``: a limb,
    ``angle = amplitude * sin(2 pi distance / cycle_m + phase)``. At distance 0 every piece is
    where the shape's mesh has it (rest pose)."""
    name: str
    pivot: tuple
    axis: tuple
    kind: str
    radius: float = 1.0
    amplitude: float = 0.0
    cycle_m: float = 1.0
    phase: float = 0.0

    def angle(self, distance: float) -> float:
        if self.kind == "spin":
            return float(distance) / self.radius
        return self.amplitude * float(np.sin(2 * np.pi * float(distance) / self.cycle_m + self.phase))

    def item_from_part(self, distance: float) -> np.ndarray:
        """(4, 4) float64: the piece's rest-pose coordinates -> the item's, after ``distance`` metres."""
        return tf.rotation_matrix(self.angle(distance), self.axis, point=self.pivot)


def _joints(shape: Shape, parts: dict) -> dict:
    """(role, index in that role's list) -> :class:`Joint` of the pieces of ``shape`` that move
    relative to it: a person's legs and arms swing (opposite phases, one cycle = two steps), a
    rider's shins pedal, every wheel (``tyre`` piece) of a vehicle spins."""
    k = shape.kind
    y_axis = (0.0, 1.0, 0.0)
    if k == "person":
        h = shape.size[0]
        leg_h, torso_h, cycle = 0.47 * h, 0.31 * h, 0.8 * h
        return {("pants", i): Joint(f"leg_{i}", (0.0, s * 0.09, leg_h), y_axis, "swing", amplitude=0.45,
                                    cycle_m=cycle, phase=np.pi * i) for i, s in enumerate((-1, 1))} | \
               {("body", i + 1): Joint(f"arm_{i}", (0.0, s * 0.24, leg_h + torso_h), y_axis, "swing",
                                       amplitude=0.35, cycle_m=cycle, phase=np.pi * (1 - i))
                for i, s in enumerate((-1, 1))}
    if k == "rider":
        seat = 0.95
        return {("pants", i + 1): Joint(f"shin_{i}", (0.25, s * 0.14, seat + 0.05), y_axis, "swing",
                                        amplitude=0.35, cycle_m=4.0, phase=np.pi * i)
                for i, s in enumerate((-1, 1))}
    if k in ("car", "truck", "bus", "bicycle", "motorcycle"):
        out = {}
        for i, m in enumerate(parts.get("tyre", [])):
            v = np.asarray(m.vertices, np.float64)
            lo, hi = v.min(axis=0), v.max(axis=0)
            out[("tyre", i)] = Joint(f"wheel_{i}", tuple(float(c) for c in (lo + hi) / 2), y_axis, "spin",
                                     radius=float(hi[2] - lo[2]) / 2)
        return out
    return {}


@lru_cache(maxsize=512)
def articulated_parts(shape: Shape, material: Material) -> tuple[tuple, tuple]:
    """``(static, moving)`` of an articulated ``shape``: the mesh parts that move with the item
    (per role, as :func:`shape_parts` but without the moving pieces), and ``(Joint, parts)`` for
    each piece that turns relative to it (see :func:`_joints`). Shapes without joints: all static."""
    parts = _parts(shape)
    joints = _joints(shape, parts)
    static = []
    for role, meshes in parts.items():
        rest = [m for i, m in enumerate(meshes) if (role, i) not in joints]
        if rest:
            static.append(_finish(role, rest, part_material(role, material)))
    moving = tuple((j, (_finish(role, [parts[role][i]], part_material(role, material)),))
                   for (role, i), j in joints.items())
    return tuple(static), moving


def part_material(role: str, material: Material) -> Material:
    """The material of a part: the item's own for ``body``, else the role's, varied by the item's seed."""
    if role == "body":
        return material
    m = ROLE_MATERIALS[role]
    return Material(m.texture, m.color, material.seed, m.uv_scale, m.uv_offset)


def shape_parts(shape: Shape, material: Material) -> tuple:
    """The mesh parts of ``shape`` (cached: shapes and materials are frozen, hashable records; a
    mesh file's cache entry is keyed by its size and modification time too, so an edited file is
    read again)."""
    stamp = None
    if shape.kind == "mesh":
        try:
            st = os.stat(shape.mesh)
            stamp = (st.st_size, st.st_mtime_ns)
        except OSError:
            stamp = None                      # reading it says what is wrong
    return _shape_parts(shape, material, stamp)


@lru_cache(maxsize=512)
def _shape_parts(shape: Shape, material: Material, stamp) -> tuple:
    return tuple(_finish(role, meshes, part_material(role, material))
                 for role, meshes in _parts(shape).items())


def unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(a, axis=0, return_index=True, return_inverse=True)`` of a 2-D array (the same
    rows in the same order, the first occurrence of each, the inverse as (N,)), by one stable
    lexsort instead of numpy's structured-row sort (several times faster on small arrays)."""
    order = np.lexsort(a.T[::-1])
    s = a[order]
    new = np.ones(len(a), bool)
    if len(a) > 1:
        new[1:] = (s[1:] != s[:-1]).any(axis=1)
    starts = np.flatnonzero(new)
    inverse = np.empty(len(a), np.intp)
    inverse[order] = np.cumsum(new) - 1
    return s[starts], order[starts], inverse


def hull_points(parts) -> tuple[np.ndarray, np.ndarray]:
    """Unique vertices (N, 3) float64 and edges (E, 2) int of all parts: what a projected
    bounding box (clipped at the near plane) is computed from."""
    verts = np.concatenate([p.vertices for p in parts]).astype(np.float64)
    uniq, _, inv = unique_rows(verts)
    faces = np.concatenate([p.faces for p in parts]) if len(parts) == 1 else np.concatenate(
        [p.faces + off for p, off in zip(parts, np.cumsum([0] + [len(p.vertices) for p in parts[:-1]]))])
    f = inv[faces]
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edges = unique_rows(np.sort(edges, axis=1))[0]
    return uniq, edges
