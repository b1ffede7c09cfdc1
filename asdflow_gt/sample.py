"""The ground-truth sample (``asdflow-sample/1``): record, EXR + meta.json writer and reader.

Files of a sample, under ``{root}/{sequence}/{camera}/``:

* ``{frame}.flow.exr``  every layer as named channels (flow float32 pixels, masks and ids uint32,
  ZIP lossless by default); ``{frame}.meta.json``; ``{frame}.rgb.png`` (frame t, 8-bit RGB) and, at a
  sequence end, ``{frame}.rgb1.png`` (frame t+1).
* Backward samples (t+1 -> t, pixels of frame t+1) are stored under frame t+1 with the suffixes
  ``.backward.flow.exr`` / ``.backward.meta.json``; the WebDataset key stays ``{sequence}/{camera}/{frame}``.

All files of a sample are written to temporary names in the target directory and renamed into
place only when every one of them is complete (meta.json last), so an interrupted run leaves no
half-written sample and an earlier sample is replaced whole or not at all.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .io.exr import read_channels, write_channels
from .io.jsonio import json_bytes, read_json
from .schema import (DIRECTION_INFIX, FULL_CHANNELS, SAMPLE_FORMAT, channel_dtype, check_direction,
                     level_channels)



@dataclass(frozen=True)
class Sample:
    """One camera, one frame pair. ``channels`` maps the EXR channel names of the sample spec to
    (H, W) arrays (u, v float32 pixels; masks and ids uint32); ``meta`` is the meta.json dict;
    ``rgb`` (H, W, 3) uint8 frame t, ``rgb1`` frame t+1 (only at a sequence end)."""
    sequence: str
    camera: str
    frame: str
    channels: dict
    meta: dict
    direction: str = "forward"
    rgb: np.ndarray | None = None
    rgb1: np.ndarray | None = None

    def __post_init__(self):
        check_direction(self.direction)
        shape = None
        for name, a in self.channels.items():
            if a.dtype != channel_dtype(name) or a.ndim != 2:
                raise ValueError(f"channel {name}: expected 2-D {channel_dtype(name)}, got {a.shape} {a.dtype}")
            if shape is not None and a.shape != shape:
                raise ValueError(f"channel {name}: shape {a.shape} differs from {shape}")
            shape = a.shape
        need = list(FULL_CHANNELS) + [c for n in self.levels for c in level_channels(n)]
        missing = [c for c in need if c not in self.channels]
        if missing:
            raise ValueError(f"missing channels {missing}")
        extra = sorted(set(self.channels) - set(need))
        if extra:
            raise ValueError(f"channels {extra} are not part of the levels listed in meta {self.levels}")

    @property
    def key(self) -> str:
        return f"{self.sequence}/{self.camera}/{self.frame}"

    @property
    def levels(self) -> list[int]:
        """Levels present (0 always, then the object levels with at least one object)."""
        return [int(n) for n in self.meta["levels"]]

    @property
    def shape(self) -> tuple[int, int]:
        return self.channels["full.u"].shape

    def flow(self, layer: str) -> np.ndarray:
        """(H, W, 2) float32 flow of ``layer`` ('full', 'M0', 'M1', ...)."""
        return np.dstack([self.channels[f"{layer}.u"], self.channels[f"{layer}.v"]])

    def layer(self, layer: str) -> dict:
        """``{field: array}`` of one layer, e.g. ``sample.layer('M2')['visible']``."""
        p = layer + "."
        return {k[len(p):]: v for k, v in self.channels.items() if k.startswith(p)}


def sample_paths(root, sequence: str, camera: str, frame: str, direction: str = "forward") -> dict:
    d = Path(root) / sequence / camera
    s = DIRECTION_INFIX[direction]
    return {"flow": d / f"{frame}{s}.flow.exr", "meta": d / f"{frame}{s}.meta.json",
            "rgb": d / f"{frame}.rgb.png", "rgb1": d / f"{frame}.rgb1.png"}


#: the canonical meta.json encoding (sorted keys, no NaN): byte-identical reruns
meta_bytes = json_bytes


def write_sample(sample: Sample, root, compression: str = "zip") -> dict:
    """Write a sample under ``root``; returns the final paths written."""
    paths = sample_paths(root, sample.sequence, sample.camera, sample.frame, sample.direction)
    paths["flow"].parent.mkdir(parents=True, exist_ok=True)
    tag = f".tmp{os.getpid()}"
    todo = []
    import cv2        # here, not at import: a process that forks workers must not start OpenCV's threads
    try:
        tmp = paths["flow"].with_name(paths["flow"].name + tag + ".exr")
        todo.append(("flow", tmp))
        write_channels(tmp, sample.channels, compression)
        for name in ("rgb", "rgb1"):
            img = getattr(sample, name)
            if img is not None:
                tmp = paths[name].with_name(paths[name].name + tag + ".png")
                todo.append((name, tmp))
                if not cv2.imwrite(str(tmp), np.ascontiguousarray(img[..., ::-1])):
                    raise OSError(f"cannot write {tmp}")
        tmp = paths["meta"].with_name(paths["meta"].name + tag)
        todo.append(("meta", tmp))
        tmp.write_bytes(meta_bytes(sample.meta))
    except BaseException:
        for _, t in todo:
            t.unlink(missing_ok=True)
        raise
    for name, t in todo:
        os.replace(t, paths[name])
    return {name: paths[name] for name, _ in todo}


def read_sample(path, direction: str | None = None) -> Sample:
    """Read a sample from its ``.flow.exr`` or ``.meta.json`` path (or the path without suffix)."""
    path = Path(path)
    name = path.name
    for suffix in (".backward.flow.exr", ".backward.meta.json", ".flow.exr", ".meta.json"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            direction = direction or ("backward" if suffix.startswith(".backward") else "forward")
            break
    direction = direction or "forward"
    d = path.parent
    frame = name
    meta_path = d / f"{frame}{DIRECTION_INFIX[direction]}.meta.json"
    flow_path = d / f"{frame}{DIRECTION_INFIX[direction]}.flow.exr"
    meta = read_json(meta_path)
    channels, _, _ = read_channels(flow_path, full_frame=True)
    rgb = rgb1 = None
    for nm in ("rgb", "rgb1"):
        p = d / f"{frame}.{nm}.png"
        if direction == "forward" and p.is_file():
            import cv2
            img = cv2.imread(str(p), cv2.IMREAD_COLOR)
            if img is None:
                raise InputError("cannot decode PNG", p)
            if nm == "rgb":
                rgb = img[..., ::-1].copy()
            else:
                rgb1 = img[..., ::-1].copy()
    try:
        return Sample(sequence=meta["sequence"], camera=meta["camera"], frame=meta["frame"],
                      channels=channels, meta=meta, direction=direction, rgb=rgb, rgb1=rgb1)
    except (KeyError, ValueError) as exc:
        raise InputError(f"not a valid {SAMPLE_FORMAT} sample ({exc})", flow_path) from None


def find_samples(root, direction: str = "forward") -> list[Path]:
    """Every sample's ``.flow.exr`` under a sample directory, sorted by key."""
    root = Path(root)
    if direction == "forward":
        found = [p for p in root.rglob("*.flow.exr") if not p.name.endswith(".backward.flow.exr")]
    else:
        found = list(root.rglob("*.backward.flow.exr"))
    return sorted(found)
