"""The scene description (``asdflow-scene/1``): what the renderer draws, frozen and serialisable.

A scene is static background geometry, traffic participants with trajectories, an ego vehicle
carrying a camera rig, lighting, a frame rate and a number of frames. It is written by
:mod:`asdflow_gt.render.town` from a seed, or by hand as a YAML or JSON file
(:func:`.scene_io.load_scene` / :func:`.scene_io.save_scene`, chosen by the file's extension).
Every record converts to a plain dict with one generic :func:`.scene_io.scene_to_dict` and back
with :func:`.scene_io.scene_from_dict` (the typed reader :func:`.serde.from_dict`), so a saved scene
reloads into an equal record and re-renders byte-identically. This module holds the records;
:mod:`.scene_io` their files, dict form and hash (its names can still be imported from here).

World frame: x forward along the road, y left, z up (right-handed), metres. An object's own frame
has its origin on the ground under its centre, x forward, y left, z up; its pose at time t is
``translation(xyz(t)) @ rot_z(yaw(t))``. Times are seconds, frame i is at ``t = i / frame_rate_hz``.

File layout (every key is listed; ``[]`` = list)::

    format: asdflow-scene/1
    name: town_0007                  # the capture's sequence name
    seed: 7                          # or null for a hand-written scene
    frame_rate_hz: 10.0
    n_frames: 10
    lighting: {sun_direction: [x, y, z], sun_intensity: 3.0, ambient: 0.35, sky_color: [r, g, b]}
    rig:
      trajectory: {waypoints: [{t: 0.0, xyz: [x, y, z], yaw_deg: 0.0}, ...]}   # the ego vehicle
      cameras: [{name: front, xyz: [1.5, 0, 1.6], yaw_deg: 0, pitch_deg: 0, hfov_deg: 90,
                 width: 480, height: 270}, ...]                               # xyz, yaw in the ego frame
      preset: kitti                  # optional: the cameras of a rig preset where `cameras` is left out
    background: [{class_name: building, shape: SHAPE, material: MATERIAL, xyz: [x, y, z], yaw_deg: 0}, ...]
    objects: [{instance_id: 1, class_name: car, shape: SHAPE, material: MATERIAL,
               trajectory: {waypoints: [...]}, motion: articulated}, ...]   # motion: see MOTIONS

    SHAPE:    {kind: car, size: [4.4, 1.8, 1.5], mesh: null}   # see SHAPE_SIZES; kind 'mesh' reads
              the file ``mesh`` (any format trimesh reads; relative to the scene file), in the object frame
    MATERIAL: {texture: paint, color: [r, g, b], seed: 3, uv_scale: [1.0, 1.0], uv_offset: [0.0, 0.0]}

Required keys: ``name``, ``rig`` with ``trajectory`` and ``cameras``, each camera's ``name``, each
waypoint's ``t`` and ``xyz``, each item's ``class_name`` and ``shape`` (with ``kind``), each object's
``instance_id`` and ``trajectory``. Every other key may be left out and takes the default of its
record below (``frame_rate_hz`` 10, ``n_frames`` 10, ``seed`` null, lighting as above, a plain grey
material, ``xyz`` 0 and ``yaw_deg`` 0 for background items, cameras at (1.5, 0, 1.6) with 90 degrees
and 480x270). Numbers must be numbers (an integer where one is expected), names strings; an error
names the file and the key path (``rig.cameras[0].width: expected an integer, got 'abc'``).
A saved scene writes mesh paths relative to the file.

An object's ``motion`` is ``rigid`` (the default; the key is then left out of written files, so
files and hashes of scenes without articulation are as before) or ``articulated``: the pieces of
its shape that move relative to it (a person's legs and arms, a rider's shins, every vehicle's
wheels; :func:`.meshes.articulated_parts`) turn with the distance it has travelled, and the
renderer writes their per-pixel motion (``next.*`` / ``prev.*``) into the capture.

Keys added later, left out of a file (and of :func:`.scene_io.scene_to_dict`) while at their
defaults, so that files written before them read, hash and render as before: a waypoint's
``pitch_deg`` and ``roll_deg`` (0), a camera's ``fx, fy, cx, cy`` (all four or none; pixels,
OpenCV convention; they replace ``hfov_deg``) and ``rgb_supersampling`` (1: one sample per
pixel; 2..4: the RGB picture anti-aliased from s x s samples per pixel), the rig's ``preset``
(null; ``paper`` or ``kitti``, see :mod:`.rigs`), the lighting's ``sun_color`` ([1, 1, 1]),
``shadows`` (0; 1: the sun casts shadows), ``fog_density`` (0 per metre) and ``fog_color``, a
camera's ``exposure_ev``, ``vignetting`` and ``noise`` (0: no camera model, :mod:`.camera_model`),
a background item's ``bend`` (null; ``[x_end, radius, side]``: a slab or box bent with a curved
street, :mod:`.bend`). Shadows, fog, supersampling and the camera model change the RGB pictures
only, never a ground-truth pass.

Class names are those of the Cityscapes-style table of ``notes/prior-art.md`` (``CLASS_IDS``);
objects must be traffic participants, background items must not. An object exists from its first
to its last waypoint time (inclusive); between waypoints position and yaw are interpolated
linearly, yaw the shorter way round (170 -> -170 degrees turns 20 degrees). Camera yaw 0 looks
forward, 90 left, 180 back, -90 right; pitch > 0 looks up.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..capture.records import Intrinsics
from ..errors import InputError
from ..geometry import CAMERA_AXES_FORWARD, rot_z
from .serde import from_dict

SCENE_FORMAT = "asdflow-scene/1"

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
}

MAX_INSTANCE_ID = 65535      # instance.png is uint16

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
    """Surface look: a procedural ``texture`` (see :mod:`.textures`) times ``color`` (linear RGB
    0..1), variant ``seed``; texture coordinates are ``local_metres / uv_scale + uv_offset``."""
    texture: str = "plain"
    color: tuple = (0.6, 0.6, 0.6)
    seed: int = 0
    uv_scale: tuple = (1.0, 1.0)
    uv_offset: tuple = (0.0, 0.0)

    def __post_init__(self):
        from .textures import TEXTURES
        if self.texture not in TEXTURES:
            raise ValueError(f"texture {self.texture!r} is unknown; known: {', '.join(sorted(TEXTURES))}")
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
_LATER = {"omit_default": True}


@dataclass(frozen=True)
class Waypoint:
    """Position (metres, world), heading (degrees about +z) and, optionally, pitch (degrees, > 0
    nose up) and roll (degrees about the forward axis, > 0 left side up) at time ``t`` (seconds)."""
    t: float
    xyz: tuple
    yaw_deg: float = 0.0
    pitch_deg: float = field(default=0.0, metadata=_LATER)
    roll_deg: float = field(default=0.0, metadata=_LATER)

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
    (:class:`~asdflow_gt.render.bend.Bend`: a curved road or sidewalk)."""
    class_name: str
    shape: Shape
    material: Material = Material()
    xyz: tuple = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    bend: tuple | None = field(default=None, metadata=_LATER)

    def __post_init__(self):
        if self.class_name not in CLASS_IDS or self.class_name in PARTICIPANT_CLASSES + ("sky",):
            raise ValueError(f"background class {self.class_name!r} must be a static class of the table "
                             f"({', '.join(c for c in CLASS_IDS if c not in PARTICIPANT_CLASSES + ('sky',))}; "
                             f"sky is where no item is)")
        _coerce(self, "shape", Shape)
        _coerce(self, "material", Material)
        object.__setattr__(self, "xyz", _vec(self.xyz, 3, "background xyz"))
        object.__setattr__(self, "yaw_deg", float(self.yaw_deg))
        if self.bend is not None:
            from .bend import Bend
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
        _coerce(self, "shape", Shape)
        _coerce(self, "material", Material)
        _coerce(self, "trajectory", Trajectory)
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
    :mod:`.camera_model`; all 0, the default, leave the frames as rendered).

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
    fx: float | None = field(default=None, metadata=_LATER)
    fy: float | None = field(default=None, metadata=_LATER)
    cx: float | None = field(default=None, metadata=_LATER)
    cy: float | None = field(default=None, metadata=_LATER)
    rgb_supersampling: int = field(default=1, metadata=_LATER)
    exposure_ev: float = field(default=0.0, metadata=_LATER)
    vignetting: float = field(default=0.0, metadata=_LATER)
    noise: float = field(default=0.0, metadata=_LATER)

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
class Rig:
    """The ego vehicle's trajectory and the cameras it carries: ``cameras`` as listed, or, where the
    list is left out (empty), those of ``preset`` (a name of :data:`.rigs.RIG_PRESETS`: ``paper``,
    ``kitti``). A rig made from a preset keeps its name; a listed camera set wins over the preset."""
    trajectory: Trajectory
    cameras: tuple = field(default=(), metadata={"items": CameraSpec})
    preset: str | None = field(default=None, metadata=_LATER)

    def __post_init__(self):
        _coerce(self, "trajectory", Trajectory)
        cams = tuple(c if isinstance(c, CameraSpec) else CameraSpec(**c) for c in self.cameras)
        if self.preset is not None:
            from .rigs import preset_cameras
            if not cams:
                cams = preset_cameras(self.preset)
            else:
                preset_cameras(self.preset)      # the name is checked even where cameras are listed
        if not cams:
            raise ValueError("the rig needs at least one camera (or a preset)")
        names = [c.name for c in cams]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be unique, got {names}")
        object.__setattr__(self, "cameras", cams)

    def camera(self, name: str) -> CameraSpec:
        for c in self.cameras:
            if c.name == name:
                return c
        raise InputError(f"unknown camera {name!r}; the rig has {', '.join(c.name for c in self.cameras)}")


