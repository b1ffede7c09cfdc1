"""Deterministic procedural textures: the same (name, seed) always gives the same image.

:func:`texture` (cached) and the registry :data:`TEXTURES` (name -> function of the seed) are the
interface; the functions themselves are private.

Every texture is an (H, W, 3) uint8 RGB image that tiles seamlessly (periodic noise made in the
Fourier domain, patterns on a whole number of periods). Row index = texture v, column = texture u.
A material's colour multiplies the texture in the renderer, so the neutral textures (``paint``,
``plain``, ``cloth``) are near white and carry only detail.

``road`` is the town's standard cross-section (:data:`ROAD_WIDTH_M` across, :data:`ROAD_TILE_M`
along): parking strips, four lanes, solid edge lines, dashed lane lines and a double centre line.
"""
from __future__ import annotations

import zlib
from functools import lru_cache

import numpy as np

from ..scene.records import TEXTURE_NAMES

__all__ = ["LANE_M", "LINE_M", "N_LANES", "PARKING_M", "ROAD_TILE_M", "ROAD_WIDTH_M", "TEXTURES", "texture"]

#: road cross-section (metres from the right edge, y = -ROAD_WIDTH_M / 2, to the left edge).
PARKING_M = 2.5
LANE_M = 3.5
N_LANES = 4
ROAD_WIDTH_M = 2 * PARKING_M + N_LANES * LANE_M
ROAD_TILE_M = 12.0
LINE_M = 0.15


def _rng(name: str, seed: int) -> np.random.Generator:
    return np.random.default_rng([zlib.crc32(name.encode()), int(seed) & 0xFFFFFFFF])


def _fractal_noise(rng: np.random.Generator, h: int, w: int, beta: float = 2.0) -> np.ndarray:
    """Periodic 1/f^beta noise, (h, w) float64 scaled to 0..1."""
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    f = np.hypot(fx, fy)
    f[0, 0] = 1.0
    spec = (rng.standard_normal((h, w)) + 1j * rng.standard_normal((h, w))) / f ** (beta / 2)
    spec[0, 0] = 0
    n = np.fft.ifft2(spec).real
    n -= n.min()
    return n / max(n.max(), 1e-12)


def _rgb(gray: np.ndarray, color) -> np.ndarray:
    return np.clip(gray[..., None] * np.asarray(color, float)[None, None, :], 0, 255)


def _u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _two_scale(name: str, seed: int, betas, weights, base: float, gain: float, color,
               h: int = 128, w: int = 128) -> np.ndarray:
    """``base + gain * n`` tinted by ``color``, n = the ``weights`` mix of coarse and fine periodic
    noise (1/f^beta, ``betas`` = (coarse, fine)): the look of asphalt, concrete, grass, foliage."""
    rng = _rng(name, seed)
    n = weights[0] * _fractal_noise(rng, h, w, betas[0]) + weights[1] * _fractal_noise(rng, h, w, betas[1])
    return _rgb(base + gain * n, color)


def _asphalt(seed: int, h: int = 128, w: int = 128) -> np.ndarray:
    return _two_scale("asphalt", seed, (1.2, 2.4), (0.55, 0.45), 70, 60, (1.0, 1.0, 1.02), h, w)


def _road(seed: int) -> np.ndarray:
    """Across (rows) ROAD_WIDTH_M at ~3.7 cm per pixel, along (columns) ROAD_TILE_M."""
    h, w = 512, 320
    img = _asphalt(seed, h, w)
    y = (np.arange(h) + 0.5) / h * ROAD_WIDTH_M
    x = (np.arange(w) + 0.5) / w * ROAD_TILE_M
    paint = np.zeros((h, w), bool)

    def line(offset, dashed=False):
        rows = np.abs(y - offset) <= LINE_M / 2
        cols = (x % 6.0) < 3.0 if dashed else np.ones(w, bool)
        paint[np.ix_(rows, cols)] = True

    line(PARKING_M)
    line(ROAD_WIDTH_M - PARKING_M)
    for k in range(1, N_LANES):
        off = PARKING_M + k * LANE_M
        if k == N_LANES // 2:
            line(off - 0.12)
            line(off + 0.12)
        else:
            line(off, dashed=True)
    wear = _fractal_noise(_rng("road-wear", seed), h, w, 1.5)
    img[paint] = (215 + 25 * wear[paint])[:, None]
    return img


