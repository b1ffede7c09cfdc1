"""Pictures of samples: flow in the Middlebury colour wheel (Baker et al. 2011), layers, composite.

Every flow panel of one picture shares one scale (the largest valid magnitude of the sample),
drawn as a colour-wheel legend. Invalid pixels are black.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .points import RASTER_OFFSET
from .sample import Sample
from .io import write_png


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
    """``img`` with ``text`` in white on a black box at the top left; the font grows with the
    panel (about 1/20 of its width for a 16-character label), never beyond the panel."""
    out = img.copy()
    scale = max(0.35, min(0.8, out.shape[1] / 800))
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


def layer_scale(sample: Sample, layer: str) -> float:
    """A layer's own colour-wheel radius: the 99th percentile of its valid |flow| (px), so that a
    few fast pixels do not wash the rest out (longer flow is drawn at full saturation)."""
    valid = sample.channels[f"{layer}.valid"] > 0
    if not valid.any():
        return 1e-3
    mag = np.hypot(sample.channels[f"{layer}.u"][valid], sample.channels[f"{layer}.v"][valid])
    return max(float(np.percentile(mag, 99)), 1e-3)


def sample_panels(sample: Sample, *, max_flow: float | None = None) -> list[tuple[str, np.ndarray]]:
    """Labelled (H, W, 3) uint8 RGB panels of one sample. Each flow panel has its own scale
    (:func:`layer_scale`, in its label), so an object level is not washed out by the road's
    motion; with ``max_flow`` (px) every panel shares that scale instead. Longer flow is drawn at
    full saturation. The panels:

    frame t (and t+1 when stored), the standard flow, every level M0, M1, ... (objects' amodal
    extent over the dimmed frame, or dark grey without RGB; black where invalid), the layered
    composite (M0 below, then M1, M2, ... painted on top in order, each object outlined in black,
    as in the paper's figures), visible (green) vs occluded (red) parts of every object over the
    dimmed frame (outlined in yellow), and the colour-wheel legend whose radius is the scale."""
    H, W = sample.shape
    ch = sample.channels
    if max_flow is not None and not float(max_flow) > 0:
        raise ValueError(f"max_flow must be a positive number of pixels, got {max_flow!r}")
    shared = max_flow is not None

    def scale_of(layer):
        return float(max_flow) if shared else layer_scale(sample, layer)

    def label(name, layer):
        return name if shared else f"{name}, scale {scale_of(layer):.2f} px"
    first, second = ("frame t", "frame t+1") if sample.direction == "forward" else ("frame t+1", "frame t")
    panels = []
    if sample.rgb is not None:
        panels.append((first, sample.rgb))
    if sample.rgb1 is not None:
        panels.append((second, sample.rgb1))
    panels.append((label("standard flow", "full"), flow_to_rgb(sample.flow("full"), ch["full.valid"], scale_of("full"))))
    composite = np.zeros((H, W, 3), np.uint8)
    if sample.rgb is not None:
        grey = cv2.cvtColor(sample.rgb, cv2.COLOR_RGB2GRAY)[..., None] // 3
        dimmed = np.repeat(grey, 3, axis=2).astype(np.uint8)
    else:
        dimmed = np.full((H, W, 3), 40, np.uint8)
    vis = dimmed.copy()
    for n in sample.levels:
        img = flow_to_rgb(sample.flow(f"M{n}"), ch[f"M{n}.valid"], scale_of(f"M{n}"))
        mask = ch[f"M{n}.mask"] > 0
        composite[mask] = img[mask]
        name = "M0 background" if n == 0 else f"M{n}"
        if n > 0:
            occ = mask & (ch[f"M{n}.visible"] == 0)
            vis[mask & ~occ] = (0, 200, 0)
            vis[occ] = (220, 0, 0)
            _outline(composite, ch[f"M{n}.instance"], (0, 0, 0))
            _outline(vis, ch[f"M{n}.instance"], (255, 255, 0))
            img = np.where(mask[..., None], img, dimmed)
            k = len(np.unique(ch[f"M{n}.instance"][mask]))
            name = f"M{n} ({k} object{'s' if k != 1 else ''})"
        panels.append((label(name, f"M{n}"), img))
    panels.append(("composite M0.." + f"M{sample.levels[-1]}", composite))
    panels.append(("visible (green) / occluded (red)", vis))
    panels.append((f"wheel radius {float(max_flow):.2f} px" if shared else "wheel radius = each panel's scale",
                   _legend_panel(H, W)))
    return panels


def _panel_size(H: int, W: int, max_panel_width: int, min_panel_width: int) -> tuple[int, int]:
    """(h, w) of a panel in the picture: shrunk to ``max_panel_width`` when wider, enlarged by an
    integer factor to at least ``min_panel_width`` when narrower (pixels stay square blocks)."""
    if W > max_panel_width:
        f = max_panel_width / W
        return max(1, round(H * f)), max(1, round(W * f))
    k = max(1, -(-min(min_panel_width, max_panel_width) // W))
    return H * k, W * k


def picture_shape(sample: Sample, columns: int = 4, *, max_panel_width: int = 640,
                  min_panel_width: int = 480) -> tuple[int, int]:
    """(height, width) of :func:`sample_picture`: ceil(panels / columns) rows of panels."""
    h, w = _panel_size(*sample.shape, max_panel_width, min_panel_width)
    rows = -(-len(sample_panels(sample)) // columns)
    return rows * h, columns * w


def _legend_panel(h: int, w: int) -> np.ndarray:
    """(h, w, 3) uint8 white panel with the colour wheel (diameter min(h, w) - 8) at its centre."""
    legend = np.full((h, w, 3), 255, np.uint8)
    s = max(min(h, w) - 8, 2)
    y0, x0 = (h - s) // 2, (w - s) // 2
    legend[y0:y0 + s, x0:x0 + s] = wheel_legend(s)
    return legend


def sample_picture(sample: Sample, columns: int = 4, *, max_panel_width: int = 640, min_panel_width: int = 480,
                   max_flow: float | None = None) -> np.ndarray:
    """All panels of :func:`sample_panels` in a grid, (rows*h, columns*w, 3) uint8 RGB.

    Panels wider than ``max_panel_width`` are shrunk (area interpolation: the picture is for
    looking, not measuring); panels narrower than ``min_panel_width`` are enlarged by an integer
    factor (nearest neighbour, so every sample pixel is a square block); labels and the wheel are
    drawn at the final size. ``max_flow``: the shared colour scale in px (default
    :func:`flow_scale`)."""
    H, W = sample.shape
    h, w = _panel_size(H, W, max_panel_width, min_panel_width)
    named = sample_panels(sample, max_flow=max_flow)
    panels = []
    for i, (name, img) in enumerate(named):
        if i == len(named) - 1:
            img = _legend_panel(h, w)
        elif (h, w) != (H, W):
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA if w < W else cv2.INTER_NEAREST)
        panels.append(_label(img, name))
    rows = -(-len(panels) // columns)
    grid = np.full((rows * h, columns * w, 3), 255, np.uint8)
    for i, img in enumerate(panels):
        r, c = divmod(i, columns)
        grid[r * h:(r + 1) * h, c * w:(c + 1) * w] = img
    return grid


def write_picture(sample: Sample, path, *, max_flow: float | None = None) -> Path:
    """Write :func:`sample_picture` as a PNG (atomically); returns the path."""
    return write_png(path, sample_picture(sample, max_flow=max_flow))


# -- pictures of capture frames (the renderer's passes) ---------------------------------------------

#: Cityscapes colours of the semantic ids used here (others grey).
SEMANTIC_COLORS = {7: (128, 64, 128), 8: (244, 35, 232), 11: (70, 70, 70), 12: (102, 102, 156),
                   13: (190, 153, 153), 18: (153, 153, 153), 19: (250, 170, 30), 20: (220, 220, 0),
                   21: (107, 142, 35), 22: (152, 251, 152), 23: (70, 130, 180), 24: (220, 20, 60),
                   25: (255, 0, 0), 26: (0, 0, 142), 27: (0, 0, 70), 28: (0, 60, 100), 29: (0, 0, 90),
                   30: (0, 0, 110), 31: (0, 80, 100), 32: (0, 0, 230), 33: (119, 11, 32)}


def depth_scale(depth: np.ndarray) -> float:
    """The inverse depth (1/m) drawn at full brightness by :func:`depth_to_rgb`: the 99th
    percentile of ``1 / depth`` over the pixels with a surface (1.0 when there is none)."""
    inv = np.where(depth > 0, 1.0 / np.maximum(depth, 1e-6), 0.0)
    return float(np.quantile(inv[depth > 0], 0.99)) if (depth > 0).any() else 1.0


def depth_to_rgb(depth: np.ndarray, top: float | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a depth map (H, W) (metres, 0 = no surface): inverse depth in the
    magma colour map, full brightness at ``top`` (1/m, default :func:`depth_scale`) and above
    (near = bright), black where there is no surface."""
    inv = np.where(depth > 0, 1.0 / np.maximum(depth, 1e-6), 0.0)
    top = depth_scale(depth) if top is None else float(top)
    g = np.clip(inv / max(top, 1e-9) * 255, 0, 255).astype(np.uint8)
    out = cv2.applyColorMap(g, cv2.COLORMAP_MAGMA)[..., ::-1].copy()
    out[depth <= 0] = 0
    return out


def ids_to_rgb(ids: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an id map (H, W) (instance or plane ids): a fixed pseudo-random
    colour per id, black for 0."""
    x = ids.astype(np.uint64) * np.uint64(2654435761)
    rgb = np.stack([(x >> np.uint64(s)) & np.uint64(255) for s in (0, 8, 16)], axis=-1).astype(np.uint8)
    rgb[ids == 0] = 0
    return rgb


def _text_scale(H: int) -> float:
    return max(0.4, H / 450)


def depth_bar_geometry(H: int, W: int) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1), exclusive ends: where :func:`draw_depth_bar` puts the colour bar in an
    (H, W) panel: a strip at the right edge, below the panel's label."""
    bw = max(4, W // 40)
    x1 = W - max(2, W // 100)
    y0 = int(round(40 * _text_scale(H)))
    y1 = H - max(3, H // 20)
    if y1 - y0 < 8:                                   # a very flat panel: the bar takes its height
        y0, y1 = 1, H - 1
    return x1 - bw, y0, x1, y1


def depth_ticks(top: float, length: int, min_gap: int = 1) -> list[tuple[float, int]]:
    """Ticks of a depth colour bar of ``length`` px (row 0 at full brightness, the nearest): round
    depths in metres (1, 2, 5 x 10^k) and the row of the bar whose colour they have in
    :func:`depth_to_rgb` with scale ``top`` (1/m), nearest first, at least ``min_gap`` rows apart."""
    ticks: list[tuple[float, int]] = []
    if length < 2 or not top > 0:
        return ticks
    for k in range(-2, 6):
        for m in (1, 2, 5):
            d = m * 10.0 ** k
            frac = 1.0 / (d * top)                     # the fraction of full brightness of depth d
            if frac > 1:
                continue
            row = int(round((1 - frac) * (length - 1)))
            if row > length - 1 - min_gap // 2 or (ticks and row - ticks[-1][1] < min_gap):
                continue
            ticks.append((round(d, 2), row))
    return ticks


def draw_depth_bar(tile: np.ndarray, top: float) -> list[tuple[float, int]]:
    """Draw the colour bar of a :func:`depth_to_rgb` panel drawn with scale ``top`` (1/m) into
    ``tile`` (H, W, 3) in place: the magma ramp from full brightness (top) to black (infinitely
    far, bottom) at :func:`depth_bar_geometry`, with ticks labelled in metres on its left.
    Returns the ticks as (metres, row of the picture)."""
    H, W = tile.shape[:2]
    x0, y0, x1, y1 = depth_bar_geometry(H, W)
    length = y1 - y0
    g = np.round(np.linspace(255, 0, length)).astype(np.uint8)[:, None]
    ramp = cv2.applyColorMap(g, cv2.COLORMAP_MAGMA)[..., ::-1]
    scale = _text_scale(H) * 0.8
    thick = max(1, int(round(scale)))
    (_, th), base = cv2.getTextSize("10 m", cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    ticks = [(d, y0 + r) for d, r in depth_ticks(top, length, th + base + 2)]
    labels = [f"{d:g} m" for d, _ in ticks]
    tw = max([cv2.getTextSize(s, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0][0] for s in labels] + [0])
    bx0 = max(0, x0 - tw - 8)
    back = tile[max(0, y0 - th // 2 - 2):min(H, y1 + th // 2 + 2), bx0:x1 + 1]
    back[:] = back // 3                                # darkened backing: the labels stay readable
    tile[y0:y1, x0:x1] = ramp[:, 0][:, None]
    for (_, y), text in zip(ticks, labels):
        tile[y, max(0, x0 - 3):x0] = 255
        (w, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
        cv2.putText(tile, text, (x0 - 5 - w, min(H - 1, y + th // 2)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    (255, 255, 255), thick, cv2.LINE_AA)
    return ticks


def amodal_to_rgb(cf) -> np.ndarray:
    """(H, W, 3) uint8 RGB of the amodal masks of a ``CameraFrame``: the visible part of each
    object (where the frame's instance map holds its id) in its :func:`ids_to_rgb` colour, the
    hidden part hatched (diagonal stripes of the colour lightened halfway to white, and the
    colour at a quarter), every whole mask outlined in white (also where a nearer object covers
    it); black where there is no object."""
    H, W = cf.intrinsics.shape
    out = np.zeros((H, W, 3), np.uint8)
    stripe = max(2, H // 60)
    yy, xx = np.mgrid[0:H, 0:W]
    hatch = ((xx + yy) // stripe) % 2 == 0
    edges = np.zeros((H, W), bool)
    visible = []
    for oid, od in sorted(cf.objects.items(), key=lambda kv: -kv[1].depth[kv[1].mask].mean()):
        x0, y0, x1, y1 = od.window
        colour = ids_to_rgb(np.array([oid]))[0].astype(np.uint16)
        vis = od.mask & (cf.instance[y0:y1, x0:x1] == oid)
        hid = od.mask & ~vis
        win, hw = out[y0:y1, x0:x1], hatch[y0:y1, x0:x1]
        win[hid & hw] = ((colour + 255) // 2).astype(np.uint8)
        win[hid & ~hw] = (colour // 4).astype(np.uint8)
        visible.append(((x0, y0, x1, y1), vis, colour.astype(np.uint8)))
        m = np.pad(od.mask, 1)
        edge = od.mask & ~(m[:-2, 1:-1] & m[2:, 1:-1] & m[1:-1, :-2] & m[1:-1, 2:])
        edges[y0:y1, x0:x1] |= edge
    for (x0, y0, x1, y1), vis, colour in visible:      # visible parts never overlap
        out[y0:y1, x0:x1][vis] = colour
    out[edges] = 255
    return out


def frame_picture(cf) -> np.ndarray:
    """(2H, 3W, 3) uint8 RGB picture of the passes of one capture frame (a ``CameraFrame``): rgb,
    depth, empty-scene depth (each with its colour bar in metres, :func:`draw_depth_bar`) /
    instances, semantic ids (:data:`SEMANTIC_COLORS`), amodal masks (:func:`amodal_to_rgb`: the
    visible part of each object solid, the hidden part hatched, each mask outlined). Draws on
    copies, never on the frame's own arrays."""
    H, W = cf.intrinsics.shape
    sem = np.full((H, W, 3), 128, np.uint8)
    for k, c in SEMANTIC_COLORS.items():
        sem[cf.semantic == k] = c
    tops = {"depth": depth_scale(cf.depth), "empty scene depth": depth_scale(cf.background)}
    panels = [("rgb", cf.rgb if cf.rgb is not None else np.zeros((H, W, 3), np.uint8)),
              ("depth", depth_to_rgb(cf.depth, tops["depth"])),
              ("empty scene depth", depth_to_rgb(cf.background, tops["empty scene depth"])),
              ("instance", ids_to_rgb(cf.instance)), ("semantic", sem),
              ("amodal masks (hatched: hidden)", amodal_to_rgb(cf))]
    grid = np.zeros((2 * H, 3 * W, 3), np.uint8)
    for i, (name, img) in enumerate(panels):
        r, c = divmod(i, 3)
        tile = np.array(img, np.uint8, copy=True)          # never draw on the capture's own arrays
        if name in tops:
            draw_depth_bar(tile, tops[name])
        scale = _text_scale(H)
        cv2.putText(tile, name, (int(4 * scale), int(30 * scale)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    (255, 255, 255), max(1, int(round(scale))), cv2.LINE_AA)
        grid[r * H:(r + 1) * H, c * W:(c + 1) * W] = tile
    return grid


# -- amodal instance masks of a sample ---------------------------------------------------------------

def outline_colour(instance_id: int) -> tuple[int, int, int]:
    """The RGB colour of an object in :func:`amodal_outlines`: a bright, saturated hue drawn from its
    instance id (golden-ratio steps around the hue circle, so neighbouring ids differ)."""
    import colorsys
    r, g, b = colorsys.hsv_to_rgb((int(instance_id) * 0.6180339887498949) % 1.0, 0.85, 1.0)
    return int(round(r * 255)), int(round(g * 255)), int(round(b * 255))


def amodal_outlines(sample: Sample, *, thickness: int | None = None, dash: int | None = None,
                    labels: bool = True) -> np.ndarray:
    """(H, W, 3) uint8 RGB picture of the amodal instance masks of a sample: frame t (dimmed to 60%;
    mid grey without RGB) with the outline of every object in the levels, whole also where it is
    hidden, in its :func:`outline_colour`.

    An object's amodal mask at its level n is ``(M{n}.mask > 0) & (M{n}.instance == id)``; its
    outline is the mask's boundary pixels (the contours of :func:`cv2.findContours`, in order). An
    outline pixel is drawn solid where the object is visible there: where its own visible mask
    (``full.instance == id``) holds that pixel or one of its 8 neighbours; elsewhere (hidden by a
    nearer object) dashed, ``dash`` pixels on and ``dash`` off along the outline, each hidden run
    starting with a dash. Outline pixels on the image's edge (where the frame cuts the object) are
    not drawn. Deeper levels are drawn first, so a nearer object's outline lies on top.

    ``thickness``: line width in pixels (default ``max(1, H // 240)``); ``dash``: dash length in
    pixels (default ``max(3, 4 * thickness)``); ``labels``: each object's class name at the top
    left corner of its box (``bbox`` of meta.json), for boxes at least one and a half text lines
    tall. Draws on a copy, never on the sample's arrays."""
    H, W = sample.shape
    t = max(1, H // 240) if thickness is None else thickness
    d = max(3, 4 * t) if dash is None else dash
    for name, v in (("thickness", t), ("dash", d)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    ch = sample.channels
    rgb = sample.rgb if sample.rgb is not None else np.full((H, W, 3), 128, np.uint8)
    out = (rgb.astype(np.uint16) * 3 // 5).astype(np.uint8)
    visible_ids = ch["full.instance"]
    near = np.ones((3, 3), np.uint8)
    wide = np.ones((t, t), np.uint8)
    objects = sorted((o for o in sample.meta.get("objects", []) if o.get("level") is not None),
                     key=lambda o: (-o["level"], o["instance_id"]))
    boxes = []
    for o in objects:
        oid, n = int(o["instance_id"]), int(o["level"])
        if f"M{n}.mask" not in ch:
            continue
        x0, y0, x1, y1 = o.get("bbox") or (0, 0, W, H)
        wx0, wy0, wx1, wy1 = max(0, x0 - 1), max(0, y0 - 1), min(W, x1 + 1), min(H, y1 + 1)
        win = (slice(wy0, wy1), slice(wx0, wx1))
        amodal = (ch[f"M{n}.mask"][win] > 0) & (ch[f"M{n}.instance"][win] == oid)
        if not amodal.any():
            continue
        seen = cv2.dilate((visible_ids[win] == oid).astype(np.uint8), near) > 0
        contours, _ = cv2.findContours(np.pad(amodal, 1).astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        draw = np.zeros(amodal.shape, np.uint8)
        for contour in contours:
            run = 0                                    # pixels into the current hidden run
            for x, y in contour[:, 0, :] - 1:
                if wx0 + x in (0, W - 1) or wy0 + y in (0, H - 1):
                    run = 0
                elif seen[y, x]:
                    draw[y, x], run = 1, 0
                else:
                    draw[y, x] = (run // d) % 2 == 0
                    run += 1
        if t > 1:
            draw = cv2.dilate(draw, wide)
        out[win][draw > 0] = outline_colour(oid)
        boxes.append((oid, o.get("class_name") or str(oid), (x0, y0, x1, y1)))
    if labels:
        scale = max(0.3, H / 900)
        for oid, text, (x0, y0, _, y1) in boxes:
            (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
            if y1 - y0 < 1.5 * (th + base):
                continue
            ty = y0 - base - 1 if y0 >= th + base + 2 else y0 + th + 1
            bx0, bx1 = max(0, x0), min(W, x0 + tw + 2)
            out[max(0, ty - th - 1):min(H, ty + base), bx0:bx1] //= 3     # a dark backing: readable text
            cv2.putText(out, text, (x0 + 1, ty), cv2.FONT_HERSHEY_SIMPLEX, scale, outline_colour(oid), 1,
                        cv2.LINE_AA)
    return out


def track_colour(i: int) -> tuple[int, int, int]:
    """A bright RGB colour of track ``i`` (the same in every picture)."""
    rng = np.random.default_rng(int(i))
    c = rng.integers(80, 256, 3)
    c[rng.integers(3)] = 255
    return tuple(int(x) for x in c)


def _tracks_in_frame(tracks) -> np.ndarray:
    """(N, T) bool: the point is in front of the camera, inside the image, at a finite position."""
    return np.isfinite(tracks.target_points).all(axis=-1) & ~tracks.out_of_frame & ~tracks.behind_camera


def tracks_coming_back(tracks) -> np.ndarray:
    """Indices of the tracks of participants that are hidden behind a surface at some frame and
    seen again later (the ones that show what amodal tracks are)."""
    xy_ok = _tracks_in_frame(tracks)
    hidden = tracks.occluded & xy_ok
    seen = ~tracks.occluded & xy_ok
    first_hidden = np.where(hidden.any(axis=1), np.argmax(hidden, axis=1), tracks.n_frames)
    later_seen = (seen & (np.arange(tracks.n_frames)[None] > first_hidden[:, None])).any(axis=1)
    return np.flatnonzero((tracks.instance_id > 0) & hidden.any(axis=1) & later_seen)


def tracks_strip(tracks, images: dict, shown, picked) -> np.ndarray:
    """(H, W', 3) uint8 RGB: the frames ``shown`` (indices) side by side, each its image
    (``images[t]``, (H, W, 3) uint8 RGB, dimmed; mid grey where None) with the tracks ``picked``:
    a filled dot where the point is seen, a hollow ring where it is hidden (behind a surface), and
    its path so far. Positions are the tracks' raster ``target_points`` drawn at our pixel centres
    (``- 0.5``), to a quarter pixel."""
    if tracks.image_size is None:
        raise ValueError("the tracks have no image_size: the picture needs the image's size")
    H, W = tracks.image_size
    xy = tracks.target_points.astype(np.float64) - RASTER_OFFSET
    in_frame = _tracks_in_frame(tracks)
    hidden = tracks.occluded & in_frame
    r = max(2, round(min(H, W) / 90))
    panels = []
    for t in shown:
        rgb = images.get(t)
        img = np.full((H, W, 3), 128, np.uint8) if rgb is None else rgb
        img = np.ascontiguousarray((img.astype(np.float32) * 0.7).astype(np.uint8))
        for i in picked:
            colour = track_colour(int(i))
            path = [tuple(np.round(xy[i, k] * 4).astype(int)) for k in range(t + 1) if in_frame[i, k]]
            for a, b in zip(path, path[1:]):
                cv2.line(img, a, b, colour, 1, cv2.LINE_AA, shift=2)
            if in_frame[i, t]:
                centre = tuple(np.round(xy[i, t] * 4).astype(int))
                cv2.circle(img, centre, 4 * r, colour, 1 if hidden[i, t] else -1, cv2.LINE_AA, shift=2)
        panels.append(_label(img, f"frame {tracks.frames[t]}"))
    strip = np.concatenate([np.pad(p, ((0, 0), (0, 4), (0, 0))) for p in panels], axis=1)[:, :-4]
    return np.ascontiguousarray(strip)


__all__ = ["SEMANTIC_COLORS", "WHEEL", "amodal_outlines", "amodal_to_rgb", "depth_bar_geometry", "depth_scale", "depth_ticks",
           "depth_to_rgb", "draw_depth_bar", "flow_scale", "flow_to_rgb", "frame_picture", "ids_to_rgb",
           "layer_scale", "outline_colour", "picture_shape", "sample_panels", "sample_picture", "track_colour",
           "tracks_coming_back", "tracks_strip", "wheel_legend", "write_picture"]