@dataclass(frozen=True)
class Lighting:
    """A sun (directional light travelling along ``-sun_direction``, of ``sun_color``), ambient
    light, sky colour; the sun's cast ``shadows`` (0 or 1) and fog (``fog_density`` per metre of
    z-depth, 0 = none, towards ``fog_color``) in the RGB pictures only."""
    sun_direction: tuple = (0.4, 0.3, 0.85)
    sun_intensity: float = 3.0
    ambient: float = 0.35
    sky_color: tuple = (0.62, 0.75, 0.92)
    sun_color: tuple = field(default=(1.0, 1.0, 1.0), metadata=_LATER)
    shadows: int = field(default=0, metadata=_LATER)
    fog_density: float = field(default=0.0, metadata=_LATER)
    fog_color: tuple = field(default=(0.75, 0.78, 0.8), metadata=_LATER)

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


@dataclass(frozen=True)
class Scene:
    """A whole sequence to render (see the module docstring for the file layout)."""
    name: str
    rig: Rig
    background: tuple = field(default=(), metadata={"items": StaticItem})
    objects: tuple = field(default=(), metadata={"items": SceneObject})
    frame_rate_hz: float = 10.0
    n_frames: int = 10
    lighting: Lighting = Lighting()
    seed: int | None = None
    format: str = field(default=SCENE_FORMAT)

    def __post_init__(self):
        if self.format != SCENE_FORMAT:
            raise ValueError(f"format must be {SCENE_FORMAT!r}, got {self.format!r}")
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise ValueError(f"scene name must be a plain file name, got {self.name!r}")
        _coerce(self, "rig", Rig)
        _coerce(self, "lighting", Lighting)
        bg = tuple(b if isinstance(b, StaticItem) else StaticItem(**b) for b in self.background)
        objs = tuple(o if isinstance(o, SceneObject) else SceneObject(**o) for o in self.objects)
        ids = [o.instance_id for o in objs]
        if len(set(ids)) != len(ids):
            raise ValueError("instance ids must be unique")
        object.__setattr__(self, "background", bg)
        object.__setattr__(self, "objects", objs)
        if not self.frame_rate_hz > 0:
            raise ValueError(f"frame_rate_hz must be positive, got {self.frame_rate_hz}")
        object.__setattr__(self, "frame_rate_hz", float(self.frame_rate_hz))
        if int(self.n_frames) < 2:
            raise ValueError(f"n_frames must be at least 2, got {self.n_frames}")
        object.__setattr__(self, "n_frames", int(self.n_frames))
        if self.seed is not None:
            object.__setattr__(self, "seed", int(self.seed))
        t_last = (self.n_frames - 1) / self.frame_rate_hz
        if not (self.rig.trajectory.exists(0.0) and self.rig.trajectory.exists(t_last)):
            raise ValueError(f"the rig trajectory must cover t = 0 .. {t_last} s (all frames)")

    def time(self, frame: int) -> float:
        return frame / self.frame_rate_hz

    @staticmethod
    def frame_name(frame: int) -> str:
        return f"{frame:06d}"

    def world_from_camera(self, camera: str, frame: int) -> np.ndarray:
        return self.rig.trajectory.pose(self.time(frame)) @ self.rig.camera(camera).ego_from_camera

    def with_overrides(self, *, n_frames: int | None = None, cameras=None,
                       resolution: tuple[int, int] | None = None, camera_model: dict | None = None) -> "Scene":
        """The same scene with fewer/more frames, a subset of cameras, every camera resized, or
        every camera's model set (``camera_model``: some of ``exposure_ev``, ``vignetting``, ``noise``)."""
        rig = self.rig
        if cameras:
            rig = dataclasses.replace(rig, cameras=tuple(rig.camera(c) for c in cameras))
        if resolution:
            w, h = resolution
            rig = dataclasses.replace(rig, cameras=tuple(c.resized(w, h) for c in rig.cameras))
        if camera_model:
            from .camera_model import CAMERA_MODEL_KEYS
            unknown = sorted(set(camera_model) - set(CAMERA_MODEL_KEYS))
            if unknown:
                raise ValueError(f"camera model: unknown keys {unknown}; known: {', '.join(CAMERA_MODEL_KEYS)}")
            rig = dataclasses.replace(rig, cameras=tuple(dataclasses.replace(c, **camera_model) for c in rig.cameras))
        return dataclasses.replace(self, rig=rig, n_frames=self.n_frames if n_frames is None else n_frames)


