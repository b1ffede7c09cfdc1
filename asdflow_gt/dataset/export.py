"""``asdflow-gt export DATA --format kitti|flo|asd --out DIR``: samples in the formats others read.

* ``kitti``: ``DIR/flow_occ/{sequence}_{camera}_{frame}.png`` (standard flow, ``full.valid``) and
  ``DIR/flow_noc/...`` (``full.noc``), KITTI devkit 16-bit PNG (:mod:`.kitti`); values beyond
  -512 .. +511.98 px are clamped and counted.
* ``flo``: ``DIR/{sequence}_{camera}_{frame}.flo`` (Middlebury / Sintel, invalid pixels 1e10; :mod:`.flo`).
* ``asd``: the AmodalSynthDrive layout of the paper's loader (:mod:`.asd`), every level.

Forward samples only (the three formats have no backward flow). The export is written into a
temporary directory beside ``DIR`` and renamed onto it when complete; ``DIR`` must not exist or be
empty. ``DIR/export_report.json`` holds the counts (samples, valid pixels, clamped / out-of-range
values per layer); the same summary is returned and printed by the command.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError
from .asd import AsdExporter
from .flo import write_flo
from .kitti import MAX_FLOW, MIN_FLOW, write_kitti_flow
from .reader import iter_samples
from ..io import staged_replacement, write_json

FORMATS = ("kitti", "flo", "asd")
REPORT = "export_report.json"


@dataclass
class ExportReport:
    format: str
    out: str
    counts: dict = field(default_factory=dict)

    def line(self) -> str:
        c = self.counts
        if self.format == "kitti":
            extra = (f"{c['occ_clamped']} occ / {c['noc_clamped']} noc valid pixels clamped to "
                     f"{MIN_FLOW:g} .. {MAX_FLOW:g} px")
        elif self.format == "flo":
            extra = f"{c['invalid_pixels']} invalid pixels written as 1e10, 0 clamped"
        else:
            extra = (f"{c['layers']} object levels; clamped to -1687 .. 695 px: full {c['full_clamped']}, "
                     f"M0 {c['M0_clamped']}, levels {c['amodal_clamped']}; valid but |flow| >= 1000 (the loader "
                     f"calls them invalid): {c['full_loader_invalid'] + c['M0_loader_invalid'] + c['amodal_loader_invalid']}; "
                     f"{c['placeholder_images']} placeholder images")
            if c["unmapped_classes"]:
                extra += f"; classes without a Cityscapes id (written 0): {', '.join(c['unmapped_classes'])}"
        return f"export {self.format}: {c['samples']} samples -> {self.out}; {extra}"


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


def _kitti(samples, out: Path, progress) -> dict:
    counts = {"samples": 0, "occ_valid_pixels": 0, "noc_valid_pixels": 0, "occ_clamped": 0, "noc_clamped": 0}
    (out / "flow_occ").mkdir(parents=True)
    (out / "flow_noc").mkdir(parents=True)
    for s in samples:
        flow = s.flow("full")
        occ, noc = s.channels["full.valid"] > 0, s.channels["full.noc"] > 0
        counts["occ_clamped"] += write_kitti_flow(out / "flow_occ" / f"{_key_name(s)}.png", flow, occ)
        counts["noc_clamped"] += write_kitti_flow(out / "flow_noc" / f"{_key_name(s)}.png", flow, noc)
        counts["occ_valid_pixels"] += int(occ.sum())
        counts["noc_valid_pixels"] += int(noc.sum())
        counts["samples"] += 1
        if progress:
            progress(counts["samples"])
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


def export(data, out, fmt: str, *, split: str = "train", missing_rgb: str = "error", progress=None) -> ExportReport:
    """Export the forward samples of ``data`` (sample directory or shard data set) to ``out``.

    ``progress(n_done)`` after each sample. ``split`` / ``missing_rgb``: asd only (see :mod:`.asd`)."""
    if fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError("export directory exists and is not empty; remove it or export to another folder", out)
    samples = iter_samples(data, "forward")
    with staged_replacement(out, "export folder") as tmp:
        if fmt == "kitti":
            counts = _kitti(_unique_names(samples), tmp, progress)
        elif fmt == "flo":
            counts = _flo(_unique_names(samples), tmp, progress)
        else:
            counts = _asd(samples, tmp, progress, split, missing_rgb)
        if counts["samples"] == 0:
            raise InputError("no forward samples to export", data)
        report = ExportReport(fmt, str(out), counts)
        write_json(tmp / REPORT, {"format": fmt, "counts": counts})
    return report


__all__ = ["export", "ExportReport", "FORMATS"]
