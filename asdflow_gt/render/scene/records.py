"""The records of a scene description: shapes, materials, trajectories, background items,
traffic participants, cameras and lighting (frozen, validated, serialisable; the file layout is in
the package's docstring, :mod:`asdflow_gt.render.scene`).

Conventions: world frame x forward along the road, y left, z up (right-handed), metres; an
object's pose at time t is ``placement(xyz(t), yaw(t), pitch(t), roll(t))``; cameras are OpenCV
(x right, y down, z forward) with the centre of pixel (u, v) at (u, v).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ...capture.records import Intrinsics
from ...geometry import CAMERA_AXES_FORWARD, rot_z
from .bend import Bend
from .serde import from_dict

#: semantic ids (Cityscapes-style, as in the paper's data); also the class ids of objects.
CLASS_IDS = {"road": 7, "sidewalk": 8, "building": 11, "wall": 12, "fence": 13, "pole": 18,
             "traffic light": 19, "traffic sign": 20, "vegetation": 21, "terrain": 22, "sky": 23,
             "person": 24, "rider": 25, "car": 26, "truck": 27, "bus": 28, "caravan": 29,
             "trailer": 30, "train": 31, "motorcycle": 32, "bicycle": 33}
PARTICIPANT_CLASSES = ("person", "rider", "car", "truck", "bus", "caravan", "trailer", "train",
                       "motorcycle", "bicycle")
SKY_ID = CLASS_IDS["sky"]

#: shape kind -> the meaning of its ``size`` (metres). Generic primitives are centred on their
#: origin; the named kinds stand on the ground (origin under their centre, x forward).
SHAPE_SIZES = {
    "box": ("length_x", "width_y", "height_z"),
    "sphere": ("radius",),
    "cylinder": ("radius", "height_z"),
    "plane": ("length_x", "width_y"),          # a rectangle in the z = 0 plane, seen from both sides
    "slab": ("length_x", "width_y", "thickness"),   # a box whose top face is at z = 0
    "car": ("length", "width", "height"),
    "truck": ("length", "width", "height"),
    "bus": ("length", "width", "height"),
    "person": ("height",),
    "rider": ("height",),                      # a person sitting on a bicycle/motorcycle saddle
    "bicycle": ("length", "height"),
    "motorcycle": ("length", "height"),
    "building": ("length", "width", "height"),
    "tree": ("trunk_height", "crown_radius"),
    "pole": ("height",),
    "mesh": (),
    # facade relief and street furniture (towns generated since these kinds exist; the front of a
    # townhouse, storefront and balcony stack is its -y face)
    "townhouse": ("length", "width", "height", "floor_height", "reveal"),
    "storefront": ("length", "width", "height", "floor_height", "reveal"),
    "balconies": ("length", "depth", "floor_height", "floors"),
    "bench": ("length",),
    "bollard": ("height",),
    "planter": ("length", "width", "height"),
    "hedge": ("length", "width", "height"),
}

MAX_INSTANCE_ID = 65535      # instance.png is uint16

#: the procedural textures a material may name (drawn by :mod:`asdflow_gt.render.town.textures`)
TEXTURE_NAMES = ("asphalt", "road", "crosswalk", "sidewalk", "facade", "brick", "concrete", "grass", "foliage",
                 "bark", "paint", "glass", "tyre", "cloth", "skin", "metal", "sign", "plain", "plaster")

#: the CameraSpec fields of the optional camera model (:mod:`asdflow_gt.render.finish`), and the
#: value that leaves an image unchanged
CAMERA_MODEL_KEYS = {"exposure_ev": 0.0, "vignetting": 0.0, "noise": 0.0}

#: how an object's shape moves: with its pose alone, or with its articulated pieces turning too
MOTIONS = ("rigid", "articulated")


def _vec(x, n: int, name: str) -> tuple:
    if isinstance(x, (str, bytes)):
        raise ValueError(f"{name}: expected {n} numbers, got {x!r}")
    try:
        t = tuple(float(v) for v in x)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {n} numbers, got {x!r}") from None
    if len(t) != n or not all(np.isfinite(t)):
        raise ValueError(f"{name}: expected {n} finite numbers, got {x!r}")
    return t


@dataclass(frozen=True)
class Shape:
    """Geometry of an item in its own frame: ``kind`` (a key of ``SHAPE_SIZES``), ``size`` in
    metres, ``mesh`` a file path for kind ``'mesh'``."""
    kind: str
    size: tuple = ()
    mesh: str | None = None

    def __post_init__(self):
        if self.kind not in SHAPE_SIZES:
            raise ValueError(f"shape kind {self.kind!r} is unknown; known: {', '.join(SHAPE_SIZES)}")
        size = _vec(self.size, len(SHAPE_SIZES[self.kind]), f"{self.kind} size "
                    f"({', '.join(SHAPE_SIZES[self.kind]) or 'none'})")
        if any(s <= 0 for s in size):
            raise ValueError(f"{self.kind} size must be positive, got {size}")
        object.__setattr__(self, "size", size)
        if (self.kind == "mesh") != (self.mesh is not None):
            raise ValueError("a 'mesh' file is given exactly for shapes of kind 'mesh'")


@dataclass(frozen=True)
class Material:
    """Surface look: a procedural ``texture`` (see :mod:`asdflow_gt.render.town.textures`) times ``color`` (linear RGB
    0..1), variant ``seed``; texture coordinates are ``local_metres / uv_scale + uv_offset``."""
    texture: str = "plain"
    color: tuple = (0.6, 0.6, 0.6)
    seed: int = 0
    uv_scale: tuple = (1.0, 1.0)
    uv_offset: tuple = (0.0, 0.0)

    def __post_init__(self):
        if self.texture not in TEXTURE_NAMES:
            raise ValueError(f"texture {self.texture!r} is unknown; known: {', '.join(sorted(TEXTURE_NAMES))}")
        c = _vec(self.color, 3, "material color")
        if not all(0.0 <= v <= 1.0 for v in c):
            raise ValueError(f"material color must be in 0..1, got {c}")
        object.__setattr__(self, "color", c)
        object.__setattr__(self, "seed", int(self.seed))
        s = _vec(self.uv_scale, 2, "material uv_scale")
        if any(v == 0 for v in s):
            raise ValueError("material uv_scale must be non-zero")
        object.__setattr__(self, "uv_scale", s)
        object.__setattr__(self, "uv_offset", _vec(self.uv_offset, 2, "material uv_offset"))


#: metadata of a field added after a format's first files: left out of the dict while at its default
#: (:func:`asdflow_gt.io.to_dict`), so older files and their hashes stay as they were
LATER = {"omit_default": True}


@dataclass(frozen=True)
class Waypoint:
    """Position (metres, world), heading (degrees about +z) and, optionally, pitch (degrees, > 0
    nose up) and roll (degrees about the forward axis, > 0 left side up) at time ``t`` (seconds)."""
    t: float
    xyz: tuple
    yaw_deg: float = 0.0
    pitch_deg: float = field(default=0.0, metadata=LATER)
    roll_deg: float = field(default=0.0, metadata=LATER)

    def __post_init__(self):
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "xyz", _vec(self.xyz, 3, "waypoint xyz"))
        for k in ("yaw_deg", "pitch_deg", "roll_deg"):
            object.__setattr__(self, k, float(getattr(self, k)))
        if not all(np.isfinite(v) for v in (self.t, self.yaw_deg, self.pitch_deg, self.roll_deg)):
            raise ValueError("waypoint t, yaw_deg, pitch_deg and roll_deg must be finite")
        if abs(self.pitch_deg) >= 90 or abs(self.roll_deg) >= 90:
            raise ValueError(f"waypoint pitch_deg and roll_deg must be within +-90, got "
                             f"{self.pitch_deg}, {self.roll_deg}")


@dataclass(frozen=True)
class Trajectory:
    """Piecewise-linear motion through ``waypoints`` (strictly increasing times); yaw turns the
    shorter way between two waypoints (170 -> -170 deg is a 20 deg turn). The item exists from the
    first to the last waypoint time; a single waypoint = exists only at that time."""
    waypoints: tuple = field(metadata={"items": Waypoint})

    def __post_init__(self):
        wps = tuple(w if isinstance(w, Waypoint) else Waypoint(**w) for w in self.waypoints)
        if not wps:
            raise ValueError("a trajectory needs at least one waypoint")
        ts = [w.t for w in wps]
        if any(b <= a for a, b in zip(ts[:-1], ts[1:])):
            raise ValueError(f"waypoint times must increase strictly, got {ts}")
        object.__setattr__(self, "waypoints", wps)

    @classmethod
    def constant(cls, xyz, yaw_deg: float, speed_mps: float, t0: float, t1: float) -> "Trajectory":
        """Straight motion at constant speed along the heading, from time t0 to t1."""
        a = np.deg2rad(yaw_deg)
        d = np.array([np.cos(a), np.sin(a), 0.0]) * speed_mps * (t1 - t0)
        p0 = tuple(float(v) for v in xyz)
        p1 = tuple(float(v) for v in np.asarray(p0) + d)
        return cls((Waypoint(t0, p0, yaw_deg), Waypoint(t1, p1, yaw_deg)))

    def exists(self, t: float) -> bool:
        return self.waypoints[0].t <= t <= self.waypoints[-1].t

    def distance(self, t: float) -> float:
        """Metres travelled along the waypoints from the first one to time ``t`` (clamped to the
        trajectory's times): what an articulated object's wheels and limbs turn with."""
        wps = self.waypoints
        total = 0.0
        for a, b in zip(wps[:-1], wps[1:]):
            if t <= a.t:
                break
            f = min(1.0, (t - a.t) / (b.t - a.t))
            total += f * float(np.linalg.norm(np.subtract(b.xyz, a.xyz)))
        return total

    def pose(self, t: float) -> np.ndarray | None:
        """``world_from_object`` (4, 4) at time t, or None where the item does not exist."""
        if not self.exists(t):
            return None
        wps = self.waypoints
        k = max(0, min(len(wps) - 2, int(np.searchsorted([w.t for w in wps], t, side="right")) - 1))
        if len(wps) == 1:
            w = wps[0]
            xyz, yaw, pitch, roll = np.asarray(w.xyz), w.yaw_deg, w.pitch_deg, w.roll_deg
        else:
            a, b = wps[k], wps[k + 1]
            f = (t - a.t) / (b.t - a.t)
            xyz = (1 - f) * np.asarray(a.xyz) + f * np.asarray(b.xyz)
            turn = (b.yaw_deg - a.yaw_deg + 180.0) % 360.0 - 180.0     # the shorter way round
            yaw = a.yaw_deg + f * turn
            pitch = (1 - f) * a.pitch_deg + f * b.pitch_deg
            roll = (1 - f) * a.roll_deg + f * b.roll_deg
        return placement(xyz, yaw, pitch, roll)


def placement(xyz, yaw_deg: float, pitch_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """``translation(xyz) @ rot_z(yaw) @ rot_y(-pitch) @ rot_x(roll)`` (pitch > 0 turns +x towards
    +z, roll > 0 turns +y towards +z)."""
    m = np.eye(4)
    p = np.deg2rad(pitch_deg)
    rot_pitch = np.array([[np.cos(p), 0.0, -np.sin(p)], [0.0, 1.0, 0.0], [np.sin(p), 0.0, np.cos(p)]])
    r = np.deg2rad(roll_deg)
    rot_roll = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(r), -np.sin(r)], [0.0, np.sin(r), np.cos(r)]])
    m[:3, :3] = rot_z(np.deg2rad(yaw_deg)) @ rot_pitch @ rot_roll
    m[:3, 3] = xyz
    return m


@dataclass(frozen=True)
class StaticItem:
    """A piece of the static world (background): its semantic class, shape, material and pose;
    optionally ``bend`` ``(x_end, radius, side)``: the item (a ``slab`` or ``box``), placed by its
    pose in a straight street frame, is bent with that street into an arc
    (:class:`~asdflow_gt.render.scene.bend.Bend`: a curved road or sidewalk)."""
    class_name: str
    shape: Shape
    material: Material = Material()
    xyz: tuple = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    bend: tuple | None = field(default=None, metadata=LATER)

    def __post_init__(self):
        if self.class_name not in CLASS_IDS or self.class_name in PARTICIPANT_CLASSES + ("sky",):
            raise ValueError(f"background class {self.class_name!r} must be a static class of the table "
                             f"({', '.join(c for c in CLASS_IDS if c not in PARTICIPANT_CLASSES + ('sky',))}; "
                             f"sky is where no item is)")
        coerce_record(self, "shape", Shape)
        coerce_record(self, "material", Material)
        object.__setattr__(self, "xyz", _vec(self.xyz, 3, "background xyz"))
        object.__setattr__(self, "yaw_deg", float(self.yaw_deg))
        if self.bend is not None:
            b = Bend(*_vec(self.bend, 3, "background bend (x_end, radius, side)"))
            if self.shape.kind not in ("slab", "box"):
                raise ValueError(f"background bend: only slab and box items bend, not {self.shape.kind!r}")
            object.__setattr__(self, "bend", b.to_tuple())

    @property
    def world_from_item(self) -> np.ndarray:
        return placement(self.xyz, self.yaw_deg)


@dataclass(frozen=True)
class SceneObject:
    """A traffic participant: instance id (1..65535), class, shape, material, trajectory and
    motion (``MOTIONS``: 'rigid', or 'articulated' for pieces turning relative to it)."""
    instance_id: int
    class_name: str
    shape: Shape
    trajectory: Trajectory
    material: Material = Material()
    motion: str = "rigid"

    def __post_init__(self):
        if not 1 <= int(self.instance_id) <= MAX_INSTANCE_ID:
            raise ValueError(f"instance_id must be 1..{MAX_INSTANCE_ID}, got {self.instance_id}")
        object.__setattr__(self, "instance_id", int(self.instance_id))
        if self.class_name not in PARTICIPANT_CLASSES:
            raise ValueError(f"object {self.instance_id}: class {self.class_name!r} is not a traffic "
                             f"participant ({', '.join(PARTICIPANT_CLASSES)})")
        coerce_record(self, "shape", Shape)
        coerce_record(self, "material", Material)
        coerce_record(self, "trajectory", Trajectory)
        if self.motion not in MOTIONS:
            raise ValueError(f"object {self.instance_id}: motion must be one of {', '.join(MOTIONS)}, "
                             f"got {self.motion!r}")

    @property
    def class_id(self) -> int:
        return CLASS_IDS[self.class_name]


@dataclass(frozen=True)
class CameraSpec:
    """One camera of the rig: pose in the ego frame, horizontal field of view, image size, and
    optionally a camera model for its RGB frames (``exposure_ev``, ``vignetting``, ``noise``: see
    :mod:`asdflow_gt.render.finish`; all 0, the default, leave the frames as rendered).

    The principal point is the image centre ``((W - 1) / 2, (H - 1) / 2)``, square pixels, unless
    ``fx, fy, cx, cy`` (pixels, OpenCV: the centre of pixel (u, v) is at (u, v)) are all given:
    then they are the intrinsics and ``hfov_deg`` is not used (a calibrated camera, e.g. KITTI's)."""
    name: str
    xyz: tuple = (1.5, 0.0, 1.6)
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    hfov_deg: float = 90.0
    width: int = 480
    height: int = 270
    fx: float | None = field(default=None, metadata=LATER)
    fy: float | None = field(default=None, metadata=LATER)
    cx: float | None = field(default=None, metadata=LATER)
    cy: float | None = field(default=None, metadata=LATER)
    rgb_supersampling: int = field(default=1, metadata=LATER)
    exposure_ev: float = field(default=0.0, metadata=LATER)
    vignetting: float = field(default=0.0, metadata=LATER)
    noise: float = field(default=0.0, metadata=LATER)

    def __post_init__(self):
        if not self.name or not str(self.name).replace("_", "").replace("-", "").isalnum():
            raise ValueError(f"camera name must be letters, digits, '-' or '_', got {self.name!r}")
        object.__setattr__(self, "xyz", _vec(self.xyz, 3, f"camera {self.name} xyz"))
        for k in ("yaw_deg", "pitch_deg", "hfov_deg"):
            object.__setattr__(self, k, float(getattr(self, k)))
        if not 1.0 <= self.hfov_deg <= 170.0:
            raise ValueError(f"camera {self.name}: hfov_deg must be 1..170, got {self.hfov_deg}")
        if int(self.width) < 2 or int(self.height) < 2:
            raise ValueError(f"camera {self.name}: image size must be at least 2x2")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "rgb_supersampling", int(self.rgb_supersampling))
        if not 1 <= self.rgb_supersampling <= 4:
            raise ValueError(f"camera {self.name}: rgb_supersampling must be 1..4, got {self.rgb_supersampling}")
        for k, lo, hi in (("exposure_ev", -8.0, 8.0), ("vignetting", 0.0, 1.0), ("noise", 0.0, 0.5)):
            v = float(getattr(self, k))
            if not lo <= v <= hi:      # also NaN
                raise ValueError(f"camera {self.name}: {k} must be {lo:g}..{hi:g}, got {getattr(self, k)}")
            object.__setattr__(self, k, v)
        given = [getattr(self, k) is not None for k in ("fx", "fy", "cx", "cy")]
        if any(given) and not all(given):
            raise ValueError(f"camera {self.name}: give all of fx, fy, cx, cy or none")
        if all(given):
            for k in ("fx", "fy", "cx", "cy"):
                object.__setattr__(self, k, float(getattr(self, k)))
            if not (self.fx > 0 and self.fy > 0 and np.isfinite([self.fx, self.fy, self.cx, self.cy]).all()):
                raise ValueError(f"camera {self.name}: fx and fy must be positive, all four finite")

    @property
    def calibrated(self) -> bool:
        """True where the intrinsics are given as fx, fy, cx, cy (not by ``hfov_deg``)."""
        return self.fx is not None

    @property
    def intrinsics(self) -> Intrinsics:
        if self.calibrated:
            K = np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
            return Intrinsics(self.width, self.height, K)
        f = (self.width / 2.0) / np.tan(np.deg2rad(self.hfov_deg) / 2.0)
        K = np.array([[f, 0.0, (self.width - 1) / 2.0], [0.0, f, (self.height - 1) / 2.0], [0.0, 0.0, 1.0]])
        return Intrinsics(self.width, self.height, K)

    def resized(self, width: int, height: int) -> "CameraSpec":
        """The camera with another image size and the same field of view: a calibrated camera's
        fx, fy, cx, cy scale with the image (pixel-centre convention: ``(c + 0.5) * s - 0.5``)."""
        if not self.calibrated:
            return dataclasses.replace(self, width=width, height=height)
        sx, sy = width / self.width, height / self.height
        return dataclasses.replace(self, width=width, height=height, fx=self.fx * sx, fy=self.fy * sy,
                                   cx=(self.cx + 0.5) * sx - 0.5, cy=(self.cy + 0.5) * sy - 0.5)

    @property
    def ego_from_camera(self) -> np.ndarray:
        """OpenCV camera -> ego frame (x forward, y left, z up)."""
        m = placement(self.xyz, self.yaw_deg, self.pitch_deg)
        m[:3, :3] = m[:3, :3] @ CAMERA_AXES_FORWARD
        return m


@dataclass(frozen=True)
class Lighting:
    """A sun (directional light travelling along ``-sun_direction``, of ``sun_color``), ambient
    light, sky colour; the sun's cast ``shadows`` (0 or 1) and fog (``fog_density`` per metre of
    z-depth, 0 = none, towards ``fog_color``) in the RGB pictures only."""
    sun_direction: tuple = (0.4, 0.3, 0.85)
    sun_intensity: float = 3.0
    ambient: float = 0.35
    sky_color: tuple = (0.62, 0.75, 0.92)
    sun_color: tuple = field(default=(1.0, 1.0, 1.0), metadata=LATER)
    shadows: int = field(default=0, metadata=LATER)
    fog_density: float = field(default=0.0, metadata=LATER)
    fog_color: tuple = field(default=(0.75, 0.78, 0.8), metadata=LATER)

    def __post_init__(self):
        object.__setattr__(self, "sun_color", _vec(self.sun_color, 3, "sun_color"))
        object.__setattr__(self, "fog_color", _vec(self.fog_color, 3, "fog_color"))
        if not (all(0 <= v <= 1 for v in self.sun_color) and all(0 <= v <= 1 for v in self.fog_color)):
            raise ValueError("sun_color and fog_color must be in 0..1")
        if self.shadows not in (0, 1):
            raise ValueError(f"shadows must be 0 or 1, got {self.shadows!r}")
        object.__setattr__(self, "shadows", int(self.shadows))
        object.__setattr__(self, "fog_density", float(self.fog_density))
        if not 0.0 <= self.fog_density < 1.0:
            raise ValueError(f"fog_density must be 0 .. 1 per metre, got {self.fog_density}")
        d = np.asarray(_vec(self.sun_direction, 3, "sun_direction"))
        if np.linalg.norm(d) == 0:
            raise ValueError("sun_direction must be non-zero")
        object.__setattr__(self, "sun_direction", tuple(float(v) for v in d))
        object.__setattr__(self, "sky_color", _vec(self.sky_color, 3, "sky_color"))
        object.__setattr__(self, "sun_intensity", float(self.sun_intensity))
        object.__setattr__(self, "ambient", float(self.ambient))


def coerce_record(record, name: str, cls) -> None:
    """Field ``name`` of a record under construction as a ``cls`` record (given one, or a mapping)."""
    v = getattr(record, name)
    if not isinstance(v, cls):
        if not isinstance(v, dict):
            raise ValueError(f"{name}: expected a mapping, got {type(v).__name__}")
        object.__setattr__(record, name, from_dict(cls, v, name))


__all__ = ["CAMERA_MODEL_KEYS", "CLASS_IDS", "MAX_INSTANCE_ID", "MOTIONS", "PARTICIPANT_CLASSES", "SHAPE_SIZES",
           "SKY_ID", "TEXTURE_NAMES", "CameraSpec", "Lighting", "Material", "SceneObject", "Shape", "StaticItem",
           "Trajectory", "Waypoint", "placement"]
