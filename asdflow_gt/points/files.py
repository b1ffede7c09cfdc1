"""``{out}/{sequence}/{camera}/tracks.npz``: point tracks as a numpy archive, and its reader.

The bytes depend on the tracks only: the archive's members are written in a fixed order with a
fixed time stamp, so the same capture, camera and seed give the same file.
"""
from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import write_file
from .tracks import METHODS, STEPPED, PointTracks

TRACKS_FILE = "tracks.npz"
TRACKS_FORMAT = "asdflow-point-tracks/1"
_STAMP = (1980, 1, 1, 0, 0, 0)

#: key -> (dtype kind, shape in terms of N and T)
ARRAYS = {
    "query_points": ("f", ("N", 3)),
    "target_points": ("f", ("N", "T", 2)),
    "occluded": ("b", ("N", "T")),
    "out_of_frame": ("b", ("N", "T")),
    "behind_camera": ("b", ("N", "T")),
    "points_3d": ("f", ("N", "T", 3)),
    "instance_id": ("i", ("N",)),
    "occluder": ("i", ("N", "T")),
    "approximate": ("b", ("N",)),
}
TEXT = ("format", "camera", "sequence")
#: optional: (height, width) of the camera's images, int32
IMAGE_SIZE = "image_size"
#: optional: (N,) uint8, how each track moves (the index in ``METHODS``: rigid, piece, stepped)
METHOD = "method"


def tracks_path(out, tracks: PointTracks) -> Path:
    """Where ``tracks`` go under the output folder ``out``."""
    return Path(out) / tracks.sequence / tracks.camera / TRACKS_FILE


def npz_bytes(members: dict, *, pickle_objects: bool = False) -> bytes:
    """A ``.npz`` of ``members`` (name -> array) with a fixed time stamp and member order;
    object arrays are pickled only with ``pickle_objects``."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as archive:
        for key in sorted(members):
            one = io.BytesIO()
            a = np.asarray(members[key], order="C")
            np.lib.format.write_array(one, a, allow_pickle=pickle_objects and a.dtype.kind == "O")
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_STAMP)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, one.getvalue())
    return buf.getvalue()


def tracks_bytes(tracks: PointTracks) -> bytes:
    """The ``.npz`` archive of ``tracks`` (deterministic bytes, no pickled objects)."""
    members = {k: getattr(tracks, k) for k in ARRAYS}
    members["frames"] = np.array(tracks.frames, dtype=np.str_)
    members["format"] = np.array(TRACKS_FORMAT)
    members["camera"] = np.array(tracks.camera)
    members["sequence"] = np.array(tracks.sequence)
    if tracks.image_size is not None:
        members[IMAGE_SIZE] = np.array(tracks.image_size, dtype=np.int32)
    if tracks.method is not None:
        members[METHOD] = np.asarray(tracks.method, np.uint8)
    return npz_bytes(members)


def write_tracks(tracks: PointTracks, out) -> Path:
    """Write ``tracks`` to ``{out}/{sequence}/{camera}/tracks.npz``; returns the path."""
    return write_file(tracks_path(out, tracks), tracks_bytes(tracks))


def read_tracks(path) -> PointTracks:
    """The tracks of a ``tracks.npz``; :class:`InputError` naming the file for a missing key, a
    wrong shape or type, or a file that is not such an archive."""
    path = Path(path)
    if path.is_file() and not zipfile.is_zipfile(path):
        raise InputError("not a point tracks archive (not a zip file)", path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except FileNotFoundError:
        raise InputError("point tracks file is missing", path) from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"not a point tracks archive ({exc})", path) from None
    missing = [k for k in (*ARRAYS, *TEXT, "frames") if k not in data]
    if missing:
        raise InputError(f"key {missing[0]!r} is missing", path)
    for key in TEXT:
        if data[key].shape != () or data[key].dtype.kind != "U":
            raise InputError(f"key {key!r}: expected a string", path)
    if str(data["format"]) != TRACKS_FORMAT:
        raise InputError(f"key 'format': expected {TRACKS_FORMAT!r}, got {str(data['format'])!r}", path)
    frames = data["frames"]
    if frames.ndim != 1 or frames.dtype.kind != "U":
        raise InputError("key 'frames': expected a list of frame names", path)
    sizes = {"N": data["query_points"].shape[0] if data["query_points"].ndim else -1, "T": frames.shape[0]}
    for key, (kind, dims) in ARRAYS.items():
        a = data[key]
        shape = tuple(sizes[d] if isinstance(d, str) else d for d in dims)
        if a.shape != shape or a.dtype.kind != kind:
            want = "x".join(str(d) for d in dims)
            raise InputError(f"key {key!r}: expected shape ({want}) = {shape} of kind {kind!r}, "
                             f"got {a.shape} {a.dtype}", path)
    size = data.get(IMAGE_SIZE)
    if size is not None and (size.shape != (2,) or size.dtype.kind != "i" or (size < 1).any()):
        raise InputError(f"key {IMAGE_SIZE!r}: expected (height, width), two positive integers, got {size!r}", path)
    method = data.get(METHOD)
    if method is not None and (method.shape != (sizes["N"],) or method.dtype != np.uint8
                               or (method >= len(METHODS)).any()):
        raise InputError(f"key {METHOD!r}: expected (N,) = ({sizes['N']},) uint8 below {len(METHODS)}, got "
                         f"{method.shape} {method.dtype}", path)
    if method is not None and not np.array_equal(data["approximate"], method == STEPPED):
        raise InputError(f"key 'approximate' disagrees with key {METHOD!r} (approximate = method is 'stepped')", path)
    return PointTracks(**{k: data[k] for k in ARRAYS}, frames=tuple(frames.tolist()),
                       camera=str(data["camera"]), sequence=str(data["sequence"]),
                       image_size=None if size is None else (int(size[0]), int(size[1])), method=method)


__all__ = ["ARRAYS", "TRACKS_FILE", "TRACKS_FORMAT", "read_tracks", "tracks_bytes", "tracks_path", "write_tracks"]
