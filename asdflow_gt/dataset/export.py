"""``asdflow-gt export DATA --format kitti|kitti-sceneflow|sintel|flo|asd|kins --out DIR``: samples in the layouts others read.

* ``kitti``: KITTI 2015's ``training/`` layout, one numbered pair per forward sample (n counts the
  forward samples in key order from 0)::

      training/image_2/{n:06d}_10.png    frame t, 8-bit RGB PNG
      training/image_2/{n:06d}_11.png    frame t+1, 8-bit RGB PNG
      training/flow_occ/{n:06d}_10.png   standard flow, B = full.valid (KITTI devkit 16-bit PNG, :mod:`.kitti`)
      training/flow_noc/{n:06d}_10.png   standard flow, B = full.noc
      index.json                         {"{n:06d}": "{sequence}/{camera}/{frame}", ...}

  Values beyond -512 .. +511.98 px are clamped and counted.
* ``kitti-sceneflow``: KITTI 2015's scene-flow ``training/`` layout of a stereo pair (disparity at
  t and t+1, flow, object map, calibration, dense disparity, and the same per level): :mod:`.kitti_sceneflow`.
* ``sintel``: MPI-Sintel's ``training/`` layout, one scene ``{sequence}_{camera}`` per sequence and
  camera, frames numbered from 1 (k = 1 .. N for N forward samples, frame N + 1 = t+1 of the last)::

      training/clean/{scene}/frame_{k:04d}.png       frame k, 8-bit RGB PNG (k = 1 .. N + 1)
      training/flow/{scene}/frame_{k:04d}.flo        standard flow frame k -> k+1, invalid pixels 1e10 (:mod:`.flo`)
      training/occlusions/{scene}/frame_{k:04d}.png  8-bit, 255 = occluded (full.valid and not full.noc), else 0
      training/invalid/{scene}/frame_{k:04d}.png     8-bit, 255 = invalid (not full.valid), else 0
      index.json                                     {"{scene}/frame_{k:04d}": "{sequence}/{camera}/{frame}", ...}

  The frames of a sequence and camera must be contiguous (each sample's frame is the previous
  sample's ``frame_target``): a gap is an :class:`InputError` naming the sample after it.
* ``flo``: ``DIR/{sequence}_{camera}_{frame}.flo`` (Middlebury / Sintel, invalid pixels 1e10; :mod:`.flo`).
* ``asd``: the AmodalSynthDrive layout of the paper's loader (:mod:`.asd`), every level.
* ``kins``: amodal instance segmentation in COCO's instance format with KINS's and aistron's keys
  (:mod:`.kins`): ``training/image_2/{n:06d}.png``, ``annotations/{split}.json``, ``index.json``.

Frame t+1 of a sample (kitti, sintel) is the RGB of the next sample when that is its frame t+1
(same sequence and camera, frame = ``meta['frame_target']``), else the sample's own ``rgb1`` (a
sequence end, or a gap in kitti). A frame without RGB is an error (``missing_rgb='error'``) or a
counted mid-grey placeholder (``'grey'``), in kitti, sintel and asd alike; flo writes no images.

Forward samples only (none of the formats has backward flow). The export is written into a
temporary directory beside ``DIR`` and renamed onto it when complete; ``DIR`` must be new, empty
or an earlier export of the same format (replaced whole; anything else in it is refused).
``DIR/export_report.json`` holds the counts (samples, images, placeholders, valid pixels,
clamped / out-of-range values per layer); the same summary is returned and printed by the command.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, Suggestion
from .asd import AsdExporter
from ..extras import require
from .flo import write_flo
from .kins import SPLIT as KINS_SPLIT, KinsExporter
from .kitti import MAX_FLOW, MIN_FLOW, write_kitti_flow
from .reader import iter_samples
from ..io import read_json, staged_replacement, write_json, write_png

FORMATS = ("kitti", "kitti-sceneflow", "sintel", "flo", "asd", "kins")
REPORT = "export_report.json"
INDEX = "index.json"
MISSING_RGB = ("error", "grey")
LOADER_LIMIT = 1000.0        # RAFT and most dense-flow loaders: valid where |u| < 1000 and |v| < 1000
KITTI_MAX_PAIRS = 10 ** 6    # {n:06d}: more would break the sorted order loaders pair files by
SINTEL_MAX_FRAMES = 9999     # frame_{k:04d}, the same reason


@dataclass
class ExportReport:
    format: str
    out: str
    counts: dict = field(default_factory=dict)

    def line(self) -> str:
        c = self.counts
        if self.format == "kitti":
            where = "training/image_2, flow_occ, flow_noc; index.json"
            extra = (f"{c['occ_clamped']} occ / {c['noc_clamped']} noc valid pixels clamped to "
                     f"{MIN_FLOW:g} .. {MAX_FLOW:g} px; {c['placeholder_images']} placeholder images")
        elif self.format == "kitti-sceneflow":
            where = "training/image_2, image_3, disp_*, flow_*, obj_map, disp_dense, calib_cam_to_cam, per level; index.json"
            extra = (f"{c['pairs_left_out']} pairs left out (no right sample at t, or no depth of both cameras at t+1); "
                     f"{c['disp_clamped']} disparities / {c['flow_clamped']} flows clamped; "
                     f"{c['placeholder_images']} placeholder images")
        elif self.format == "sintel":
            where = f"{c['sequences']} scenes in training/clean, flow, occlusions, invalid; index.json"
            extra = (f"{c['invalid_pixels']} invalid pixels written as 1e10, 0 clamped; {c['loader_invalid']} valid "
                     f"pixels with |flow| >= {LOADER_LIMIT:g} px (RAFT's loader calls them invalid); "
                     f"{c['placeholder_images']} placeholder images")
        elif self.format == "flo":
            where = "one .flo per sample"
            extra = f"{c['invalid_pixels']} invalid pixels written as 1e10, 0 clamped"
        elif self.format == "kins":
            where = f"training/image_2, annotations/{c['split']}.json; index.json"
            extra = (f"{c['annotations']} annotations; objects without a visible pixel: {c['invisible_left_out']} left "
                     f"out, {c['invisible_exported']} exported; {c['dropped_beyond_last_level']} objects beyond the "
                     f"last level are not in the samples; {c['placeholder_images']} placeholder images")
            if c.get("polygon_mask_pixels"):
                extra += (f"; polygons change {c['polygon_pixels_changed']} of {c['polygon_mask_pixels']} mask pixels "
                          f"({100 * c['polygon_pixels_changed'] / c['polygon_mask_pixels']:.2f}%)")
            if c["unmapped_classes"]:
                extra += f"; classes without a KINS category (written misc): {', '.join(c['unmapped_classes'])}"
        else:
            where = "AmodalSynthDrive layout"
            extra = (f"{c['layers']} object levels; clamped to -1687 .. 695 px: full {c['full_clamped']}, "
                     f"M0 {c['M0_clamped']}, levels {c['amodal_clamped']}; valid but |flow| >= 1000 (the loader "
                     f"calls them invalid): {c['full_loader_invalid'] + c['M0_loader_invalid'] + c['amodal_loader_invalid']}; "
                     f"{c['placeholder_images']} placeholder images")
            if c["unmapped_classes"]:
                extra += f"; classes without a Cityscapes id (written 0): {', '.join(c['unmapped_classes'])}"
        return f"export {self.format}: {c['samples']} samples -> {self.out} ({where}); {extra}"


def _key_name(sample) -> str:
    return f"{sample.sequence}_{sample.camera}_{sample.frame}"


def _unique_names(samples):
    """The samples, refusing two keys that flatten to one file name (``a_b/c`` and ``a/b_c``)."""
    seen: dict[str, str] = {}
    for s in samples:
        name = _key_name(s)
        if name in seen:
            raise InputError(f"keys {seen[name]!r} and {s.key!r} both become the file name {name!r}; "
                             f"rename a sequence or camera")
        seen[name] = s.key
        yield s


# ------------------------------------------------------------------ frames t and t+1
def _same_scene(a, b) -> bool:
    return b is not None and (a.sequence, a.camera) == (b.sequence, b.camera)


def _follows(a, b) -> bool:
    """Whether sample ``b`` is frame t+1 of sample ``a``: same sequence and camera, ``b``'s frame is
    ``a``'s ``frame_target``."""
    return _same_scene(a, b) and str(a.meta.get("frame_target")) == str(b.frame)