def _crosswalk(seed: int) -> np.ndarray:
    """Zebra bars alternating along v (0.5 m white, 0.5 m asphalt per 1 m tile)."""
    h, w = 64, 64
    img = _asphalt(seed, h, w)
    stripe = (np.arange(h) + 0.5) / h < 0.5
    img[stripe, :] = 225
    return img


def _sidewalk(seed: int) -> np.ndarray:
    """Paving slabs of 0.5 m (tile = 1 m, 2 x 2 slabs) with mortar joints."""
    rng = _rng("sidewalk", seed)
    h = w = 128
    n = _fractal_noise(rng, h, w, 1.8)
    slab = rng.uniform(-12, 12, (2, 2))
    idx = (np.arange(h) * 2) // h
    base = 165 + 35 * n + slab[idx[:, None], idx[None, :]]
    joint = ((np.arange(h) % 64) < 3)
    base[joint, :] = 110
    base[:, joint] = 110
    return _rgb(base, (1.0, 0.98, 0.95))


def _facade(seed: int) -> np.ndarray:
    """One bay of a building: wall with a window (tile = 4 m wide x 3.5 m floor)."""
    rng = _rng("facade", seed)
    h, w = 112, 128
    wall = np.asarray(rng.uniform([150, 110, 90], [220, 200, 180]))
    n = _fractal_noise(rng, h, w, 2.0)
    img = _rgb(0.8 + 0.4 * n, wall)
    r0, r1 = int(0.3 * h), int(0.8 * h)
    c0, c1 = int(0.25 * w), int(0.75 * w)
    glass = 40 + 60 * _fractal_noise(rng, r1 - r0, c1 - c0, 1.0)
    img[r0:r1, c0:c1] = _rgb(glass, (0.8, 0.9, 1.1))
    img[r0 - 3:r0, c0 - 3:c1 + 3] = 235
    img[(r0 + r1) // 2, c0:c1] = 200
    return img


def _plaster(seed: int) -> np.ndarray:
    """Rendered wall (tile 2 m): fine grain over blotches, no painted windows (the walls of
    buildings whose windows are geometry)."""
    return _two_scale("plaster", seed, (1.2, 2.8), (0.6, 0.4), 170, 60, (1.0, 0.93, 0.84))


def _brick(seed: int) -> np.ndarray:
    """Bricks 0.25 x 0.0625 m in running bond (tile 1 m)."""
    rng = _rng("brick", seed)
    h = w = 128
    rows = np.arange(h) // 8
    cols = (np.arange(w)[None, :] + (rows[:, None] % 2) * 16) // 32
    shade = rng.uniform(-25, 25, (16, 8))
    base = 150 + shade[rows[:, None] % 16, cols % 8] + 30 * _fractal_noise(rng, h, w, 2.0)
    img = _rgb(base, (1.0, 0.55, 0.42))
    img[np.arange(h) % 8 == 0] = 190
    mortar = ((np.arange(w)[None, :] + (rows[:, None] % 2) * 16) % 32) == 0
    img[mortar] = 190
    return img


def _concrete(seed: int) -> np.ndarray:
    return _two_scale("concrete", seed, (1.4, 2.6), (0.6, 0.4), 130, 70, (1.0, 1.0, 0.97))


def _grass(seed: int) -> np.ndarray:
    return _two_scale("grass", seed, (0.8, 2.2), (0.5, 0.5), 60, 110, (0.55, 0.85, 0.35))


def _foliage(seed: int) -> np.ndarray:
    return _two_scale("foliage", seed, (0.6, 2.0), (0.5, 0.5), 40, 150, (0.35, 0.75, 0.25))


def _bark(seed: int) -> np.ndarray:
    rng = _rng("bark", seed)
    n = _fractal_noise(rng, 128, 16, 1.6)
    n = np.repeat(n, 8, axis=1)
    return _rgb(50 + 90 * n, (0.75, 0.55, 0.4))


def _paint(seed: int) -> np.ndarray:
    """Near-white detail for car bodies (the material colour gives the paint colour)."""
    rng = _rng("paint", seed)
    n = _fractal_noise(rng, 64, 64, 2.2)
    img = _rgb(205 + 50 * n, (1.0, 1.0, 1.0))
    img[30:33] = 150          # a trim line
    return img


def _glass(seed: int) -> np.ndarray:
    rng = _rng("glass", seed)
    n = _fractal_noise(rng, 64, 64, 1.2)
    g = np.linspace(30, 90, 64)[:, None] + 40 * n
    return _rgb(g, (0.75, 0.85, 1.0))


def _tyre(seed: int) -> np.ndarray:
    rng = _rng("tyre", seed)
    n = _fractal_noise(rng, 32, 32, 1.5)
    img = _rgb(25 + 30 * n, (1.0, 1.0, 1.0))
    img[:, ::4] = 15
    return img


def _cloth(seed: int) -> np.ndarray:
    rng = _rng("cloth", seed)
    n = _fractal_noise(rng, 64, 64, 1.0)
    weave = ((np.arange(64)[:, None] + np.arange(64)[None, :]) % 4 < 2) * 18
    return _rgb(200 + 40 * n - weave, (1.0, 1.0, 1.0))


def _skin(seed: int) -> np.ndarray:
    rng = _rng("skin", seed)
    tone = rng.uniform(0.45, 1.0)
    n = _fractal_noise(rng, 32, 32, 2.0)
    return _rgb(170 + 50 * n, (1.0 * tone + 0.1, 0.78 * tone + 0.08, 0.62 * tone + 0.05))


def _metal(seed: int) -> np.ndarray:
    rng = _rng("metal", seed)
    n = _fractal_noise(rng, 64, 8, 1.0)
    return _rgb(140 + 60 * np.repeat(n, 8, axis=1), (0.95, 0.97, 1.0))


def _sign(seed: int) -> np.ndarray:
    """A sign face: white with a red border and a dark symbol."""
    rng = _rng("sign", seed)
    img = np.full((64, 64, 3), 235.0)
    yy, xx = np.mgrid[0:64, 0:64]
    r = np.hypot(xx - 31.5, yy - 31.5)
    img[r > 24] = (200, 25, 30)
    k = int(rng.integers(0, 3))
    sym = [np.abs(xx - 31.5) < 4, np.abs(yy - 31.5) < 4, (np.abs(xx - yy) < 4) & (r < 20)][k]
    img[sym & (r <= 20)] = 30
    return img


def _plain(seed: int) -> np.ndarray:
    rng = _rng("plain", seed)
    return _rgb(215 + 40 * _fractal_noise(rng, 32, 32, 2.0), (1.0, 1.0, 1.0))


TEXTURES = {"asphalt": _asphalt, "road": _road, "crosswalk": _crosswalk, "sidewalk": _sidewalk,
            "facade": _facade, "brick": _brick, "concrete": _concrete, "grass": _grass,
            "foliage": _foliage, "bark": _bark, "paint": _paint, "glass": _glass, "tyre": _tyre,
            "cloth": _cloth, "skin": _skin, "metal": _metal, "sign": _sign, "plain": _plain,
            "plaster": _plaster}
if tuple(TEXTURES) != TEXTURE_NAMES:       # the scene's vocabulary and what is drawn are one list
    raise RuntimeError(f"textures drawn {tuple(TEXTURES)} differ from the scene's TEXTURE_NAMES {TEXTURE_NAMES}")


@lru_cache(maxsize=256)
def texture(name: str, seed: int) -> np.ndarray:
    """The texture ``name`` with variant ``seed``: (H, W, 3) uint8 RGB, read-only, cached."""
    if name not in TEXTURES:
        raise ValueError(f"texture {name!r} is unknown; known: {', '.join(sorted(TEXTURES))}")
    img = _u8(TEXTURES[name](int(seed)))
    img.setflags(write=False)
    return img
