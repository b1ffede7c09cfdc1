"""KITTI flow PNG (devkit encoding): 16-bit RGB, u = (R - 2^15) / 64, v = (G - 2^15) / 64, B = valid.

Invalid pixels are written as (0, 0, 0) (the devkit's writer); real KITTI files store
R = G = 2^15 there, and readers accept both (only B decides validity). Values beyond the
encodable range (about +-512 px) are clamped by :func:`encode` and counted, never silently.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import read_png, write_png

SCALE = 64.0
OFFSET = 2 ** 15
MAX_FLOW = (65535 - OFFSET) / SCALE     # 511.984375
MIN_FLOW = -OFFSET / SCALE              # -512.0


def encode(flow: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, int]:
    """(H, W, 3) uint16 RGB of an (H, W, 2) flow and its validity; also the number of clamped pixels."""
    valid = np.asarray(valid).astype(bool)
    f = flow.astype(np.float64)
    clamped = int(np.count_nonzero(valid & ((f < MIN_FLOW) | (f > MAX_FLOW)).any(axis=-1)))
    raw = np.clip(np.round(f * SCALE + OFFSET), 0, 65535).astype(np.uint16)
    out = np.zeros(flow.shape[:2] + (3,), np.uint16)
    out[..., 0] = np.where(valid, raw[..., 0], 0)
    out[..., 1] = np.where(valid, raw[..., 1], 0)
    out[..., 2] = valid
    return out, clamped


def decode(rgb16: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(flow (H, W, 2) float32, valid (H, W) bool) of an (H, W, 3) uint16 RGB image."""
    valid = rgb16[..., 2] > 0
    flow = (rgb16[..., :2].astype(np.float32) - OFFSET) / SCALE
    flow[~valid] = 0
    return flow, valid


def read_kitti_flow(path, shape=None) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI flow PNG; returns (flow (H, W, 2) float32 px, valid (H, W) bool). ``shape``
    (height, width): the size it must have, checked from its header before decoding."""
    path = Path(path)
    img = read_png(path, flags="unchanged", shape=None if shape is None else tuple(shape) + (3,))
    if img.dtype != np.uint16 or img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"expected a 16-bit 3-channel KITTI flow PNG, got {img.shape} {img.dtype}", path)
    return decode(img[..., ::-1])


def write_kitti_flow(path, flow: np.ndarray, valid: np.ndarray) -> int:
    """Write a KITTI flow PNG atomically; returns the number of clamped valid pixels."""
    path = Path(path)
    rgb, clamped = encode(flow, valid)
    write_png(path, rgb)
    return clamped


__all__ = ["MAX_FLOW", "MIN_FLOW", "OFFSET", "SCALE", "decode", "encode", "read_kitti_flow",
           "write_kitti_flow"]