def _with_next(samples):
    """``(sample, the sample after it or None)`` in key order (key order keeps a sequence and
    camera together, frames ascending); two samples are held at a time."""
    prev = None
    for s in samples:
        if prev is not None:
            yield prev, s
        prev = s
    if prev is not None:
        yield prev, None


class _Images:
    """Writes RGB frames as 8-bit PNG; a frame without RGB is an error or a mid-grey placeholder
    (``missing_rgb``), counted in ``counts['images']`` / ``counts['placeholder_images']``."""

    def __init__(self, layout: str, missing_rgb: str, counts: dict, needs: str = "both frames"):
        self.layout, self.missing_rgb, self.counts, self.needs = layout, missing_rgb, counts, needs
        counts.setdefault("images", 0)
        counts.setdefault("placeholder_images", 0)

    def write(self, path: Path, rgb: np.ndarray | None, shape, what: str) -> None:
        if rgb is None:
            if self.missing_rgb == "error":
                raise InputError(f"{what}: no RGB frame; the {self.layout} layout needs {self.needs} as PNG",
                                 suggestion=Suggestion("missing_rgb", "grey", "writes mid-grey placeholders"))
            rgb = np.full(tuple(shape) + (3,), 128, np.uint8)
            self.counts["placeholder_images"] += 1
        else:
            self.counts["images"] += 1
        write_png(path, rgb)


