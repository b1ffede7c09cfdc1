"""The ground-truth sample (``asdflow-sample/1``): the record, its one codec (Sample <-> bytes)
and the sample-directory files.

A sample is stored as *members* ``{extension: bytes}`` of its key ``{sequence}/{camera}/{frame}``;
a sample directory holds each member as the file ``{root}/{key}.{extension}``, a shard as the tar
member of that name (WebDataset convention). :func:`encode_sample` and :func:`decode_entry`
are the only places that turn a sample into bytes and back; every reader and writer of the
project (sample directories, shards, splits, exports, verify) goes through them.

Extensions (:data:`EXTENSIONS`, in this order):

* ``flow.exr``  every layer as named channels (flow float32 pixels, depth float32 metres, masks and
  ids uint32; lossless,
  boxed ZSTD by default, :data:`DEFAULT_COMPRESSION` / :data:`DEFAULT_LAYOUT`); ``meta.json`` (canonical JSON); ``rgb.png`` (frame t, 8-bit RGB) and, at
  a sequence end, ``rgb1.png`` (frame t+1).
* Backward samples (t+1 -> t, pixels of frame t+1) are stored under the key of frame t+1 as
  ``backward.flow.exr`` / ``backward.meta.json``.

A sample directory's files are written to temporary names beside their targets and renamed into
place only when every one of them is complete, one by one, meta.json last
(:func:`asdflow_gt.io.files.write_files`): no file is ever half-written, and a failed write (a
full disk) leaves an earlier sample of the key as it was. The renames are not one step: a run
stopped between two of them leaves the new flow beside the earlier meta.json, and a member the
new sample lacks (an earlier ``rgb1.png``) stays. The commands write into a staging folder and
move it into place only when the whole run succeeded (:mod:`asdflow_gt.io.staging`).
"""
from __future__ import annotations

import io
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import InputError
from .io.exr import Expect, read_header, read_parts, write_channels, write_parts
from .io.files import read_png, write_files
from .io.headers import pixel_limit
from .io.jsonio import json_bytes, parse_json, text_limit
from .io.schemas import NAME, Absent, Any, Bool, Field, Fields, Int, List, Matrix, Nullable, Number, Str, validate
from .schema import (DIRECTION_INFIX, DIRECTIONS, NUM_LEVELS, SAMPLE_FORMAT, channel_dtype, check_direction,
                     full_channels, level_channels)

_EDGES = List(Fields({"occluder": Field(Int(1), doc="instance id of the object in front"),
                      "occluded": Field(Int(1), doc="instance id of the object behind"),
                      "pixels": Field(Int(0), doc="overlap pixels")}))
