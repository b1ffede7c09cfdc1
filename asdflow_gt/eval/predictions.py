"""Predictions of amodal flow: the sample layout and EXR channel names, without the sample's rules.

A prediction directory holds one EXR per sample, ``{root}/{sequence}/{camera}/{frame}.flow.exr``
(the ground truth's key and file name; ``{frame}.backward.flow.exr`` for a backward sample), with the
channels

| channel | dtype | meaning |
|---|---|---|
| ``full.u``, ``full.v`` | float32 px | predicted standard flow |
| ``M0.u``, ``M0.v`` | float32 px | predicted background flow (``M0.mask`` may be present; it is not used) |
| ``M{n}.u``, ``M{n}.v``, ``M{n}.mask`` | float32 px; float32 probability or uint32 0/1 | level n = 1..7 |

A level left out of the file is an empty prediction for that level. Other channels (``M{n}.valid``,
``.visible``, ...) are ignored, so a ground-truth sample directory is a valid (perfect) prediction.
The reader does not build a :class:`asdflow_gt.sample.Sample` (which requires uint32 masks and a
meta.json); every problem is an :class:`InputError` naming the file.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, require_dir
from ..io.exr import Expect, read_header, read_parts, write_channels
from ..io import atomic_path
from ..io.schemas import Absent, Any, Field, Fields, Str, validate
from ..schema import DIRECTION_INFIX, DIRECTIONS, NUM_LEVELS, check_direction
from .afq import mask_value_problem

__all__ = ["FILE_END", "FILE_ENDS", "PREDICTION_CHANNELS", "PREDICTION_MASKS", "Prediction", "find_predictions", "prediction_path", "read_prediction",
           "write_prediction"]

#: a prediction file's name ends in this, after the key's frame and direction infix
FILE_END = ".flow.exr"
FILE_ENDS = {d: DIRECTION_INFIX[d] + FILE_END for d in DIRECTIONS}
_LEVEL_CHANNEL = re.compile(r"^M(\d+)\.(u|v|mask)$")

_FLOW = Str(choices=("float32",))
_MASK = Str(choices=("float32", "uint32"))
_EMPTY = Absent("an empty prediction of the level")


def _channels(required: bool) -> Fields:
    flow = {"full.u": "predicted standard flow, px", "full.v": "predicted standard flow, px",
            "M0.u": "predicted background flow, px", "M0.v": "predicted background flow, px"}
    fields = {c: Field(_FLOW, doc=what) if required else Field(_FLOW, Absent("not read (masks only)"), doc=what)
              for c, what in flow.items()}
    fields["M0.mask"] = Field(Any("any type"), Absent("not used"), doc="not used")
    for n in range(1, NUM_LEVELS):
        fields[f"M{n}.u"] = Field(_FLOW, _EMPTY, doc=f"predicted flow of level {n}, px")
        fields[f"M{n}.v"] = Field(_FLOW, _EMPTY, doc=f"predicted flow of level {n}, px")
        fields[f"M{n}.mask"] = Field(_MASK, _EMPTY, doc=f"level {n}'s mask: a probability (float32) or 0/1 (uint32)")
    return Fields(fields)


#: the channels of a prediction file, by the type names of their pixels (other channels are ignored)
PREDICTION_CHANNELS = _channels(True)
#: the same, for a masks-only reader (``read_prediction(masks_only=True)``)
PREDICTION_MASKS = _channels(False)
#: the most parts a prediction EXR may have: one per layer (full, M0 .. M7)
MAX_PARTS = NUM_LEVELS + 1


@dataclass(frozen=True)
class Prediction:
    """One sample's prediction. ``full``: (H, W, 2) float32 px or None (masks-only files);
    ``flows``: ``{n: (H, W, 2) float32 px}``; ``masks``: ``{n: (H, W) float32 or uint32}``, n >= 1."""
    key: str
    path: str
    shape: tuple
    full: np.ndarray | None
    flows: dict
    masks: dict


def _suffix(direction: str) -> str:
    return FILE_ENDS[check_direction(direction)]


def prediction_path(root, key: str, direction: str = "forward") -> Path:
    """``{root}/{sequence}/{camera}/{frame}.flow.exr`` (``.backward.flow.exr`` for ``direction``
    'backward') of a key ``sequence/camera/frame``."""
    return Path(root) / f"{key}{_suffix(direction)}"


def find_predictions(root, direction: str = "forward") -> dict:
    """``{key: path}`` of every ``direction`` prediction under ``root``, sorted by key."""
    suffix = _suffix(direction)
    root = require_dir(root, "prediction")
    found = {}
    for p in root.rglob(f"*{suffix}"):
        backward = p.name.endswith(FILE_ENDS["backward"])
        if backward != (direction == "backward") or not p.is_file():
            continue
        rel = p.relative_to(root).as_posix()
        found[rel[: -len(suffix)]] = p
    return dict(sorted(found.items()))


def _levels(chans: dict, path: Path) -> list[int]:
    """The level numbers n of the ``M{n}.u|v|mask`` channels, sorted; none beyond M7."""
    levels = sorted({int(m.group(1)) for m in map(_LEVEL_CHANNEL.match, chans) if m})
    beyond = [n for n in levels if n >= NUM_LEVELS]
    if beyond:
        raise InputError(f"levels {beyond} are beyond M{NUM_LEVELS - 1}", path)
    return levels


def _flow(chans: dict, prefix: str, path: Path) -> np.ndarray:
    """(H, W, 2) float32 flow of ``{prefix}.u``, ``{prefix}.v``: both present, float32, finite."""
    need = [f"{prefix}.u", f"{prefix}.v"]
    missing = [c for c in need if c not in chans]
    if missing:
        raise InputError(f"missing channel(s) {missing}; has {sorted(chans)}", path)
    for c in need:
        if chans[c].dtype != np.float32:
            raise InputError(f"channel {c}: flow must be float32, got {chans[c].dtype}", path)
        if not np.all(np.isfinite(chans[c])):
            raise InputError(f"channel {c}: {int(np.count_nonzero(~np.isfinite(chans[c])))} "
                             f"non-finite values", path)
    return np.dstack([chans[need[0]], chans[need[1]]])


def _mask(chans: dict, n: int, path: Path) -> np.ndarray:
    """The (H, W) ``M{n}.mask`` channel: present, float32 (finite) or uint32."""
    c = f"M{n}.mask"
    if c not in chans:
        raise InputError(f"level {n} has flow but no channel {c}", path)
    a = chans[c]
    if a.dtype not in (np.float32, np.uint32):
        raise InputError(f"channel {c}: mask must be float32 (probability) or uint32, got {a.dtype}", path)
    if a.dtype == np.float32 and not np.all(np.isfinite(a)):
        raise InputError(f"channel {c}: {int(np.count_nonzero(~np.isfinite(a)))} non-finite values", path)
    problem = mask_value_problem(a)
    if problem:
        raise InputError(f"channel {c}: {problem}", path)
    return a


def _key_of(path: Path) -> str:
    """The key part of a prediction file's name (its folders are not part of it)."""
    name = path.name
    return name[: -len(FILE_ENDS["backward"])] if name.endswith(FILE_ENDS["backward"]) else name[: -len(FILE_END)]


