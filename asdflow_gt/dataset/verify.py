"""``asdflow-gt verify DATA``: integrity of a shard data set or a sample directory.

For a shard data set: the manifest parses; every shard listed exists with the manifest's byte size
and sha256 (so one flipped byte anywhere in a shard is caught); its tar members are
``{key}.{ext}`` with known extensions, keys adjacent and equal to the manifest's list; no
unlisted ``shard-*.tar`` lies beside them. For every sample (any layout): it decodes, and the
invariants of ``asdflow-sample/1`` hold (:func:`check_sample`). Every problem names its shard
and key; the checks go on after a problem so that one run lists all of them.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import MAKE_SAMPLES, RESUME_SPLIT, InputError, Step
from ..io import find_leftovers
from ..sample import EXTENSIONS, FIRST_PART, Sample, identity_problems, level_box
from ..schema import NUM_LEVELS, full_channels, level_channels
from ..stratify import Edge, greedy_acyclic
from .layout import Layout, layout_of
from .manifest import MANIFEST, SHARD_RE, enclosing_entry, file_sha256, read_manifest, shard_matches
from .tarfiles import check_key, iter_tar_entries

BINARY_FIELDS = ("valid", "noc", "mask", "visible")


@dataclass(frozen=True)
class Problem:
    where: str      # shard or directory, with ':key' when a sample is concerned
    message: str
    step: Step | None = None      # what gets past it (a command line names its command)

    def line(self, command_of=None) -> str:
        text = self.message if self.step is None else f"{self.message}; {self.step.render(command_of)}"
        return f"BAD {self.where}: {text}"


@dataclass
class VerifyReport:
    data: str
    layout: str                 # 'shards' or 'samples'
    shards: int = 0
    keys: int = 0
    samples: int = 0
    problems: list = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.problems

    def summary(self) -> str:
        what = f"{self.shards} shards, " if self.layout == "shards" else ""
        state = "OK" if self.ok else f"{len(self.problems)} problem(s)"
        return f"verify {self.data}: {what}{self.keys} keys, {self.samples} samples checked: {state} ({self.seconds:.2f} s)"


def _count(mask: np.ndarray) -> int:
    return int(np.count_nonzero(mask))


def check_sample(sample: Sample, key: str | None = None) -> list[str]:
    """Violations of the sample spec's invariants, as messages (empty = fine).

    Checked: meta ``format``, key and direction agree with the sample; ``image_size`` is the
    channels' (W, H) and the RGB frames are (H, W, 3); meta ``levels`` starts at 0, increases,
    stays below 8 and equals the levels of the channels and of the stratified objects; 0/1 masks;
    finite flow; u = v = 0 outside ``valid`` (every layer); where the sample has them, the depth
    channels (:func:`_check_depth`); ``noc`` within ``valid``; ``valid`` and
    ``visible`` within ``mask``; instance > 0 exactly on the mask; objects of one level do not
    overlap (each object's pixel count in its level equals its meta ``amodal_pixels``, and the
    level's mask is the disjoint union of its objects); per object (:func:`_check_objects`) the
    meta counts, bounding box and class match the channels, its visible part is where
    ``full.instance`` shows it; ``full.instance`` names only objects of meta; and the levels follow
    the stratification rule from meta's edges (:func:`_check_levels`)."""
    ch, meta = sample.channels, sample.meta
    out = _check_identity(sample, key)
    problems, by_level = _check_level_list(sample)
    out.extend(problems)
    if by_level is None:
        return out
    out.extend(_check_values(ch))
    out.extend(_check_standard_layer(ch))
    for n in meta["levels"]:
        out.extend(_check_level_layer(ch, n, by_level.get(n, [])))
    if sample.has_depth:
        for layer in ["full"] + [f"M{n}" for n in meta["levels"]]:
            out.extend(_check_depth(ch, layer))
    known = {int(o["instance_id"]) for o in meta.get("objects", []) if "instance_id" in o}
    unknown = sorted(set(np.unique(ch["full.instance"]).tolist()) - known - {0})
    if unknown:
        out.append(f"full.instance holds instance(s) {unknown[:10]} that meta does not list")
    out.extend(_check_levels(meta))
    return out


def check_storage(sample: Sample) -> list[str]:
    """How the sample's EXR holds its channels (when it was read from one), as the sample format
    allows: *single-part*, every channel over the whole image; or *boxed*, a first part ``full``
    with exactly ``full.*`` and ``M0.*`` over the whole image, then one part ``M{n}`` per present
    level n >= 1, in order, holding exactly that level's channels, its data window the union of its
    objects' meta.json bboxes. (A channel stored twice does not decode at all.)"""
    parts = sample.stored
    if not parts:
        return []
    try:
        return _check_parts(sample, parts)
    except (KeyError, TypeError, ValueError) as exc:      # meta too broken to say (check_sample says why)
        return [f"cannot check the EXR's parts against meta.json ({exc})"]


def _check_parts(sample: Sample, parts) -> list[str]:
    H, W = sample.shape
    whole = (0, 0, W - 1, H - 1)
    if len(parts) == 1 and parts[0].name is None:
        return [] if parts[0].window == whole else \
            [f"single-part EXR with data window {parts[0].window}, not the whole image {whole}"]
    out = []
    first, levels = parts[0], sample.levels[1:]
    depth = sample.has_depth
    want = tuple(sorted(full_channels(depth) + level_channels(0, depth)))
    if first.name != FIRST_PART or first.channels != want or first.window != whole:
        out.append(f"first part {first.name!r} must be {FIRST_PART!r}, holding exactly full.* and M0.* over the "
                   f"whole image (holds {list(first.channels)[:4]}..., window {first.window})")
    names = [p.name for p in parts[1:]]
    if names != [f"M{n}" for n in levels]:
        out.append(f"level parts {names} must be {[f'M{n}' for n in levels]} (one per present level, in order)")
        return out
    for p, n in zip(parts[1:], levels):
        if p.channels != tuple(sorted(level_channels(n, depth))):
            out.append(f"part {p.name} holds {list(p.channels)}, not exactly the channels of level {n}")
        x0, y0, x1, y1 = level_box(sample, n)
        if p.window != (x0, y0, x1 - 1, y1 - 1):
            out.append(f"part {p.name}: data window {p.window} is not the union of its objects' bboxes "
                       f"{(x0, y0, x1 - 1, y1 - 1)} (inclusive)")
    return out


def _check_identity(sample: Sample, key: str | None) -> list[str]:
    """Meta format, key, direction and image size agree with the sample (the readers' rule,
    :func:`asdflow_gt.sample.identity_problems`), and its RGB frames have the flow's size."""
    out = identity_problems(sample, key)
    H, W = sample.shape
    for name in ("rgb", "rgb1"):
        img = getattr(sample, name)
        if img is not None and img.shape != (H, W, 3):
            out.append(f"{name}.png is {img.shape[1]}x{img.shape[0]}, the flow {W}x{H}")
    return out


def _check_level_list(sample: Sample) -> tuple[list[str], dict | None]:
    """Meta ``levels`` is well formed and equals the channels' and the stratified objects' levels.
    Returns the problems and the objects by level (None when the levels cannot be trusted)."""
    ch, meta = sample.channels, sample.meta
    levels = meta.get("levels")
    if not (isinstance(levels, list) and levels and levels[0] == 0 and all(isinstance(n, int) for n in levels)
            and levels == sorted(set(levels)) and levels[-1] < NUM_LEVELS):
        return [f"meta levels {levels!r} must be increasing integers 0..{NUM_LEVELS - 1} starting at 0"], None
    chan_levels = sorted({int(c.split(".")[0][1:]) for c in ch if c.startswith("M")})
    if chan_levels != levels:
        return [f"meta levels {levels} but the EXR has channels of levels {chan_levels}"], None
    by_level: dict[int, list] = {}
    for o in meta.get("objects", []):
        if o.get("level") is not None and "dropped_level" not in o:
            by_level.setdefault(int(o["level"]), []).append(o)
    obj_levels = [0] + sorted(by_level)
    if obj_levels != levels:
        return [f"meta levels {levels} but its objects are at levels {obj_levels}"], by_level
    return [], by_level


def _check_values(ch: dict) -> list[str]:
    """Masks are 0/1 and flow is finite, in every channel."""
    out = []
    for name, a in ch.items():
        if name.split(".")[1] in BINARY_FIELDS and a.size and a.max() > 1:
            out.append(f"{name} must be 0/1, has values up to {int(a.max())}")
        if name.endswith((".u", ".v")) and not np.isfinite(a).all():
            out.append(f"{name} has {_count(~np.isfinite(a))} non-finite values")
    return out


def _check_depth(ch: dict, layer: str) -> list[str]:
    """A layer's depth channels: finite, >= 0; ``depth1`` 0 outside ``valid`` and > 0 on it;
    ``depth`` > 0 wherever ``valid`` is set and (for M0, M1..M7) 0 outside ``mask``."""
    out = []
    d, d1, valid = ch[f"{layer}.depth"], ch[f"{layer}.depth1"], ch[f"{layer}.valid"] > 0
    for name, a in ((f"{layer}.depth", d), (f"{layer}.depth1", d1)):
        n = _count(~(a >= 0) | ~np.isfinite(a))
        if n:
            out.append(f"{name} is negative or not finite at {n} pixels")
    n = _count((d1 != 0) != valid)
    if n:
        out.append(f"{layer}.depth1 is nonzero off {layer}.valid (or zero on it) at {n} pixels")
    n = _count(valid & ~(d > 0))
    if n:
        out.append(f"{layer}.depth is 0 at {n} pixels of {layer}.valid")
    if f"{layer}.mask" in ch:
        n = _count((d != 0) & ~(ch[f"{layer}.mask"] > 0))
        if n:
            out.append(f"{layer}.depth is nonzero at {n} pixels outside {layer}.mask")
    return out


def _zero_flow_outside_valid(ch: dict, layer: str) -> list[str]:
    moving = ((ch[f"{layer}.u"] != 0) | (ch[f"{layer}.v"] != 0)) & ~(ch[f"{layer}.valid"] > 0)
    return [f"{layer}: u, v nonzero at {_count(moving)} pixels outside valid"] if moving.any() else []


def _check_standard_layer(ch: dict) -> list[str]:
    out = _zero_flow_outside_valid(ch, "full")
    n = _count((ch["full.noc"] > 0) & ~(ch["full.valid"] > 0))
    if n:
        out.append(f"full.noc set at {n} pixels outside full.valid")
    return out


def _check_level_layer(ch: dict, level: int, objects: list) -> list[str]:
    """One level's channels: flow 0 outside valid, valid (and visible) within the mask, ids
    exactly on the mask; for n >= 1 its objects (meta) tile the mask without overlap."""
    layer = f"M{level}"
    out = _zero_flow_outside_valid(ch, layer)
    mask = ch[f"{layer}.mask"] > 0
    n = _count((ch[f"{layer}.valid"] > 0) & ~mask)
    if n:
        out.append(f"{layer}.valid set at {n} pixels outside {layer}.mask")
    if level == 0:
        return out
    n = _count((ch[f"{layer}.visible"] > 0) & ~mask)
    if n:
        out.append(f"{layer}.visible set at {n} pixels outside {layer}.mask")
    inst = ch[f"{layer}.instance"]
    n = _count((inst > 0) != mask)
    if n:
        out.append(f"{layer}.instance is nonzero off the mask (or zero on it) at {n} pixels")
    n = _count((ch[f"{layer}.class"] > 0) & ~mask)
    if n:
        out.append(f"{layer}.class set at {n} pixels outside {layer}.mask")
    ids, counts = np.unique(inst[mask], return_counts=True)
    have = dict(zip(ids.tolist(), counts.tolist()))
    expected = {int(o["instance_id"]): int(o["amodal_pixels"]) for o in objects}
    stray = sorted(set(have) - set(expected))
    if stray:
        out.append(f"{layer} holds instance(s) {stray} that meta does not place at level {level}")
    short = {i: (have.get(i, 0), px) for i, px in expected.items() if have.get(i, 0) != px}
    if short:
        detail = ", ".join(f"{i}: {h} of {px}" for i, (h, px) in sorted(short.items()))
        out.append(f"objects of level {level} overlap or lost pixels (pixels in {layer} vs meta amodal_pixels: {detail})")
    total = sum(expected.values())
    if total != _count(mask) and not short:
        out.append(f"{layer}.mask has {_count(mask)} pixels, its objects {total}: objects overlap")
    out.extend(_check_objects(ch, layer, objects))
    return out


def _check_objects(ch: dict, layer: str, objects: list) -> list[str]:
    """Per-object checks of one level ``layer`` ('M1'..'M7') against its meta ``objects``.

    For every object, over its pixels in the level (``{layer}.instance`` == id): the number of
    ``visible`` pixels is meta ``visible_pixels``, ``occluded_pixels`` = amodal - visible, the
    number of ``valid`` pixels is ``valid_pixels``, the box [x0, y0, x1, y1) of its pixels is
    ``bbox``, ``class`` is ``class_id`` everywhere, and ``visible`` is 1 exactly where
    ``full.instance`` is the object (the visible, modal part). One pass over the level's mask
    pixels (ids mapped to 0..k-1), whatever the number of objects."""
    out = []
    inst = ch[f"{layer}.instance"]
    ys, xs = np.nonzero(inst)
    if ys.size == 0 or not objects:
        return out
    ids, inv = np.unique(inst[ys, xs], return_inverse=True)
    k = ids.size
    vis = ch[f"{layer}.visible"][ys, xs] > 0
    n_vis = np.bincount(inv, weights=vis, minlength=k)
    n_valid = np.bincount(inv, weights=ch[f"{layer}.valid"][ys, xs] > 0, minlength=k)
    modal = ch["full.instance"][ys, xs] == ids[inv]
    n_modal_diff = np.bincount(inv, weights=vis != modal, minlength=k)
    cls = ch[f"{layer}.class"][ys, xs].astype(np.int64)
    box = np.stack([np.full(k, np.iinfo(np.int64).max), np.full(k, np.iinfo(np.int64).max),
                    np.full(k, -1), np.full(k, -1), np.full(k, np.iinfo(np.int64).max), np.full(k, -1)])
    np.minimum.at(box[0], inv, xs)
    np.minimum.at(box[1], inv, ys)
    np.maximum.at(box[2], inv, xs + 1)
    np.maximum.at(box[3], inv, ys + 1)
    np.minimum.at(box[4], inv, cls)
    np.maximum.at(box[5], inv, cls)
    index = {int(i): j for j, i in enumerate(ids.tolist())}
    for o in objects:
        oid = int(o["instance_id"])
        j = index.get(oid)
        if j is None:
            continue                                  # reported above as lost pixels
        name = f"{layer} object {oid}"
        if "visible_pixels" in o and int(n_vis[j]) != int(o["visible_pixels"]):
            out.append(f"{name}: {int(n_vis[j])} visible pixels, meta visible_pixels {o['visible_pixels']}")
        if "occluded_pixels" in o and "visible_pixels" in o and \
                int(o["occluded_pixels"]) != int(o["amodal_pixels"]) - int(o["visible_pixels"]):
            out.append(f"{name}: meta occluded_pixels {o['occluded_pixels']} != amodal {o['amodal_pixels']} "
                       f"- visible {o['visible_pixels']}")
        if "valid_pixels" in o and int(n_valid[j]) != int(o["valid_pixels"]):
            out.append(f"{name}: {int(n_valid[j])} valid pixels, meta valid_pixels {o['valid_pixels']}")
        bbox = [int(b) for b in box[:4, j]]
        if "bbox" in o and list(o["bbox"]) != bbox:
            out.append(f"{name}: pixels span [x0, y0, x1, y1) {bbox}, meta bbox {o['bbox']}")
        if "class_id" in o and not (box[4, j] == box[5, j] == int(o["class_id"])):
            out.append(f"{name}: {layer}.class holds {int(box[4, j])}..{int(box[5, j])}, meta class_id {o['class_id']}")
        if n_modal_diff[j]:
            out.append(f"{name}: {layer}.visible disagrees with full.instance == {oid} at {int(n_modal_diff[j])} "
                       f"pixels (visible must be the object's modal part)")
    return out


def _check_levels(meta: dict) -> list[str]:
    """The stratification rule of the spec from meta's graph: with the edges ``occlusion_edges``
    minus ``broken_cycle_edges`` (plus ``implied_edges``, in samples written before the greedy
    cycle rule; without that key the broken edges must be the greedy rule's), an object's level is 1 without occluders,
    else 1 + the highest level of its occluders; objects beyond the last level kept (M7, or the
    ``levels`` of the generator's options: ``--levels``) are listed in ``dropped_objects`` (with
    that level) and have no level; broken edges are edges found."""
    out = []
    objects = [o for o in meta.get("objects", []) if "instance_id" in o]
    if "occlusion_edges" not in meta:
        return out
    def pairs(name):
        return {(int(e["occluder"]), int(e["occluded"])) for e in meta.get(name, [])}
    found, broken, implied = pairs("occlusion_edges"), pairs("broken_cycle_edges"), pairs("implied_edges")
    if broken - found:
        out.append(f"broken_cycle_edges {sorted(broken - found)[:5]} are not among occlusion_edges")
    elif "implied_edges" not in meta:
        # samples since the greedy cycle rule: the broken edges are exactly the rule's
        edges = [Edge(int(e["occluder"]), int(e["occluded"]), int(e["pixels"])) for e in meta["occlusion_edges"]]
        nodes = sorted({n for e in edges for n in (e.occluder, e.occluded)})
        want = {(e.occluder, e.occluded) for e in greedy_acyclic(nodes, edges)[1]}
        if want != broken:
            out.append(f"broken_cycle_edges {sorted(broken)[:5]} differ from the greedy cycle rule's "
                       f"{sorted(want)[:5]}")
    dropped = {int(d["instance_id"]): int(d["level"]) for d in meta.get("dropped_objects", [])}
    # the levels kept when it was made (``--levels``, in the generator's options), M7 if not said
    limit = int(((meta.get("generator") or {}).get("options") or {}).get("levels") or NUM_LEVELS)
    level = {}
    for o in objects:
        oid = int(o["instance_id"])
        if "excluded" in o or oid in dropped:
            if o.get("level") is not None:
                out.append(f"object {oid} is {'excluded' if 'excluded' in o else 'dropped'} but has level {o['level']}")
            if oid in dropped:
                level[oid] = dropped[oid]
        elif o.get("level") is None:
            out.append(f"object {oid} has no level and is neither excluded nor dropped")
        else:
            level[oid] = int(o["level"])
    occluders: dict[int, list] = {}
    for a, b in (found - broken) | implied:
        occluders.setdefault(b, []).append(a)
    for oid, lv in sorted(level.items()):
        occ = occluders.get(oid, [])
        missing = sorted(a for a in occ if a not in level)
        if missing:
            out.append(f"object {oid} is occluded by {missing}, which have no level")
            continue
        want = 1 + max((level[a] for a in occ), default=0)
        if lv != want:
            what = "dropped at level" if oid in dropped else "at level"
            out.append(f"object {oid} {what} {lv}, but its occluders {sorted(occ)} put it at level {want}")
        if oid in dropped and lv < limit:
            out.append(f"object {oid} dropped at level {lv}, which the sample has (levels: M0 .. M{limit - 1})")
        if oid not in dropped and lv >= limit:
            out.append(f"object {oid} at level {lv}, beyond the sample's M{limit - 1}")
    return out


_PNG_COLOUR = {0: "grey", 2: "RGB", 3: "palette", 4: "grey + alpha", 6: "RGBA"}


def png_kind(data: bytes) -> str | None:
    """What a PNG's header says it holds ("8-bit RGB", "16-bit grey", ...), or None for bytes that
    are not a PNG (the decoder says more about those)."""
    if len(data) < 26 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        return None
    return f"{data[24]}-bit {_PNG_COLOUR.get(data[25], f'colour type {data[25]}')}"


def _check_rgb_members(members: dict) -> list[str]:
    """The format's frames are 8-bit RGB PNGs; readers would convert others silently."""
    out = []
    for ext in ("rgb.png", "rgb1.png"):
        kind = png_kind(members[ext]) if ext in members else None
        if kind is not None and kind != "8-bit RGB":
            out.append(f"{ext} is {kind}, the format's frames are 8-bit RGB")
    return out


def _check_rgb_runs(report: VerifyReport, with_rgb: dict) -> None:
    """Where some frames of a sequence's camera have an image, every frame needs one (it is frame t
    of its sample and frame t+1 of the one before): its rgb.png, or the rgb1.png of the key before."""
    for (seq, cam), frames in sorted(with_rgb.items()):
        order = sorted(frames)
        if not any(rgb for rgb, _ in frames.values()):
            continue
        # a frame's image is its rgb.png, or the rgb1.png of the frame before (a sequence end)
        lacking = [f for i, f in enumerate(order)
                   if not frames[f][0] and not (i > 0 and frames[order[i - 1]][1])]
        if lacking:
            report.problems.append(Problem(f"{seq}/{cam}", f"frames {lacking[:5]}{' ...' if len(lacking) > 5 else ''} "
                                                            f"have no image (rgb.png, or the frame before's rgb1.png) while the camera's other frames do"))


def _note_rgb(with_rgb: dict, key: str, members: dict) -> None:
    parts = key.split("/")
    if len(parts) == 3:
        with_rgb.setdefault((parts[0], parts[1]), {})[parts[2]] = ("rgb.png" in members, "rgb1.png" in members)


def _check_entry(report: VerifyReport, layout: Layout, where: str, key: str, members: dict) -> None:
    label = f"{where}:{key}"
    for msg in _check_rgb_members(members):
        report.problems.append(Problem(label, msg))
    try:
        check_key(key)
    except ValueError as exc:
        report.problems.append(Problem(label, str(exc)))
    unknown = sorted(set(members) - set(EXTENSIONS))
    if unknown:
        report.problems.append(Problem(label, f"unknown member extension(s) {unknown}"))
    try:
        samples = layout.decode(where, key, {k: v for k, v in members.items() if k in EXTENSIONS})
    except InputError as exc:
        report.problems.append(Problem(label, f"cannot decode: {exc}"))
        return
    if not samples:
        report.problems.append(Problem(label, "no sample (no flow.exr / meta.json member)"))
    for s in samples:
        report.samples += 1
        for msg in check_sample(s, key) + check_storage(s):
            report.problems.append(Problem(label, f"{s.direction}: {msg}"))


def _check_leftovers(report: "VerifyReport", data: Path) -> None:
    """What killed runs left in or beside ``data`` (staging folders, temporary files): a problem each."""
    for p, what in find_leftovers(data):
        report.problems.append(Problem(str(p), f"{what}; the next run into this output removes it"))


def verify(data, *, progress=None) -> VerifyReport:
    """Check a shard data set or a sample directory; ``progress(done, total)`` after each key.
    What killed runs left in or beside it (staging folders, temporary files) is a problem too."""
    layout = layout_of(data)
    report = _verify(layout, progress)
    if layout.kind != "tar":
        _check_leftovers(report, layout.path)
    return report


def _verify(layout: Layout, progress) -> VerifyReport:
    t0 = time.perf_counter()
    data = layout.path
    if layout.kind == "samples":
        report = VerifyReport(str(data), "samples")
        keys = layout.keys()
        with_rgb: dict = {}
        for i, (where, key, members) in enumerate(layout.entries(keys=keys)):
            report.keys += 1
            _check_entry(report, layout, where, key, members)
            _note_rgb(with_rgb, key, members)
            if progress:
                progress(i + 1, len(keys))
        _check_rgb_runs(report, with_rgb)
        done = sorted(p.parent.name for p in (data / "sequences").glob(f"*/{MANIFEST}")) \
            if (data / "sequences").is_dir() else []
        if (data / "sequences").is_dir() and not keys:
            report.problems.append(Problem(str(data), f"an unfinished split (no {MANIFEST} at the top): "
                                                      f"{len(done)} sequence(s) complete{' (' if done else ''}{', '.join(done[:4])}"
                                                      f"{', ...' if len(done) > 4 else ''}{')' if done else ''}",
                                           step=RESUME_SPLIT))
        elif not keys and (data / "capture.json").is_file():    # not a data set at all: bad input
            raise InputError("a capture (capture.json), not samples", data, step=MAKE_SAMPLES)
        elif not keys:
            raise InputError("no samples ({sequence}/{camera}/{frame}.flow.exr) found: not a data set", data)
        report.seconds = time.perf_counter() - t0
        return report

    report = VerifyReport(str(data), "shards")
    if layout.kind == "tar":
        root, manifest = data.parent, None
        shards = [enclosing_entry(data) or {"name": data.name}]
    else:
        root = data
        try:
            manifest = read_manifest(data)
        except InputError as exc:
            report.problems.append(Problem(str(data / MANIFEST), str(exc)))
            report.seconds = time.perf_counter() - t0
            return report
        shards = manifest["shards"]
        _check_manifest(report, data, manifest)
    total = sum(len(s.get("keys", [])) for s in shards)
    done = 0
    first_shard: dict[str, Path] = {}
    with_rgb: dict = {}
    for s in shards:
        path = data if layout.kind == "tar" else root / s["name"]
        report.shards += 1
        if not path.is_file():
            report.problems.append(Problem(str(path), "shard is missing"))
            continue
        if "sha256" in s:
            sha, size = file_sha256(path)
            if size != s.get("bytes"):
                report.problems.append(Problem(str(path), f"size {size} bytes, manifest says {s.get('bytes')}"))
            if sha != s.get("sha256"):
                report.problems.append(Problem(str(path), f"sha256 {sha} differs from the manifest's {s.get('sha256')}"))
        keys, n_forward, n_backward = [], 0, 0
        try:
            for key, members in iter_tar_entries(path):
                keys.append(key)
                n_forward += "flow.exr" in members or "meta.json" in members
                n_backward += "backward.flow.exr" in members or "backward.meta.json" in members
                if key in first_shard:
                    report.problems.append(Problem(f"{path}:{key}", f"key also stored in {first_shard[key]}"))
                first_shard.setdefault(key, path)
                report.keys += 1
                _check_entry(report, layout, str(path), key, members)
                _note_rgb(with_rgb, key, members)
                done += 1
                if progress:
                    progress(done, max(total, done))
        except InputError as exc:
            report.problems.append(Problem(str(path), f"tar unreadable after {len(keys)} keys: {exc}"))
            continue
        if "keys" not in s:
            continue
        if keys != list(s.get("keys", [])):
            missing = sorted(set(s.get("keys", [])) - set(keys))
            extra = sorted(set(keys) - set(s.get("keys", [])))
            report.problems.append(Problem(str(path), f"keys differ from the manifest (missing {missing[:5]}, "
                                                      f"unlisted {extra[:5]}, or out of order)"))
        have = {"count": len(keys), "forward": n_forward, "backward": n_backward}
        wrong = {k: (s.get(k), v) for k, v in have.items() if s.get(k) != v}
        if wrong:
            detail = ", ".join(f"{k} {m!r} (holds {v})" for k, (m, v) in wrong.items())
            report.problems.append(Problem(str(path), f"manifest counts disagree with the shard: {detail}"))
    _check_rgb_runs(report, with_rgb)
    if report.keys == 0 and not report.problems:
        report.problems.append(Problem(str(data), "the data set holds no samples"))
    report.seconds = time.perf_counter() - t0
    return report


def _check_manifest(report: VerifyReport, data: Path, manifest: dict) -> None:
    """Manifest-level checks: no shard listed twice, every ``shard-*.tar`` below DATA listed,
    ``counts`` equal to the sums of the shard entries, and every other manifest below DATA (a
    split's ``sequences/{name}/manifest.json``) agreeing with this one on its shards' sha256,
    bytes and keys, and every point tracks file it lists matching its sha256 and bytes."""
    where = str(data / MANIFEST)
    shards = manifest["shards"]
    names = [s["name"] for s in shards]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        report.problems.append(Problem(where, f"shard(s) listed more than once: {dup[:5]}"))
    listed = {s["name"]: s for s in shards}
    for p in sorted(data.rglob("shard-*.tar")):
        if SHARD_RE.match(p.name) and p.relative_to(data).as_posix() not in listed:
            report.problems.append(Problem(str(p), "shard not listed in manifest.json"))
    counts = manifest.get("counts", {})
    want = {"shards": len(shards), "keys": sum(len(s.get("keys", [])) for s in shards)}
    for k in ("forward", "backward", "bytes"):
        want[k] = sum(int(s.get(k, 0)) for s in shards)
    if isinstance(manifest.get("sequences"), list) and "sequences" in counts:
        want["sequences"] = len(manifest["sequences"])
    wrong = {k: (counts.get(k), v) for k, v in want.items() if counts.get(k) != v}
    if wrong:
        detail = ", ".join(f"{k} {m!r} (entries give {v})" for k, (m, v) in wrong.items())
        report.problems.append(Problem(where, f"counts disagree with the shards listed: {detail}"))
    top_tracks = {e["name"]: e for e in manifest.get("tracks") or []}
    for e in top_tracks.values():
        if not shard_matches(data / e["name"], e):
            report.problems.append(Problem(str(data / e["name"]), "point tracks file listed in manifest.json is "
                                                                  "missing or differs from its sha256 / bytes"))
    for sub in sorted(data.rglob(MANIFEST)):
        if sub.parent == data:
            continue
        prefix = sub.parent.relative_to(data).as_posix() + "/"
        try:
            entries = read_manifest(sub.parent)["shards"]
        except InputError as exc:
            report.problems.append(Problem(str(sub), str(exc)))
            continue
        for e in read_manifest(sub.parent).get("tracks") or []:
            path = sub.parent / e["name"]
            if not shard_matches(path, e):
                report.problems.append(Problem(str(path), "point tracks file listed in manifest.json is missing "
                                                          "or differs from its sha256 / bytes"))
            top = top_tracks.get(prefix + e["name"])
            if top_tracks and (top is None or top["sha256"] != e["sha256"]):
                report.problems.append(Problem(str(sub), f"lists the point tracks {e['name']}, which {where} "
                                                         f"{'does not list' if top is None else 'lists with another sha256'}"))
        for e in entries:
            top = listed.get(prefix + e["name"])
            if top is None:
                report.problems.append(Problem(str(sub), f"lists {e['name']}, which {where} does not list"))
                continue
            diff = [k for k in ("sha256", "bytes", "keys") if e.get(k) != top.get(k)]
            if diff:
                report.problems.append(Problem(str(sub), f"{e['name']}: {', '.join(diff)} differ from {where}"))


def report_dict(report: VerifyReport) -> dict:
    """JSON-able form of a report (for ``--json``)."""
    return {"data": report.data, "layout": report.layout, "shards": report.shards, "keys": report.keys,
            "samples": report.samples, "ok": report.ok,
            "problems": [{"where": p.where, "message": p.message if p.step is None else f"{p.message}; {p.step.text}"}
                         for p in report.problems]}


__all__ = ["verify", "check_sample", "check_storage", "VerifyReport", "Problem", "report_dict"]
