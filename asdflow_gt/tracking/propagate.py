"""Masks on their bounding box, and mask propagation t -> t+1 by forward splatting with a flow.

Scheme (every pixel centre (u, v) of the image grid, as in :mod:`asdflow_gt.geometry`):

1. Each pixel p = (u, v) of the mask at t whose flow is defined (the field's ``valid`` is 1) moves
   to ``floor(p + flow(p) + 0.5)`` (round half up); pixels without a defined flow have no
   position at t+1 and are dropped, as are pixels landing outside the image.
2. Forward splatting leaves one-pixel holes where an object grows (it comes closer); the splatted
   mask is closed morphologically (3 x 3 square, ``close`` iterations, default 1) on its padded
   bounding box. A solid rectangle shifted by a constant flow stays exactly that rectangle.

Work is per object on its bounding box (numpy over the object's pixels), never per pixel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

__all__ = ["BoxMask", "SQUARE", "box_mask", "shift_mask", "warp_mask"]

SQUARE = np.ones((3, 3), bool)


@dataclass(frozen=True)
class BoxMask:
    """A binary mask stored on its bounding box.

    ``bits`` (h, w) bool covers rows ``y0 .. y0 + h`` and columns ``x0 .. x0 + w`` of an image of
    ``shape`` (H, W). The empty mask has ``bits.shape == (0, 0)``. Built tight by
    :func:`box_mask` / :meth:`from_pixels` (the box is the mask's bounding box)."""
    y0: int
    x0: int
    bits: np.ndarray
    shape: tuple

    def __post_init__(self):
        b = self.bits
        if not isinstance(b, np.ndarray) or b.ndim != 2 or b.dtype != bool:
            raise ValueError(f"expected (h, w) bool bits, got {getattr(b, 'shape', None)} {getattr(b, 'dtype', type(b))}")
        H, W = self.shape
        if self.y0 < 0 or self.x0 < 0 or self.y0 + b.shape[0] > H or self.x0 + b.shape[1] > W:
            raise ValueError(f"box at ({self.x0}, {self.y0}) size {b.shape[::-1]} leaves the {W} x {H} image")

    @classmethod
    def empty(cls, shape) -> "BoxMask":
        return cls(0, 0, np.zeros((0, 0), bool), tuple(shape))

    @classmethod
    def from_pixels(cls, rows: np.ndarray, cols: np.ndarray, shape) -> "BoxMask":
        """The mask of integer pixels (rows, cols), all inside ``shape``; duplicates are fine."""
        if rows.size == 0:
            return cls.empty(shape)
        y0, x0 = int(rows.min()), int(cols.min())
        bits = np.zeros((int(rows.max()) - y0 + 1, int(cols.max()) - x0 + 1), bool)
        bits[rows - y0, cols - x0] = True
        return cls(y0, x0, bits, tuple(shape))

    @property
    def area(self) -> int:
        return int(self.bits.sum())

    @property
    def is_empty(self) -> bool:
        return self.area == 0

    @property
    def window(self) -> tuple[slice, slice]:
        h, w = self.bits.shape
        return slice(self.y0, self.y0 + h), slice(self.x0, self.x0 + w)

    def pixels(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) int64 image coordinates of the mask's pixels, row-major order."""
        r, c = np.nonzero(self.bits)
        return r + self.y0, c + self.x0

    def full(self) -> np.ndarray:
        """(H, W) bool image of the mask."""
        out = np.zeros(self.shape, bool)
        out[self.window] = self.bits
        return out


def box_mask(mask: np.ndarray, y0: int = 0, x0: int = 0, shape=None) -> BoxMask:
    """Tight :class:`BoxMask` of a mask (any dtype; nonzero = inside): a whole (H, W) image, or a
    window of an image of ``shape`` whose top-left pixel is (x0, y0)."""
    m = np.asarray(mask) != 0
    if m.ndim != 2:
        raise ValueError(f"expected an (H, W) mask, got shape {m.shape}")
    shape = m.shape if shape is None else tuple(shape)
    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    if rows.size == 0:
        return BoxMask.empty(shape)
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    return BoxMask(int(r0) + y0, int(c0) + x0, m[r0:r1, c0:c1].copy(), shape)


def _close_mask(mask: BoxMask, iterations: int = 1) -> BoxMask:
    """Morphological closing (3 x 3 square) on the mask's box padded by ``iterations``; the result
    is clipped to the image."""
    if iterations <= 0 or mask.is_empty:
        return mask
    k = iterations
    padded = np.pad(mask.bits, k + 1)
    closed = ndimage.binary_closing(padded, SQUARE, iterations=k)
    r, c = np.nonzero(closed)
    r, c = r + mask.y0 - (k + 1), c + mask.x0 - (k + 1)
    H, W = mask.shape
    keep = (r >= 0) & (r < H) & (c >= 0) & (c < W)
    return BoxMask.from_pixels(r[keep], c[keep], mask.shape)


def _splat(rows: np.ndarray, cols: np.ndarray, du: np.ndarray, dv: np.ndarray, shape, *,
          close: int = 1) -> BoxMask:
    """Move pixels (rows, cols) by (du, dv) pixels (u = column, v = row), round half up, drop those
    landing outside ``shape`` (H, W), then close (see module docstring)."""
    tc = np.floor(cols + np.asarray(du, np.float64) + 0.5).astype(np.int64)
    tr = np.floor(rows + np.asarray(dv, np.float64) + 0.5).astype(np.int64)
    H, W = shape
    inside = (tr >= 0) & (tr < H) & (tc >= 0) & (tc < W)
    return _close_mask(BoxMask.from_pixels(tr[inside], tc[inside], shape), close)


def warp_mask(mask: BoxMask, flow: np.ndarray, valid: np.ndarray | None = None, *,
              close: int = 1) -> tuple[BoxMask, np.ndarray]:
    """Propagate ``mask`` (frame t) to frame t+1 with ``flow``.

    flow : (H, W, 2) float32 pixels (u, v), the flow t -> t+1.
    valid : (H, W), nonzero where the flow is defined; None = everywhere.
    Returns the warped mask and the mean displacement (2,) float64 (du, dv) of the moved pixels
    (zeros when none moved), which a tracker uses to coast a track it did not match."""
    if flow.ndim != 3 or flow.shape[2] != 2 or flow.shape[:2] != tuple(mask.shape):
        raise ValueError(f"expected ({mask.shape[0]}, {mask.shape[1]}, 2) flow, got {flow.shape} {flow.dtype}")
    rows, cols = mask.pixels()
    if valid is not None:
        ok = valid[rows, cols] != 0
        rows, cols = rows[ok], cols[ok]
    if rows.size == 0:
        return BoxMask.empty(mask.shape), np.zeros(2)
    f = flow[rows, cols].astype(np.float64)
    return _splat(rows, cols, f[:, 0], f[:, 1], mask.shape, close=close), f.mean(axis=0)


def shift_mask(mask: BoxMask, displacement, *, close: int = 1) -> BoxMask:
    """``mask`` moved by one constant displacement (du, dv) pixels (constant-velocity coasting)."""
    rows, cols = mask.pixels()
    du, dv = (float(x) for x in displacement)
    return _splat(rows, cols, np.full(rows.shape, du), np.full(rows.shape, dv), mask.shape, close=close)
