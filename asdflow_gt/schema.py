"""The sample format's vocabulary, defined once: channel names and dtypes, levels, directions,
overflow policies and the file names that carry a direction.

``asdflow-sample/1`` (README "Output: samples", ``docs/``): every channel is (H, W); flow
``*.u``/``*.v`` float32 pixels, depth ``*.depth``/``*.depth1`` float32 metres, every other channel
uint32. M0 is the background, M1..M7 the occlusion levels of traffic participants. Every layer
(``full``, ``M0``, each ``M{n}``) has the two depth channels, or (a sample written before they
were part of the format) none of them has.
"""
from __future__ import annotations

import numpy as np

SAMPLE_FORMAT = "asdflow-sample/1"
#: M0 .. M7
NUM_LEVELS = 8
FULL_CHANNELS = ("full.u", "full.v", "full.valid", "full.noc", "full.instance")
M0_CHANNELS = ("M0.u", "M0.v", "M0.mask", "M0.valid")
#: the channels of an object level M1..M7, in this order
LEVEL_FIELDS = ("u", "v", "mask", "valid", "visible", "instance", "class")
#: the depth channels of every layer: z at t in camera t, and z of the moved point at t+1 in camera t+1
DEPTH_FIELDS = ("depth", "depth1")
#: the channels whose pixels are float32 (every other channel is uint32)
FLOAT_FIELDS = ("u", "v") + DEPTH_FIELDS

#: a sample's direction: forward (t -> t+1, pixels of frame t) or backward (t+1 -> t)
DIRECTIONS = ("forward", "backward")
#: what a command or split asks for: one direction or both
DIRECTION_CHOICES = DIRECTIONS + ("both",)
#: what happens to objects beyond the last level: dropped and recorded, or an error
OVERFLOW_POLICIES = ("drop", "error")
#: the part of a sample's file names that says its direction: ``{frame}{infix}.flow.exr``
DIRECTION_INFIX = {"forward": "", "backward": ".backward"}


def depth_channels(layer: str) -> tuple[str, ...]:
    """``({layer}.depth, {layer}.depth1)`` of a layer ('full', 'M0', 'M1', ...)."""
    return tuple(f"{layer}.{f}" for f in DEPTH_FIELDS)


def full_channels(depth: bool = False) -> tuple[str, ...]:
    """The channel names of the standard layer, with its depth channels when ``depth``."""
    return FULL_CHANNELS + (depth_channels("full") if depth else ())


def level_channels(n: int, depth: bool = False) -> tuple[str, ...]:
    """The channel names of level ``n`` (0 = the background's four), with the level's depth
    channels when ``depth``."""
    base = M0_CHANNELS if n == 0 else tuple(f"M{n}.{f}" for f in LEVEL_FIELDS)
    return base + (depth_channels(f"M{n}") if depth else ())


def channel_dtype(name: str) -> np.dtype:
    """float32 for flow (``*.u``, ``*.v``) and depth (``*.depth``, ``*.depth1``), uint32 for masks and ids."""
    return np.dtype(np.float32) if name.rsplit(".", 1)[-1] in FLOAT_FIELDS else np.dtype(np.uint32)


def check_direction(direction: str, *, both: bool = False) -> str:
    """``direction`` if it is one of :data:`DIRECTIONS` (or ``'both'`` where allowed), else ValueError."""
    allowed = DIRECTION_CHOICES if both else DIRECTIONS
    if direction not in allowed:
        raise ValueError(f"direction must be one of {', '.join(allowed)}, got {direction!r}")
    return direction


def directions_of(direction: str) -> tuple[str, ...]:
    """The directions a choice stands for: ``'both'`` -> (forward, backward)."""
    check_direction(direction, both=True)
    return DIRECTIONS if direction == "both" else (direction,)


def check_overflow(policy: str) -> str:
    if policy not in OVERFLOW_POLICIES:
        raise ValueError(f"overflow policy must be one of {', '.join(OVERFLOW_POLICIES)}, got {policy!r}")
    return policy


__all__ = ["DEPTH_FIELDS", "DIRECTIONS", "DIRECTION_CHOICES", "DIRECTION_INFIX", "FLOAT_FIELDS", "FULL_CHANNELS",
           "LEVEL_FIELDS", "M0_CHANNELS", "NUM_LEVELS", "OVERFLOW_POLICIES", "SAMPLE_FORMAT", "channel_dtype",
           "check_direction", "check_overflow", "depth_channels", "directions_of", "full_channels", "level_channels"]