# ------------------------------------------------------------------ the formats
def _kitti(samples, out: Path, progress, missing_rgb: str) -> dict:
    counts = {"samples": 0, "occ_valid_pixels": 0, "noc_valid_pixels": 0, "occ_clamped": 0, "noc_clamped": 0}
    images = _Images("KITTI", missing_rgb, counts)
    train = out / "training"
    for d in ("image_2", "flow_occ", "flow_noc"):
        (train / d).mkdir(parents=True)
    index = {}
    for s, nxt in _with_next(samples):
        n = counts["samples"]
        if n >= KITTI_MAX_PAIRS:
            raise InputError(f"more than {KITTI_MAX_PAIRS} forward samples: KITTI's 6-digit names would not "
                             f"sort in order; export a part of the data set", s.key)
        name = f"{n:06d}"
        index[name] = s.key
        images.write(train / "image_2" / f"{name}_10.png", s.rgb, s.shape, s.key)
        rgb1 = nxt.rgb if _follows(s, nxt) else None
        images.write(train / "image_2" / f"{name}_11.png", s.rgb1 if rgb1 is None else rgb1, s.shape,
                     f"{s.key} (frame t+1)")
        flow = s.flow("full")
        occ, noc = s.channels["full.valid"] > 0, s.channels["full.noc"] > 0
        counts["occ_clamped"] += write_kitti_flow(train / "flow_occ" / f"{name}_10.png", flow, occ)
        counts["noc_clamped"] += write_kitti_flow(train / "flow_noc" / f"{name}_10.png", flow, noc)
        counts["occ_valid_pixels"] += int(occ.sum())
        counts["noc_valid_pixels"] += int(noc.sum())
        counts["samples"] += 1
        if progress:
            progress(counts["samples"])
    write_json(out / INDEX, index)
    return counts


def _sintel_mask(path: Path, mask: np.ndarray) -> None:
    """Sintel's occlusion / invalid masks: (H, W) 8-bit PNG, 255 where ``mask``, else 0."""
    write_png(path, np.where(mask, 255, 0).astype(np.uint8))


