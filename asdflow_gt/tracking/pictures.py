"""Pictures of a tracking run: one PNG per (sequence, camera), rows = frames, columns = RGB (if
stored), ground-truth ids, Modal-MaskProp ids, Amodal-MaskProp ids.

Each id has a fixed colour within a column (:func:`id_colours`; colours of different columns are
unrelated: ground-truth ids are instance ids, predicted ids are track ids). A white box marks an id
seen for the first time in the sequence after its first frame: in the ground truth an object that
enters, in a prediction a new track, so a box in a prediction column without one in the ground
truth is an id switch. The amodal column also outlines every detection's amodal mask in its
track's colour, so objects the amodal tracker follows while hidden stay visible.

Every tile shows the same band of image rows (the rows objects occupy in the sequence, see
:func:`row_band`), enlarged ``scale`` times (nearest neighbour; :func:`picture_scale`: small
images are enlarged to about 640 px wide).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from .propagate import SQUARE, BoxMask
from ..io import write_png

__all__ = ["IdTile", "id_colour", "id_colours", "picture_scale", "render_tile", "row_band", "write_picture"]

_GAP = 2
_HEADER = 18
_WHITE = (255, 255, 255)


def id_colours(labels: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: a fixed colour per id (golden-ratio hues), black for 0."""
    ids = labels.astype(np.int64)
    hue = ((ids * 0.61803398875) % 1.0 * 180).astype(np.uint8)
    hsv = np.dstack([hue, np.full_like(hue, 200), np.full_like(hue, 255)])
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    rgb[ids == 0] = 0
    return rgb


def id_colour(track_id: int) -> np.ndarray:
    """(3,) uint8 colour of one id, as :func:`id_colours` paints it."""
    return id_colours(np.array([[track_id]]))[0, 0]


@dataclass(frozen=True)
class IdTile:
    """One id image of a picture row: ``labels`` (H, W) ids, ``new_boxes`` (x0, y0, x1, y1)
    boxes (exclusive ends) to mark, ``outlines`` (id, BoxMask) masks whose boundary is drawn."""
    labels: np.ndarray
    new_boxes: tuple = ()
    outlines: tuple = ()


def _boundary(mask: BoxMask) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the mask's pixels with a 4- or 8-neighbour outside it (on its box)."""
    if mask.is_empty:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    inner = ndimage.binary_erosion(np.pad(mask.bits, 1), SQUARE)[1:-1, 1:-1]
    r, c = np.nonzero(mask.bits & ~inner)
    return r + mask.y0, c + mask.x0


def picture_scale(width: int) -> int:
    """Integer enlargement of tiles ``width`` px wide: about 640 px, 1 .. 4."""
    return int(min(max(640 // max(width, 1), 1), 4))


def row_band(boxes, height: int, *, margin: int = 6) -> tuple[int, int]:
    """(y0, y1) rows covering every (x0, y0, x1, y1) box plus ``margin``, clipped to ``height``;
    the whole image when there is no box."""
    boxes = list(boxes)
    if not boxes:
        return 0, height
    return max(min(b[1] for b in boxes) - margin, 0), min(max(b[3] for b in boxes) + margin, height)


def render_tile(tile, band=None, scale: int = 1) -> np.ndarray:
    """(h, w, 3) uint8 image of a tile (an RGB array as is, a label image or an :class:`IdTile`)
    cut to the rows ``band`` (y0, y1) (None: all) and enlarged ``scale`` times; boxes are drawn
    one pixel outside their region at the enlarged size."""
    if isinstance(tile, np.ndarray):
        img = tile.copy() if tile.ndim == 3 else id_colours(tile)
        tile = IdTile(tile) if tile.ndim == 2 else None
    else:
        img = id_colours(tile.labels)
    if tile is not None:
        for tid, mask in tile.outlines:
            r, c = _boundary(mask)
            img[r, c] = id_colour(tid)
    y0, y1 = (0, img.shape[0]) if band is None else band
    img = img[y0:y1]
    if scale > 1:
        img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
    img = np.ascontiguousarray(img)
    if tile is not None:
        for bx0, by0, bx1, by1 in tile.new_boxes:
            cv2.rectangle(img, (bx0 * scale - 1, (by0 - y0) * scale - 1), (bx1 * scale, (by1 - y0) * scale),
                          _WHITE, 1)
    return img


def _label(img: np.ndarray, text: str) -> None:
    """Write ``text`` at the top-left corner of ``img`` (white on a black outline), in place."""
    for colour, thick in (((0, 0, 0), 3), (_WHITE, 1)):
        cv2.putText(img, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, thick, cv2.LINE_AA)


def write_picture(rows: list[list], path, names=None, row_names=None, *, band=None, scale: int = 1) -> Path:
    """Grid PNG: ``rows`` of tiles (RGB arrays, label images or :class:`IdTile`), columns headed
    by ``names``, rows labelled by ``row_names`` (e.g. frame ids); every tile cut to the rows
    ``band`` and enlarged ``scale`` times (:func:`render_tile`). Written via a temporary name."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tiles = []
    w = None
    for k, row in enumerate(rows):
        cells = [render_tile(c, band, scale) for c in row]
        w = cells[0].shape[1] + _GAP
        if row_names is not None:
            _label(cells[0], str(row_names[k]))
        sep = np.full((cells[0].shape[0], _GAP, 3), 255, np.uint8)
        tiles.append(np.hstack([x for c in cells for x in (c, sep)][:-1]))
        tiles.append(np.full((_GAP, tiles[-1].shape[1], 3), 255, np.uint8))
    if names:
        head = np.full((_HEADER, tiles[0].shape[1], 3), 255, np.uint8)
        for k, name in enumerate(names):
            cv2.putText(head, name, (k * w + 3, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.insert(0, head)
    img = np.vstack(tiles[:-1])
    return write_png(path, img)
