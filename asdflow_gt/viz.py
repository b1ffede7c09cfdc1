"""Pictures of samples: flow in the Middlebury colour wheel (Baker et al. 2011), layers, composite.

Every flow panel of one picture shares one scale (the largest valid magnitude of the sample),
drawn as a colour-wheel legend. Invalid pixels are black.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .sample import Sample


def _colour_wheel() -> np.ndarray:
    """(55, 3) float RGB wheel: RY 15, YG 6, GC 4, CB 11, BM 13, MR 6 (the Middlebury layout)."""
    segs = [(15, (255, 0, 0), (255, 255, 0)), (6, (255, 255, 0), (0, 255, 0)),
            (4, (0, 255, 0), (0, 255, 255)), (11, (0, 255, 255), (0, 0, 255)),
            (13, (0, 0, 255), (255, 0, 255)), (6, (255, 0, 255), (255, 0, 0))]
    rows = []
    for n, a, b in segs:
        t = np.arange(n)[:, None] / n
        rows.append((1 - t) * np.array(a) + t * np.array(b))
    return np.concatenate(rows) / 255.0


WHEEL = _colour_wheel()


def flow_to_rgb(flow: np.ndarray, valid: np.ndarray | None = None, max_flow: float | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an (H, W, 2) flow; saturation = |flow| / max_flow, black where invalid."""
    u, v = flow[..., 0].astype(np.float64), flow[..., 1].astype(np.float64)
    valid = np.ones(u.shape, bool) if valid is None else valid.astype(bool)
    mag = np.hypot(u, v)
    if max_flow is None:
        max_flow = float(mag[valid].max()) if valid.any() else 1.0
    max_flow = max(max_flow, 1e-9)
    a = np.arctan2(-v, -u) / np.pi
    fk = (a + 1) / 2 * (len(WHEEL) - 1)
    k0 = np.floor(fk).astype(int)
    k1 = (k0 + 1) % len(WHEEL)
    f = (fk - k0)[..., None]
    col = (1 - f) * WHEEL[k0] + f * WHEEL[k1]
    r = np.clip(mag / max_flow, 0, 1)[..., None]
    col = 1 - r * (1 - col)
    col[~valid] = 0
    return (col * 255 + 0.5).astype(np.uint8)


def wheel_legend(size: int = 96) -> np.ndarray:
    c = (size - 1) / 2
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    flow = np.dstack([x - c, y - c])
    inside = np.hypot(x - c, y - c) <= c
    img = flow_to_rgb(flow, inside, c)
    img[~inside] = 255
    return img


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.rectangle(out, (0, 0), (min(out.shape[1], 8 + 8 * len(text)), 16), (0, 0, 0), -1)
    cv2.putText(out, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def sample_panels(sample: Sample) -> list[tuple[str, np.ndarray]]:
    """Labelled RGB panels: frame, standard flow, every level, the layered composite, visibility."""
    H, W = sample.shape
    ch = sample.channels
    valid_layers = [("full", ch["full.valid"])] + [(f"M{n}", ch[f"M{n}." + ("valid")]) for n in sample.levels]
    mags = [np.hypot(*np.moveaxis(sample.flow(n), -1, 0))[m > 0] for n, m in valid_layers]
    scale = max([float(m.max()) for m in mags if m.size] + [1e-3])
    panels = []
    if sample.rgb is not None:
        panels.append(("frame t", sample.rgb))
    panels.append((f"full (max {scale:.1f} px)", flow_to_rgb(sample.flow("full"), ch["full.valid"], scale)))
    composite = np.zeros((H, W, 3), np.uint8)
    vis = np.zeros((H, W, 3), np.uint8)
    for n in sample.levels:
        img = flow_to_rgb(sample.flow(f"M{n}"), ch[f"M{n}.valid"], scale)
        mask = ch[f"M{n}.mask"] > 0
        composite[mask] = img[mask]
        if n > 0:
            occ = mask & (ch[f"M{n}.visible"] == 0)
            vis[mask & ~occ] = (0, 200, 0)
            vis[occ] = (220, 0, 0)
            img = img.copy()
            img[~mask] = 40
        panels.append((f"M{n}", img))
    panels.append(("composite M0..Mn", composite))
    panels.append(("objects: visible / occluded", vis))
    legend = np.full((H, W, 3), 255, np.uint8)
    s = min(H, W) - 8
    legend[4:4 + s, 4:4 + s] = wheel_legend(s)
    panels.append((f"wheel: radius {scale:.1f} px", legend))
    return panels


def sample_picture(sample: Sample, columns: int = 4) -> np.ndarray:
    """All panels of :func:`sample_panels` in a grid, (rows*H, columns*W, 3) uint8 RGB."""
    panels = [_label(img, name) for name, img in sample_panels(sample)]
    H, W = sample.shape
    rows = -(-len(panels) // columns)
    grid = np.full((rows * H, columns * W, 3), 255, np.uint8)
    for i, img in enumerate(panels):
        r, c = divmod(i, columns)
        grid[r * H:(r + 1) * H, c * W:(c + 1) * W] = img
    return grid


def write_picture(sample: Sample, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), sample_picture(sample)[..., ::-1])
    return path