def _sintel(samples, out: Path, progress, missing_rgb: str) -> dict:
    counts = {"samples": 0, "sequences": 0, "valid_pixels": 0, "invalid_pixels": 0, "occluded_pixels": 0,
              "loader_invalid": 0, "clamped": 0}
    images = _Images("Sintel", missing_rgb, counts)
    train = out / "training"
    index: dict[str, str] = {}
    scenes: dict[str, str] = {}
    k, carried = 0, None           # frame number in the scene; the previous sample's rgb1
    for s, nxt in _with_next(samples):
        scene = f"{s.sequence}_{s.camera}"
        if k == 0:
            if scene in scenes:
                raise InputError(f"keys {scenes[scene]!r} and {s.key!r} both become the Sintel scene {scene!r}; "
                                 f"rename a sequence or camera")
            scenes[scene] = s.key
            counts["sequences"] += 1
        k += 1
        if k > SINTEL_MAX_FRAMES:
            raise InputError(f"more than {SINTEL_MAX_FRAMES} frames in one scene: Sintel's 4-digit names would "
                             f"not sort in order", s.key)
        frame = f"frame_{k:04d}"
        index[f"{scene}/{frame}"] = s.key
        images.write(train / "clean" / scene / f"{frame}.png", carried if s.rgb is None else s.rgb, s.shape, s.key)
        flow = s.flow("full")
        valid, noc = s.channels["full.valid"] > 0, s.channels["full.noc"] > 0
        write_flo(train / "flow" / scene / f"{frame}.flo", flow, valid)
        _sintel_mask(train / "occlusions" / scene / f"{frame}.png", valid & ~noc)
        _sintel_mask(train / "invalid" / scene / f"{frame}.png", ~valid)
        counts["valid_pixels"] += int(valid.sum())
        counts["invalid_pixels"] += int((~valid).sum())
        counts["occluded_pixels"] += int((valid & ~noc).sum())
        counts["loader_invalid"] += int((valid & (np.abs(flow) >= LOADER_LIMIT).any(axis=-1)).sum())
        counts["samples"] += 1
        if _same_scene(s, nxt):
            if not _follows(s, nxt):
                raise InputError(f"frame {nxt.frame} does not follow frame {s.frame} (whose frame t+1 is "
                                 f"{s.meta.get('frame_target')!r}): the Sintel layout needs the frames of a sequence "
                                 f"and camera without gaps (kitti and flo do not)", nxt.key)
            carried = s.rgb1
        else:
            images.write(train / "clean" / scene / f"frame_{k + 1:04d}.png", s.rgb1, s.shape, f"{s.key} (frame t+1)")
            k, carried = 0, None
        if progress:
            progress(counts["samples"])
    write_json(out / INDEX, index)
    return counts


def _flo(samples, out: Path, progress) -> dict:
    counts = {"samples": 0, "valid_pixels": 0, "invalid_pixels": 0, "clamped": 0}
    out.mkdir(parents=True, exist_ok=True)
    for s in samples:
        valid = s.channels["full.valid"] > 0
        write_flo(out / f"{_key_name(s)}.flo", s.flow("full"), valid)
        counts["valid_pixels"] += int(valid.sum())
        counts["invalid_pixels"] += int((~valid).sum())
        counts["samples"] += 1
        if progress:
            progress(counts["samples"])
    return counts


def _asd(samples, out: Path, progress, split: str, missing_rgb: str) -> dict:
    ex = AsdExporter(out, split=split, missing_rgb=missing_rgb)
    out.mkdir(parents=True, exist_ok=True)
    for s in samples:
        ex.add(s)
        if progress:
            progress(ex.counts["samples"])
    return ex.close()


def _kins(samples, out: Path, progress, missing_rgb: str, split: str, polygons: bool, include_invisible: bool) -> dict:
    counts = {}
    images = _Images("KINS", missing_rgb, counts, needs="frame t")
    ex = KinsExporter(out, images, split=split, use_polygons=polygons, include_invisible=include_invisible)
    for s in samples:
        ex.add(s)
        if progress:
            progress(ex.counts["samples"])
    return dict(ex.close(), split=split, **counts)