_OBJECT_LEVEL = Int(1, NUM_LEVELS - 1)
#: a sample's ``meta.json`` (see docs/sample-format.md): what every reader checks right after
#: parsing it; other keys are allowed (``implied_edges`` of older samples among them)
META_JSON = Fields({
    "format": Field(Str(choices=(SAMPLE_FORMAT,)), SAMPLE_FORMAT, doc="the format"),
    "sequence": Field(NAME, doc="the sample's sequence"),
    "camera": Field(NAME, doc="its camera"),
    "frame": Field(Str(nonempty=True), doc="frame t (the pixels)"),
    "frame_target": Field(Str(nonempty=True), doc="the frame the pixels move to"),
    "direction": Field(Str(choices=DIRECTIONS), Absent("the stored one"), doc="forward (t -> t+1) or backward"),
    "image_size": Field(List(Int(1), length=2, about="[W, H], two positive integers"), Absent("the channels'"),
                        doc="the channels' width and height"),
    "intrinsics": Field(Fields({"K": Field(Matrix(3, 3), doc="frame t's camera matrix"),
                                "K_target": Field(Matrix(3, 3), doc="the target frame's")}), {}, doc="the cameras"),
    "world_from_camera": Field(Fields({"t": Field(Matrix(4, 4), doc="camera pose at frame t"),
                                       "t_target": Field(Matrix(4, 4), doc="at the target frame")}), {},
                               doc="the camera poses"),
    "levels": Field(List(Int(0, NUM_LEVELS - 1), min_len=1, about=f"a non-empty list of integers in 0..{NUM_LEVELS - 1}"), doc="the levels present, 0 first, increasing"),
    "objects": Field(List(Fields({
        "instance_id": Field(Int(1), doc="the object's instance id"),
        "class_id": Field(Int(0), doc="its class id"),
        "class_name": Field(Str(), "", doc="the capture's name of the class"),
        "level": Field(Nullable(_OBJECT_LEVEL), doc="its level (null if not stratified)"),
        "amodal_pixels": Field(Int(0), doc="pixels of its amodal mask"),
        "visible_pixels": Field(Int(0), doc="pixels of its visible part"),
        "occluded_pixels": Field(Int(0), doc="amodal - visible"),
        "valid_pixels": Field(Int(0), Absent("not checked"), doc="pixels with defined flow"),
        "has_pose_t1": Field(Bool(), Absent("not recorded"), doc="whether it has a pose at the target frame"),
        "bbox": Field(List(Int(0), length=4, about="[x0, y0, x1, y1), four non-negative integers"),
                      doc="its amodal box, exclusive ends"),
        "excluded": Field(Str(), Absent("not excluded"), doc="why it takes no part in the levels"),
        "dropped_level": Field(Int(1), Absent("not dropped"), doc="the level it would have had, beyond the last"),
        "motion": Field(Str(choices=("per-pixel",)), Absent("rigid"), doc="`per-pixel` for a non-rigid object"),
    })), doc="every object with depth in this camera frame"),
    "occlusion_edges": Field(_EDGES, [], doc="the occlusion graph's edges"),
    "broken_cycle_edges": Field(_EDGES, [], doc="the edges the greedy cycle rule left out"),
    "dropped_objects": Field(List(Fields({"instance_id": Field(Int(1), doc="the dropped object"),
                                          "level": Field(Int(1), doc="the level it would have had")})), [],
                             doc="objects beyond the last level"),
    "noc_tolerance": Field(Fields({"relative": Field(Number(lo=0), doc="relative depth tolerance of `full.noc`"),
                                   "absolute_m": Field(Number(lo=0), doc="absolute, in metres")}), {},
                           doc="the tolerance of `full.noc`"),
    "generator": Field(Fields({
        "name": Field(Str(), "", doc="the program"), "version": Field(Str(), "", doc="its version"),
        "seed": Field(Any(), None, doc="the capture's seed"),
        "config_hash": Field(Nullable(Str()), None, doc="hash of the options and the capture's config"),
        "options": Field(Fields({"levels": Field(Int(2, NUM_LEVELS), NUM_LEVELS, doc="levels kept (`--levels`)")}),
                         {}, doc="the flow options"),
    }), {}, doc="what made the sample"),
})

#: member extensions of a key, in the order they are written
EXTENSIONS = ("flow.exr", "meta.json", "rgb.png", "rgb1.png", "backward.flow.exr", "backward.meta.json")
#: how a sample's EXR holds its channels: every level over the whole image, or each in its box
LAYOUTS = ("boxed", "single")
DEFAULT_LAYOUT = "boxed"
DEFAULT_COMPRESSION = "zstd"
#: the name of a boxed file's first part (``full.*`` and ``M0.*`` over the whole image)
FIRST_PART = "full"


