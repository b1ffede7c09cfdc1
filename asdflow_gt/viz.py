"""Pictures of samples: flow in the Middlebury colour wheel (Baker et al. 2011), layers, composite.

Every flow panel of one picture shares one scale (the largest valid magnitude of the sample),
drawn as a colour-wheel legend. Invalid pixels are black.
"""
from __future__ import annotations

import os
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
    fk = ((a + 1) / 2 * len(WHEEL)) % len(WHEEL)   # continuous across a = +-1 (no seam at +u)
    k0 = np.floor(fk).astype(int) % len(WHEEL)
    k1 = (k0 + 1) % len(WHEEL)
    f = (fk - k0)[..., None]
    col = (1 - f) * WHEEL[k0] + f * WHEEL[k1]
    r = np.clip(mag / max_flow, 0, 1)[..., None]
    col = 1 - r * (1 - col)
    col[~valid] = 0
    return (col * 255 + 0.5).astype(np.uint8)


def wheel_legend(size: int = 96) -> np.ndarray:
    """(size, size, 3) uint8 colour wheel: the colour of a flow pointing from the centre to each
    pixel, full saturation at the rim (radius = the scale of the picture); white outside."""
    c = (size - 1) / 2
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    flow = np.dstack([x - c, y - c])
    inside = np.hypot(x - c, y - c) <= c
    img = flow_to_rgb(flow, inside, c)
    img[~inside] = 255
    return img


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    scale = max(0.3, min(1.0, out.shape[1] / 300))
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    cv2.rectangle(out, (0, 0), (min(out.shape[1], tw + 6), th + base + 4), (0, 0, 0), -1)
    cv2.putText(out, text, (3, th + 2), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def _outline(img: np.ndarray, instance: np.ndarray, colour=(255, 255, 255)) -> None:
    """Draw the 1-px boundary of every instance region of ``instance`` (H, W) into ``img`` in place."""
    edge = np.zeros(instance.shape, bool)
    edge[:, 1:] |= instance[:, 1:] != instance[:, :-1]
    edge[:, :-1] |= instance[:, 1:] != instance[:, :-1]
    edge[1:, :] |= instance[1:, :] != instance[:-1, :]
    edge[:-1, :] |= instance[1:, :] != instance[:-1, :]
    img[edge & (instance > 0)] = colour


def flow_scale(sample: Sample) -> float:
    """The shared colour-wheel radius of a sample's picture: the largest valid |flow| of any layer, px."""
    ch = sample.channels
    layers = [("full", ch["full.valid"])] + [(f"M{n}", ch[f"M{n}.valid"]) for n in sample.levels]
    mags = [np.hypot(*np.moveaxis(sample.flow(n), -1, 0))[m > 0] for n, m in layers]
    return max([float(m.max()) for m in mags if m.size] + [1e-3])


def sample_panels(sample: Sample) -> list[tuple[str, np.ndarray]]:
    """Labelled (H, W, 3) uint8 RGB panels of one sample, all flow on one scale (:func:`flow_scale`):

    frame t (and t+1 when stored), the standard flow, every level M0, M1, ... (objects' amodal
    extent; grey off the mask, black where invalid), the layered composite (M0 below, then
    M1, M2, ... painted on top in order, each object outlined in white, as in the paper's
    figures), visible (green) vs occluded (red) parts of every object over the dimmed frame, and
    the colour-wheel legend whose radius is the shared scale."""
    H, W = sample.shape
    ch = sample.channels
    scale = flow_scale(sample)
    panels = []
    if sample.rgb is not None:
        panels.append(("frame t", sample.rgb))
    if sample.rgb1 is not None:
        panels.append(("frame t+1", sample.rgb1))
    panels.append(("standard flow", flow_to_rgb(sample.flow("full"), ch["full.valid"], scale)))
    composite = np.zeros((H, W, 3), np.uint8)
    if sample.rgb is not None:
        grey = cv2.cvtColor(sample.rgb, cv2.COLOR_RGB2GRAY)[..., None] // 3
        vis = np.repeat(grey, 3, axis=2).astype(np.uint8)
    else:
        vis = np.zeros((H, W, 3), np.uint8)
    for n in sample.levels:
        img = flow_to_rgb(sample.flow(f"M{n}"), ch[f"M{n}.valid"], scale)
        mask = ch[f"M{n}.mask"] > 0
        composite[mask] = img[mask]
        name = "M0 background" if n == 0 else f"M{n}"
        if n > 0:
            occ = mask & (ch[f"M{n}.visible"] == 0)
            vis[mask & ~occ] = (0, 200, 0)
            vis[occ] = (220, 0, 0)
            _outline(composite, ch[f"M{n}.instance"])
            _outline(vis, ch[f"M{n}.instance"], (255, 255, 0))
            img = img.copy()
            img[~mask] = 40
            k = len(np.unique(ch[f"M{n}.instance"][mask]))
            name = f"M{n} ({k} object{'s' if k != 1 else ''})"
        panels.append((name, img))
    panels.append(("composite M0.." + f"M{sample.levels[-1]}", composite))
    panels.append(("visible / occluded", vis))
    legend = np.full((H, W, 3), 255, np.uint8)
    s = max(min(H, W) - 8, 2)
    legend[4:4 + s, 4:4 + s] = wheel_legend(s)
    panels.append((f"wheel radius {scale:.2f} px", legend))
    return panels


def picture_shape(sample: Sample, columns: int = 4, *, max_panel_width: int = 640) -> tuple[int, int]:
    """(height, width) of :func:`sample_picture`: ceil(panels / columns) rows of panels."""
    H, W = sample.shape
    f = min(1.0, max_panel_width / W)
    h, w = max(1, round(H * f)), max(1, round(W * f))
    rows = -(-len(sample_panels(sample)) // columns)
    return rows * h, columns * w


def sample_picture(sample: Sample, columns: int = 4, *, max_panel_width: int = 640) -> np.ndarray:
    """All panels of :func:`sample_panels` in a grid, (rows*h, columns*w, 3) uint8 RGB; panels wider
    than ``max_panel_width`` are shrunk (area interpolation, nearest for flow would alias less but
    the picture is for looking, not measuring)."""
    H, W = sample.shape
    f = min(1.0, max_panel_width / W)
    h, w = max(1, round(H * f)), max(1, round(W * f))
    panels = []
    for name, img in sample_panels(sample):
        if (h, w) != (H, W):
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        panels.append(_label(img, name))
    rows = -(-len(panels) // columns)
    grid = np.full((rows * h, columns * w, 3), 255, np.uint8)
    for i, img in enumerate(panels):
        r, c = divmod(i, columns)
        grid[r * h:(r + 1) * h, c * w:(c + 1) * w] = img
    return grid


def write_picture(sample: Sample, path) -> Path:
    """Write :func:`sample_picture` as a PNG (atomically); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.png")
    if not cv2.imwrite(str(tmp), np.ascontiguousarray(sample_picture(sample)[..., ::-1])):
        raise OSError(f"cannot write {path}")
    os.replace(tmp, path)
    return path