def _split_name(data) -> str:
    """The split a data set is (its manifest's ``config.name``), else ``samples``."""
    from .layout import layout_of
    from .manifest import read_manifest
    layout = layout_of(data)
    if layout.kind == "shards":
        config = read_manifest(layout.path).get("config")
        name = config.get("name") if isinstance(config, dict) else None
        if isinstance(name, str) and name and "/" not in name and not name.startswith("."):
            return name
    return KINS_SPLIT


#: the top-level entries of an export of each format (besides its report)
_TOP = {"kitti": {"training", INDEX}, "kitti-sceneflow": {"training", INDEX}, "sintel": {"training", INDEX}, "asd": {"full", "empty", "amsynthdrive.json"},
        "kins": {"training", "annotations", INDEX}}


def _layout(fmt: str):
    """An export of ``fmt`` written before the ``.asdflow-output`` marker existed: its report names
    the format; what it does not account for (see :func:`asdflow_gt.io.check_replaceable`)."""
    def foreign(out: Path) -> list[str]:
        names = sorted(p.name for p in out.iterdir())
        try:
            had = read_json(out / REPORT).get("format")
        except (InputError, OSError, AttributeError, ValueError):
            had = None
        if had != fmt:
            return names
        ours = (lambda n: n.endswith(".flo")) if fmt == "flo" else _TOP[fmt].__contains__
        return [n for n in names if n != REPORT and not ours(n)]
    return foreign


def export(data, out, fmt: str, *, split: str = "train", missing_rgb: str = "error", polygons: bool = False,
           include_invisible: bool = False, progress=None) -> ExportReport:
    """Export the forward samples of ``data`` (any layout :func:`~asdflow_gt.dataset.iter_samples`
    reads) to ``out`` in format ``fmt`` (one of :data:`FORMATS`; layouts in the module doc).

    ``missing_rgb``: 'error' or 'grey' (placeholders) for frames without RGB (kitti, sintel, asd,
    kins); ``split``: asd only (see :mod:`.asd`); ``polygons``, ``include_invisible``: kins only
    (see :mod:`.kins`). ``progress(n_done)`` after each sample."""
    if fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if missing_rgb not in MISSING_RGB:
        raise ValueError(f"missing_rgb must be one of {', '.join(MISSING_RGB)}, got {missing_rgb!r}")
    samples = iter_samples(data, "forward")
    kins_split = _split_name(data) if fmt == "kins" else None
    if fmt == "kins":
        require("pycocotools.mask")               # before anything is written: one line if it is missing
    with staged_replacement(out, "export directory", kind=f"export {fmt}", layout=_layout(fmt),
                            whose=f"an earlier {fmt} export") as tmp:
        if fmt == "kitti":
            counts = _kitti(samples, tmp, progress, missing_rgb)
        elif fmt == "kitti-sceneflow":
            from .kitti_sceneflow import export_kitti_sceneflow
            from .reader import DataSet
            counts = {}
            counts = export_kitti_sceneflow(DataSet(data), tmp, progress,
                                            _Images("KITTI scene flow", missing_rgb, counts, "the frames of both cameras"),
                                            counts)
        elif fmt == "sintel":
            counts = _sintel(samples, tmp, progress, missing_rgb)
        elif fmt == "flo":
            counts = _flo(_unique_names(samples), tmp, progress)
        elif fmt == "kins":
            counts = _kins(samples, tmp, progress, missing_rgb, kins_split, polygons, include_invisible)
        else:
            counts = _asd(samples, tmp, progress, split, missing_rgb)
        if counts["samples"] == 0:
            from .reader import no_samples_error
            raise no_samples_error(data, "forward", "no forward samples to export", param=None,
                                   reads="export reads forward samples only")
        report = ExportReport(fmt, str(out), counts)
        write_json(tmp / REPORT, {"format": fmt, "counts": counts})
    return report


__all__ = ["export", "ExportReport", "FORMATS", "INDEX", "MISSING_RGB"]