@dataclass(frozen=True, eq=False)
class Sample:
    """One camera, one frame pair. ``channels`` maps the EXR channel names of the sample spec to
    (H, W) arrays (u, v float32 pixels; depth, depth1 float32 metres, 0 = none; masks and ids
    uint32); ``meta`` is the meta.json dict; ``rgb`` (H, W, 3) uint8 frame t, ``rgb1`` frame t+1
    (only at a sequence end). Every layer has its ``depth`` and ``depth1`` channels, or none does
    (a sample written before they were part of the format): :attr:`has_depth`.

    Samples compare and hash by identity (they hold arrays): compare two with
    ``a.key == b.key and a.meta == b.meta and all(np.array_equal(a.channels[c], b.channels[c]) ...)``."""
    sequence: str
    camera: str
    frame: str
    channels: dict
    meta: dict
    direction: str = "forward"
    rgb: np.ndarray | None = None
    rgb1: np.ndarray | None = None
    #: how the sample's EXR was stored, when it was read from one (:class:`~asdflow_gt.io.exr.PartInfo` per part)
    stored: tuple | None = field(default=None, compare=False)

    def __post_init__(self):
        check_direction(self.direction)
        shape = None
        for name, a in self.channels.items():
            if a.dtype != channel_dtype(name) or a.ndim != 2:
                raise ValueError(f"channel {name}: expected 2-D {channel_dtype(name)}, got {a.shape} {a.dtype}")
            if shape is not None and a.shape != shape:
                raise ValueError(f"channel {name}: shape {a.shape} differs from {shape}")
            shape = a.shape
        depth = self.has_depth
        need = list(full_channels(depth)) + [c for n in self.levels for c in level_channels(n, depth)]
        missing = [c for c in need if c not in self.channels]
        if missing:
            raise ValueError(f"missing channels {missing}")
        extra = sorted(set(self.channels) - set(need))
        if extra:
            raise ValueError(f"channels {extra} are not part of the levels listed in meta {self.levels}")

    def __repr__(self) -> str:
        h, w = self.shape
        return (f"Sample(key={self.key!r}, direction={self.direction!r}, size={w}x{h}, levels={self.levels}, "
                f"objects={len(self.meta.get('objects', []))}, rgb={self.rgb is not None}, "
                f"rgb1={self.rgb1 is not None})")

    @property
    def key(self) -> str:
        return f"{self.sequence}/{self.camera}/{self.frame}"

    @property
    def levels(self) -> list[int]:
        """Levels present (0 always, then the object levels with at least one object)."""
        return [int(n) for n in self.meta["levels"]]

    @property
    def has_depth(self) -> bool:
        """Whether the sample has its layers' ``depth`` and ``depth1`` channels (samples written
        before they were part of the format have none)."""
        return "full.depth" in self.channels

    @property
    def shape(self) -> tuple[int, int]:
        return self.channels["full.u"].shape

    def flow(self, layer: str | int) -> np.ndarray:
        """(H, W, 2) float32 flow of ``layer`` ('full', 'M0', 'M1', ..., or a level number of
        :attr:`levels`: 2 is 'M2')."""
        layer = _layer_name(layer)
        if f"{layer}.u" not in self.channels:
            raise KeyError(f"{self.key} ({self.direction}) has no layer {layer!r}; its layers are "
                           f"full, {', '.join(f'M{n}' for n in self.levels)}")
        return np.dstack([self.channels[f"{layer}.u"], self.channels[f"{layer}.v"]])

    def layer(self, layer: str | int) -> dict:
        """``{field: array}`` of one layer, e.g. ``sample.layer('M2')['visible']`` (or
        ``sample.layer(2)``); KeyError for a layer the sample does not have (as :meth:`flow`)."""
        layer = _layer_name(layer)
        p = layer + "."
        out = {k[len(p):]: v for k, v in self.channels.items() if k.startswith(p)}
        if not out:
            raise KeyError(f"{self.key} ({self.direction}) has no layer {layer!r}; its layers are "
                           f"full, {', '.join(f'M{n}' for n in self.levels)}")
        return out


def _layer_name(layer) -> str:
    """'M2' for 2 (a level number, as in :attr:`Sample.levels`); a name stays as it is."""
    if isinstance(layer, (int, np.integer)) and not isinstance(layer, bool):
        return f"M{int(layer)}"
    if not isinstance(layer, str):
        raise TypeError(f"a layer is a name ('full', 'M0', ...) or a level number, got {layer!r}")
    return layer


def member_extensions(direction: str) -> tuple[str, str]:
    """The (flow, meta) member extensions of a sample of ``direction``."""
    pre = DIRECTION_INFIX[check_direction(direction)].lstrip(".")
    pre = pre + "." if pre else ""
    return f"{pre}flow.exr", f"{pre}meta.json"


# ----------------------------------------------------------------------------- the codec
def level_box(sample: Sample, level: int) -> tuple[int, int, int, int]:
    """The union box [x0, y0, x1, y1) of the meta.json bboxes of level ``level``'s objects."""
    boxes = [o["bbox"] for o in sample.meta["objects"]
             if o.get("level") == level and "dropped_level" not in o]
    if not boxes:
        raise ValueError(f"{sample.key}: level {level} is listed but no object of meta is at it")
    return (min(b[0] for b in boxes), min(b[1] for b in boxes), max(b[2] for b in boxes), max(b[3] for b in boxes))


