"""PNG plots of a :class:`~.histograms.StatsAccumulator` (matplotlib, Agg backend): y = fraction of
the source's pixels per bin, log scale, because counts of sources of different sizes are not
comparable.

``fig4.png`` direction and du/dx, standard and amodal flow vs KITTI (the paper's Fig. 4);
``{histogram}.png`` one per flow histogram (standard, M0, objects, KITTI); ``occlusion.png`` objects
per level, pixels per level, occluded fraction per object, levels per frame.
"""
from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from ..io import write_file
from ..schema import NUM_LEVELS
from .histograms import FLOW_BINS, OCCLUDED_FRACTION_BINS, StatsAccumulator

__all__ = ["plot_report"]

#: (source, legend label, colour, line style) of the per-histogram plots
_PLOT_SOURCES = (("full", "ours: standard flow", "C0", "-"), ("M0", "ours: M0 background", "C2", "-"),
                 ("objects", "ours: objects M1..M7", "C1", "-"), ("kitti", "KITTI flow_occ", "k", "--"))
#: ... and of fig4.png
_FIG4_SOURCES = (("full", "ours: standard flow", "C0", "-"), ("amodal", "ours: amodal M0..M7", "C1", "-"),
                 ("kitti", "KITTI flow_occ", "k", "--"))

_PLOT_LABELS = {"direction": "direction atan2(v, u) [deg] (90 = downwards)",
                "dudx": "du/dx [px/px] (horizontally adjacent valid pixels)",
                "dudy": "du/dy [px/px] (vertically adjacent valid pixels)",
                "magnitude": "flow magnitude [px]"}


def _plot_hist(ax, acc: StatsAccumulator, name: str, sources=_PLOT_SOURCES) -> None:
    b = FLOW_BINS[name]
    scale = 180 / math.pi if name == "direction" else 1.0
    edges = b.edges * scale
    for src, label, colour, style in sources:
        h = acc.flow[src].hist[name]
        if h.n == 0:
            continue
        frac = h.counts / h.n
        ax.stairs(np.where(frac > 0, frac, np.nan), edges, color=colour, linestyle=style,
                  label=f"{label} (n={h.n})")
    ax.set_yscale("log")
    ax.set_xlabel(_PLOT_LABELS[name])
    ax.set_ylabel("fraction of pixels per bin (log)" if name in ("direction", "magnitude")
                  else "fraction of pixel pairs per bin (log)")
    if name == "direction":
        ax.set_xlim(edges[0], edges[-1])
    if name in ("dudx", "dudy"):
        ax.set_xlim(-2, 2)
    if name == "magnitude":
        # the right end of the highest bin any source fills (all of a source may lie above the range)
        top = max([acc.flow[s].hist[name].bins.edges[np.nonzero(acc.flow[s].hist[name].counts)[0].max() + 1]
                   for s, *_ in sources if np.any(acc.flow[s].hist[name].counts)] or [10.0])
        ax.set_xlim(0, min(512, top * 1.05))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)


def _save(plt, fig, path: Path) -> Path:
    """Write ``fig`` as PNG (no software tag: byte-identical reruns) and close it."""
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    write_file(path, buf.getvalue())
    plt.close(fig)
    return path


def _plot_fig4(plt, acc: StatsAccumulator, path: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    _plot_hist(axes[0], acc, "direction", _FIG4_SOURCES)
    _plot_hist(axes[1], acc, "dudx", _FIG4_SOURCES)
    return _save(plt, fig, path)


def _plot_flow_histogram(plt, acc: StatsAccumulator, name: str, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.5, 4))
    _plot_hist(ax, acc, name)
    return _save(plt, fig, path)


def _plot_occlusion(plt, acc: StatsAccumulator, path: Path) -> Path:
    occ = acc.occlusion
    lv = np.arange(NUM_LEVELS)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    axes[0, 0].bar(lv[1:], occ.objects_per_level[1:], color="C1")
    axes[0, 0].set(xlabel="occlusion level", ylabel="objects", title="objects per level")
    axes[0, 1].bar(lv - 0.2, occ.mask_pixels, width=0.4, label="mask (amodal)", color="C0")
    axes[0, 1].bar(lv + 0.2, occ.occluded_pixels, width=0.4, label="occluded (mask & !visible)", color="C3")
    axes[0, 1].set(xlabel="level (0 = M0 background)", ylabel="pixels", title="pixels per level")
    axes[0, 1].set_yscale("log")
    axes[0, 1].legend(fontsize=7)
    ob = OCCLUDED_FRACTION_BINS
    axes[1, 0].stairs(occ.occluded_fraction.counts, ob.edges, fill=True, color="C3")
    axes[1, 0].set(xlabel="occluded fraction of the object", ylabel="objects",
                   title=f"occluded fraction per object ({occ.unoccluded_objects} unoccluded)")
    axes[1, 1].bar(lv, occ.deepest_level, color="C2")
    axes[1, 1].set(xlabel="deepest object level in the sample", ylabel="samples", title="levels per frame")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    return _save(plt, fig, path)


def plot_report(acc: StatsAccumulator, out) -> list[Path]:
    """PNGs under ``out``: fig4.png (direction and du/dx, ours vs KITTI, the paper's Fig. 4 style),
    one per histogram (``{name}.png``) and occlusion.png; returns the paths written."""
    from ..extras import require
    matplotlib = require("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    written = [_plot_fig4(plt, acc, out / "fig4.png")]
    written += [_plot_flow_histogram(plt, acc, name, out / f"{name}.png") for name in FLOW_BINS]
    written.append(_plot_occlusion(plt, acc, out / "occlusion.png"))
    return written