def _coerce(record, name: str, cls) -> None:
    """Field ``name`` of a record under construction as a ``cls`` record (given one, or a mapping)."""
    v = getattr(record, name)
    if not isinstance(v, cls):
        if not isinstance(v, dict):
            raise ValueError(f"{name}: expected a mapping, got {type(v).__name__}")
        object.__setattr__(record, name, from_dict(cls, v, name))


#: names of :mod:`.scene_io` that can still be imported from this module
_SCENE_IO = ("load_scene", "save_scene", "scene_from_dict", "scene_hash", "scene_to_dict")


def __getattr__(name: str):
    """``from asdflow_gt.render.scene import load_scene`` (and the rest of :data:`_SCENE_IO`) keeps
    working: they live in :mod:`.scene_io`, which imports this module (so it is looked up lazily)."""
    if name in _SCENE_IO:
        from . import scene_io
        return getattr(scene_io, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["CLASS_IDS", "MAX_INSTANCE_ID", "MOTIONS", "PARTICIPANT_CLASSES", "SCENE_FORMAT", "SHAPE_SIZES", "SKY_ID",
           "CameraSpec", "Lighting", "Material", "Rig", "Scene", "SceneObject", "Shape", "StaticItem",
           "Trajectory", "Waypoint", "placement"]