def exr_parts(sample: Sample, layout: str = DEFAULT_LAYOUT) -> list:
    """The parts of a sample's EXR: ``[(name, {channel: array}, data window or None)]``.

    *single*: one unnamed part, every channel over the whole image. *boxed*: a part ``full`` with
    ``full.*`` and ``M0.*`` over the whole image, then one part ``M{n}`` per object level whose
    data window is the union of its objects' bboxes (inclusive ends)."""
    if layout == "single":
        return [(None, sample.channels, None)]
    if layout != "boxed":
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    ch, depth = sample.channels, sample.has_depth
    parts = [(FIRST_PART, {c: ch[c] for c in full_channels(depth) + level_channels(0, depth)}, None)]
    for n in sample.levels[1:]:
        x0, y0, x1, y1 = level_box(sample, n)
        parts.append((f"M{n}", {c: ch[c][y0:y1, x0:x1] for c in level_channels(n, depth)},
                      (x0, y0, x1 - 1, y1 - 1)))
    return parts


def encode_sample(sample: Sample, compression: str = DEFAULT_COMPRESSION,
                  layout: str = DEFAULT_LAYOUT) -> dict[str, bytes]:
    """The members ``{extension: bytes}`` of one sample: its flow EXR (``layout`` 'boxed' or
    'single', see :func:`exr_parts`) and meta.json, and its RGB frames as PNG (forward samples
    only have them)."""
    import cv2        # here, not at import: a process that forks workers must not start OpenCV's threads
    flow_ext, meta_ext = member_extensions(sample.direction)
    buf = io.BytesIO()
    parts = exr_parts(sample, layout)
    if len(parts) == 1 and parts[0][0] is None:
        write_channels(buf, sample.channels, compression)
    else:
        H, W = sample.shape
        write_parts(buf, parts, compression, display_size=(W, H))
    out = {flow_ext: buf.getvalue(), meta_ext: json_bytes(sample.meta)}
    for name in ("rgb", "rgb1"):
        img = getattr(sample, name)
        if img is not None:
            ok, png = cv2.imencode(".png", np.ascontiguousarray(img[..., ::-1]))
            if not ok:
                raise ValueError(f"{sample.key}: cannot encode {name} as PNG")
            out[f"{name}.png"] = png.tobytes()
    return out


#: what a sample's EXR may hold, checked from its headers before a pixel is decoded: sample
#: channels only (the depth channels among them: a sample may lack them), of their types, in at
#: most one part per level and the full part
_ALL_CHANNELS = full_channels(True) + tuple(c for n in range(NUM_LEVELS) for c in level_channels(n, True))
SAMPLE_EXR = Expect(allowed=frozenset(_ALL_CHANNELS), max_parts=NUM_LEVELS + 1,
                    types={c: "float" if channel_dtype(c) == np.float32 else "uint" for c in _ALL_CHANNELS})


#: uncompressed bytes per pixel a member of each kind may hold at most (a flow EXR: every sample
#: channel, 4 bytes each; a PNG: 16-bit RGBA)
_BYTES_PER_PIXEL = {"exr": 4 * len(_ALL_CHANNELS), "png": 8}


def member_limit(ext: str) -> int:
    """The most bytes a member of extension ``ext`` may declare: a JSON member the text ceiling
    (:func:`~asdflow_gt.io.jsonio.text_limit`), an image what the pixel ceiling
    (:func:`~asdflow_gt.io.headers.pixel_limit`) allows stored uncompressed, plus 16 MB."""
    kind = ext.rsplit(".", 1)[-1]
    if kind == "json":
        return text_limit()
    return pixel_limit() * _BYTES_PER_PIXEL.get(kind, 8) + (16 << 20)


def read_member(path, ext: str) -> bytes:
    """The bytes of the file ``path`` holding member ``ext`` of a sample, after its size is checked
    against :func:`member_limit` (a sparse file of many GB is refused, not read)."""
    path = Path(path)
    size = path.stat().st_size
    if size > member_limit(ext):
        raise InputError(f"{size} bytes, more than a {ext} file may hold ({member_limit(ext)})", path)
    return path.read_bytes()