def read_prediction(path, key: str | None = None, *, masks_only: bool = False, shape=None) -> Prediction:
    """Read and check one prediction file; ``masks_only`` needs only the ``M{n}.mask`` channels.

    ``shape`` (H, W): the ground truth's, checked against the file's header before its pixels
    are decoded (None: the pixel ceiling applies); channels that are not flow or masks are not
    decoded.

    ``key`` names the prediction (default: the file name without its ending). Every problem (a
    missing channel, a wrong dtype, non-finite values, a level beyond M7) is an InputError naming
    the file."""
    path = Path(path)
    parts = read_header(path, max_parts=MAX_PARTS)
    names = {n for part in parts for n in part.channels if n in ("full.u", "full.v") or _LEVEL_CHANNEL.match(n)}
    _levels(dict.fromkeys(names), path)          # a level beyond M7, from the header alone
    expect = Expect(size=None if shape is None else (shape[1], shape[0]), read=frozenset(names), max_parts=MAX_PARTS)
    chans, _, _ = read_parts(path, expect=expect)
    validate({c: a.dtype.name for c, a in chans.items()}, PREDICTION_MASKS if masks_only else PREDICTION_CHANNELS,
             path, noun="channel")
    shape = next(iter(chans.values())).shape if chans else (0, 0)
    masks, flows = {}, {}
    for n in _levels(chans, path):
        if n == 0:
            continue
        masks[n] = _mask(chans, n, path)
        if not masks_only:
            flows[n] = _flow(chans, f"M{n}", path)
    full = None
    if not masks_only:
        flows[0] = _flow(chans, "M0", path)
        full = _flow(chans, "full", path)
    if masks_only and not masks:
        raise InputError(f"no M{{n}}.mask channel (n = 1..{NUM_LEVELS - 1}); has {sorted(chans)}", path)
    return Prediction(key=_key_of(path) if key is None else key, path=str(path), shape=tuple(shape),
                      full=full, flows=dict(sorted(flows.items())), masks=masks)


def write_prediction(root, key: str, *, full: np.ndarray, flows: dict, masks: dict,
                     compression: str = "zip", direction: str = "forward") -> Path:
    """Write one prediction atomically (temporary name, then rename) at
    :func:`prediction_path` ``(root, key, direction)``; returns its path.

    full : (H, W, 2) float32 px; flows : ``{n: (H, W, 2)}`` with n = 0 required; masks :
    ``{n: (H, W) float32 or uint32}`` for every n >= 1 in ``flows``."""
    if 0 not in flows:
        raise ValueError("flows must hold the background level 0")
    chans = {"full.u": np.asarray(full[..., 0], np.float32), "full.v": np.asarray(full[..., 1], np.float32)}
    for n, f in flows.items():
        chans[f"M{n}.u"] = np.asarray(f[..., 0], np.float32)
        chans[f"M{n}.v"] = np.asarray(f[..., 1], np.float32)
        if n >= 1:
            if n not in masks:
                raise ValueError(f"level {n} has a flow but no mask")
            chans[f"M{n}.mask"] = masks[n]
    path = prediction_path(root, key, direction)
    with atomic_path(path) as tmp:
        write_channels(tmp, chans, compression)
    return path
