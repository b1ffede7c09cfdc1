"""Image statistics that need no network: how much our RGB frames look like KITTI's pictures.

Four statistics of an RGB image (H, W, 3) uint8, each on fixed bins so that partial counts merge
exactly (:class:`ImageStats`):

``gradient``        histogram of the grey level's gradient magnitude (central differences, grey
                    0 .. 255 by Rec. 601 luma; 64 bins of 2 grey levels per pixel, the last one
                    holding everything from 126 up)
``spectrum_slope``  the slope of the radially averaged power spectrum in log-log axes (grey, mean
                    removed, Hann window; frequencies from 4 cycles per image height to 0.25 cycles
                    per pixel, 16 logarithmic bins, a least-squares line): about -2 for natural
                    images; a number per image, not a histogram
``saturation``      histogram of the HSV saturation (max - min) / max of the channels (0 where the
                    pixel is black), 32 bins on 0 .. 1
``brightness``      histogram of the grey level (Rec. 601 luma), 64 bins of 4 on 0 .. 256

Distances between two sets of images (:func:`image_distances`): the Jensen-Shannon divergence in
nats of each histogram (:func:`.compare.js_divergence`), and for the spectrum the difference of the
sets' mean slopes (first minus second).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .compare import js_divergence
from .histograms import Bins

__all__ = ["IMAGE_HISTOGRAMS", "IMAGE_STATISTICS", "ImageStats", "brightness_histogram", "gradient_histogram",
           "grey", "image_distances", "saturation_histogram", "spectrum_slope"]

IMAGE_HISTOGRAMS = ("gradient", "saturation", "brightness")
IMAGE_STATISTICS = ("gradient", "spectrum_slope", "saturation", "brightness")
_GRADIENT_BINS = Bins("gradient", "grey level gradient magnitude (central differences)", "grey/px", 0.0, 2.0, 64)
_SATURATION_BINS = Bins("saturation", "HSV saturation (max - min) / max", "1", 0.0, 1.0 / 32, 32)
_BRIGHTNESS_BINS = Bins("brightness", "grey level (Rec. 601 luma)", "grey", 0.0, 4.0, 64)
#: the fitted band of the power spectrum: from this many cycles per image height (the shorter side) ...
SPECTRUM_LOW_CYCLES = 4.0
#: ... to this many cycles per pixel
SPECTRUM_HIGH = 0.25
_SPECTRUM_BINS = 16


def _rgb(image) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"expected (H, W, 3) uint8 RGB, got {img.shape} {img.dtype}")
    return img


def grey(image) -> np.ndarray:
    """(H, W) float64 grey level 0 .. 255 (Rec. 601 luma) of an (H, W, 3) uint8 RGB image."""
    img = _rgb(image).astype(np.float64)
    return 0.299 * img[..., 0] + 0.587 * img[..., 1] + 0.114 * img[..., 2]


def _binned(values: np.ndarray, bins: Bins) -> np.ndarray:
    """(n,) int64 counts of ``values`` on ``bins``, those below the first bin in it and those above
    the last one in that."""
    c = bins.count(values)
    c[1] += c[0]
    c[-2] += c[-1]
    return c[1:-1]


def gradient_histogram(image) -> np.ndarray:
    """(64,) int64 counts of the grey level's gradient magnitude (central differences, so
    (H - 2) (W - 2) pixels: the border has none), bins of 2 grey levels per pixel, the last one open."""
    return _gradient_counts(grey(image))


def _gradient_counts(g: np.ndarray) -> np.ndarray:
    gx = (g[1:-1, 2:] - g[1:-1, :-2]) / 2.0
    gy = (g[2:, 1:-1] - g[:-2, 1:-1]) / 2.0
    return _binned(np.hypot(gx, gy), _GRADIENT_BINS)


def saturation_histogram(image) -> np.ndarray:
    """(32,) int64 counts of the HSV saturation (max - min) / max (0 for black pixels) on 0 .. 1."""
    img = _rgb(image).astype(np.int64)
    hi, lo = img.max(axis=2), img.min(axis=2)
    sat = np.where(hi > 0, (hi - lo) / np.maximum(hi, 1), 0.0)
    return _binned(sat, _SATURATION_BINS)


def brightness_histogram(image) -> np.ndarray:
    """(64,) int64 counts of the grey level (bins of 4 on 0 .. 256)."""
    return _binned(grey(image), _BRIGHTNESS_BINS)


def spectrum_slope(plane) -> float:
    """The slope of log power against log frequency of a grey image ``plane`` (H, W) (any real
    dtype; or an RGB uint8 image, taken to :func:`grey`): mean removed, a Hann window, the power
    |FFT|^2 averaged in 16 logarithmic bins of the radial frequency from ``4 / min(H, W)`` to 0.25
    cycles per pixel, a least-squares line through (log mean frequency, log mean power) of the
    bins that hold any. An image whose power falls as f^-a gives about -a."""
    a = np.asarray(plane)
    g = grey(a) if a.ndim == 3 else a.astype(np.float64)
    if g.ndim != 2 or min(g.shape) < 16:
        raise ValueError(f"expected an (H, W) image of at least 16x16, got {a.shape}")
    h, w = g.shape
    g = (g - g.mean()) * np.outer(np.hanning(h), np.hanning(w))
    power = np.abs(np.fft.rfft2(g)) ** 2
    f = np.hypot(np.fft.fftfreq(h)[:, None], np.fft.rfftfreq(w)[None, :])
    lo, hi = SPECTRUM_LOW_CYCLES / min(h, w), SPECTRUM_HIGH
    edges = np.geomspace(lo, hi, _SPECTRUM_BINS + 1)
    k = np.digitize(f.ravel(), edges) - 1
    inside = (k >= 0) & (k < _SPECTRUM_BINS)
    n = np.bincount(k[inside], minlength=_SPECTRUM_BINS)
    sum_f = np.bincount(k[inside], weights=f.ravel()[inside], minlength=_SPECTRUM_BINS)
    sum_p = np.bincount(k[inside], weights=power.ravel()[inside], minlength=_SPECTRUM_BINS)
    used = (n > 0) & (sum_p > 0)
    if used.sum() < 2:
        raise ValueError("the power spectrum is empty (a constant image)")
    slope, _ = np.polyfit(np.log(sum_f[used] / n[used]), np.log(sum_p[used] / n[used]), 1)
    return float(slope)


@dataclass
class ImageStats:
    """Counts of the histograms (``IMAGE_HISTOGRAMS``) and the spectrum slopes of a set of images;
    ``merge`` sums counts and joins slopes in order (exact: any split of the images, the same sums)."""
    counts: dict = field(default_factory=lambda: {"gradient": np.zeros(_GRADIENT_BINS.n, np.int64),
                                                  "saturation": np.zeros(_SATURATION_BINS.n, np.int64),
                                                  "brightness": np.zeros(_BRIGHTNESS_BINS.n, np.int64)})
    slopes: list = field(default_factory=list)

    def add(self, image) -> "ImageStats":
        img = _rgb(image)
        g = grey(img)                      # once for the three statistics of the grey level
        self.counts["gradient"] += _gradient_counts(g)
        self.counts["saturation"] += saturation_histogram(img)
        self.counts["brightness"] += _binned(g, _BRIGHTNESS_BINS)
        self.slopes.append(spectrum_slope(g))
        return self

    def merge(self, other: "ImageStats") -> "ImageStats":
        return ImageStats({k: self.counts[k] + other.counts[k] for k in IMAGE_HISTOGRAMS},
                          self.slopes + other.slopes)

    @property
    def images(self) -> int:
        return len(self.slopes)

    @property
    def mean_slope(self) -> float | None:
        return float(np.mean(self.slopes)) if self.slopes else None


def image_distances(a: ImageStats, b: ImageStats) -> dict:
    """``{gradient, saturation, brightness}``: JS divergences (nats) of ``a``'s histograms to ``b``'s;
    ``spectrum_slope``: ``a``'s mean slope minus ``b``'s. Both sets must hold images."""
    if not a.images or not b.images:
        raise ValueError("image distances need images on both sides")
    out = {h: js_divergence(a.counts[h], b.counts[h]) for h in IMAGE_HISTOGRAMS}
    out["spectrum_slope"] = a.mean_slope - b.mean_slope
    return {k: out[k] for k in IMAGE_STATISTICS}