def decode_entry(key: str, members: dict, *, directions=DIRECTIONS, where: str = "",
                   name_of=None) -> list[Sample]:
    """The samples (in ``directions`` order) held by one key's members ``{extension: bytes}``.

    ``name_of(extension)`` names a member in error messages (a sample directory passes the file's
    path); by default ``{where}:{key}.{extension}``. Raises :class:`InputError` for a missing,
    undecodable or inconsistent member."""
    if name_of is None:
        def name_of(ext):
            return f"{where}:{key}.{ext}" if where else f"{key}.{ext}"
    out = []
    for direction in directions:
        flow_ext, meta_ext = member_extensions(direction)
        if flow_ext not in members and meta_ext not in members:
            continue
        for ext in (flow_ext, meta_ext):
            if ext not in members:
                raise InputError("member is missing", name_of(ext))
        meta = parse_json(members[meta_ext], name_of(meta_ext))
        if not isinstance(meta, dict):
            raise InputError(f"expected a JSON object, got {type(meta).__name__}", name_of(meta_ext))
        validate(meta, META_JSON, name_of(meta_ext))
        size = tuple(meta["image_size"]) if "image_size" in meta else None
        stream = io.BytesIO(members[flow_ext])
        if size is not None:        # the message of identity_problems, from the EXR's header alone
            shown = read_header(name_of(flow_ext), stream=stream, max_parts=SAMPLE_EXR.max_parts)[0].display_size
            if shown != size:
                raise InputError(f"meta image_size {list(size)} but the channels are {shown[0]}x{shown[1]} "
                                 f"(in {Path(name_of(flow_ext)).name})", name_of(meta_ext))
        channels, _, parts = read_parts(name_of(flow_ext), stream=stream, expect=replace(SAMPLE_EXR, size=size))
        shape = None if size is None else (size[1], size[0])
        rgb = rgb1 = None
        if direction == "forward":
            if "rgb.png" in members:
                rgb = read_png(members["rgb.png"], name_of("rgb.png"), shape=shape)
            if "rgb1.png" in members:
                rgb1 = read_png(members["rgb1.png"], name_of("rgb1.png"), shape=shape)
        try:
            s = Sample(sequence=meta["sequence"], camera=meta["camera"], frame=meta["frame"],
                       channels=channels, meta=meta, direction=direction, rgb=rgb, rgb1=rgb1,
                       stored=tuple(parts))
        except KeyError as exc:
            raise InputError(f"not a valid {SAMPLE_FORMAT} {direction} sample (key {exc.args[0]!r} is "
                             f"missing)", name_of(meta_ext)) from None
        except (ValueError, TypeError) as exc:
            raise InputError(f"not a valid {SAMPLE_FORMAT} {direction} sample ({exc})", name_of(flow_ext)) from None
        problems = identity_problems(s, key)
        if problems:
            raise InputError(problems[0], name_of(meta_ext))
        out.append(s)
    return out


def identity_problems(sample: Sample, key: str | None = None) -> list[str]:
    """What a sample's meta.json says against where and how the sample is stored, as messages
    (empty: nothing): its ``format``; its sequence/camera/frame against ``key`` (a whole key
    ``{sequence}/{camera}/{frame}``, or a frame alone for a file read by itself; None: not
    checked); its ``direction`` (absent: the stored one); its ``image_size`` against the
    channels. Every reader refuses a sample with the first of them; ``verify`` lists them all."""
    meta = sample.meta
    out = []
    if meta.get("format", SAMPLE_FORMAT) != SAMPLE_FORMAT:
        out.append(f"meta format {meta.get('format')!r}, expected {SAMPLE_FORMAT!r}")
    meta_key = f"{meta.get('sequence')}/{meta.get('camera')}/{meta.get('frame')}"
    if key and "/" in key and meta_key != key:
        out.append(f"meta says {meta_key!r}, stored under key {key!r}")
    if key and "/" not in key and meta.get("frame") != key:          # one file read alone: its name is the frame
        out.append(f"meta says frame {meta.get('frame')!r}, stored as frame {key!r}")
    if meta.get("direction", sample.direction) != sample.direction:
        out.append(f"meta direction {meta.get('direction')!r} but stored as {sample.direction} sample")
    H, W = sample.shape
    if "image_size" in meta and list(meta["image_size"]) != [W, H]:
        out.append(f"meta image_size {meta['image_size']} but the channels are {W}x{H}")
    return out


# ----------------------------------------------------------------------------- sample directories
def sample_paths(root, sequence: str, camera: str, frame: str, direction: str = "forward") -> dict:
    """The files ``{flow, meta, rgb, rgb1}`` of one sample in a sample directory."""
    d = Path(root) / sequence / camera
    s = DIRECTION_INFIX[check_direction(direction)]
    return {"flow": d / f"{frame}{s}.flow.exr", "meta": d / f"{frame}{s}.meta.json",
            "rgb": d / f"{frame}.rgb.png", "rgb1": d / f"{frame}.rgb1.png"}


def member_path(root, key: str, extension: str) -> Path:
    """The file of member ``extension`` of ``key`` in a sample directory."""
    return Path(root) / f"{key}.{extension}"


def write_sample(sample: Sample, root, compression: str = DEFAULT_COMPRESSION, layout: str = DEFAULT_LAYOUT) -> dict:
    """Write a sample under ``root`` as ``{root}/{sequence}/{camera}/{frame}[.backward].*`` files.

    Parameters
    ----------
    sample : Sample
    root : path
        The sample directory (created if needed).
    compression : str
        The EXR's lossless compression: 'zstd' (the default) or 'zip' (every OpenEXR reader).
    layout : str
        'boxed' (the default: each level in its objects' box) or 'single' (one part, every
        channel over the whole image).

    Returns
    -------
    dict
        ``{'flow', 'meta', 'rgb', 'rgb1'}`` -> the paths written (the RGB ones where the sample has them).
    """
    members = encode_sample(sample, compression, layout)
    names = dict(zip(member_extensions(sample.direction), ("flow", "meta")), **{"rgb.png": "rgb", "rgb1.png": "rgb1"})
    order = sorted(members, key=lambda ext: ext.endswith("meta.json"))
    final = {ext: member_path(root, sample.key, ext) for ext in order}
    write_files((final[ext], members[ext]) for ext in order)
    return {names[ext]: final[ext] for ext in order}


def read_sample(path, direction: str | None = None) -> Sample:
    """Read one sample of a sample directory.

    Parameters
    ----------
    path : path
        Its ``.flow.exr`` or ``.meta.json`` file (or the path without those suffixes).
    direction : str, optional
        Taken from the file name by default (``.backward.`` = backward).

    Returns
    -------
    Sample
        :class:`~asdflow_gt.errors.InputError` naming the file when one is missing or broken.
    """
    path = Path(path)
    name = path.name
    for suffix in (".backward.flow.exr", ".backward.meta.json", ".flow.exr", ".meta.json", ".backward"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            direction = direction or ("backward" if suffix.startswith(".backward") else "forward")
            break
    direction = direction or "forward"
    root = path.parent
    flow_ext, meta_ext = member_extensions(direction)
    wanted = (flow_ext, meta_ext) + (("rgb.png", "rgb1.png") if direction == "forward" else ())
    members = {}
    for ext in wanted:
        p = member_path(root, name, ext)
        if p.is_file():
            members[ext] = read_member(p, ext)
        elif ext in (flow_ext, meta_ext):
            raise InputError("file is missing", p)
    return decode_entry(name, members, directions=(direction,),
                          name_of=lambda ext: str(member_path(root, name, ext)))[0]


def find_samples(root, direction: str = "forward") -> list[Path]:
    """Every sample's ``.flow.exr`` under a sample directory, sorted by key."""
    root = Path(root)
    if direction == "forward":
        found = [p for p in root.rglob("*.flow.exr") if not p.name.endswith(".backward.flow.exr")]
    else:
        found = list(root.rglob("*.backward.flow.exr"))
    return sorted(found)


__all__ = ["DEFAULT_COMPRESSION", "DEFAULT_LAYOUT", "EXTENSIONS", "FIRST_PART", "LAYOUTS", "META_JSON", "Sample", "exr_parts", "level_box", "decode_entry", "encode_sample", "find_samples", "identity_problems", "member_limit", "read_member",
           "member_extensions", "member_path", "read_sample", "sample_paths", "write_sample"]
