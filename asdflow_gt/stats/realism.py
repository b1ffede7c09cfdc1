"""The realism report (``make realism``, ``asdflow-gt realism``): the town's flow statistics against
every KITTI ground-truth file, beside the distance of KITTI 2015 to KITTI 2012 (real against real).

What is measured: the procedural town (:func:`asdflow_gt.render.town.town_scene`) with the ``kitti``
rig preset (1242x375, 10 Hz), its ``front`` camera, the town seeds ``seeds`` (a range: A .. B - 1),
``frames`` frames each, every forward sample's standard flow (``full.u``, ``full.v`` where
``full.valid``), counted on the bins of :mod:`.histograms` (the same as ``asdflow-gt stats``). The
samples are made by the pipeline in memory (:func:`asdflow_gt.pipeline.compute_samples`), exactly
as ``render-sequence`` makes them, but not encoded.

The measure is sensor-matched (:func:`lidar_mask`): KITTI's ground truth is where its Velodyne
HDL-64E measured a point, so ours is kept where that lidar, placed as KITTI's calibration places it
relative to the left colour camera (:func:`lidar_position`: 0.08 m above, 0.27 m behind), would
measure the surface point: elevation -24.9 .. +2.0 degrees and at most 120 m (3D distance) from it.
Occlusion from the lidar's position is not tested (0.3 m of parallax: a point the camera sees is
taken as seen). Beside it: the same with our vehicles kept whole (KITTI 2015 fitted CAD models to
its cars, so it is dense on them; :data:`VEHICLE_CLASSES`), and the dense row (all valid pixels:
our ground truth as it is, not what KITTI measures).

KITTI ground truth (:func:`kitti_ground_truth`): every ``flow_occ`` PNG of a KITTI 2012 or 2015
training folder under the external folder, plus the two single KITTI 2015 ground-truth files that
come with devkits (``motion-rcnn_devkit/flow_gt.png``, ``OpticalFlowToolkit/flow_gt.png``).
Estimated flow (``flow_est.png``, ``est_flow/``) and the 50x50 fixture are not ground truth and are
left out. Distances: Jensen-Shannon divergence in nats (:func:`.compare.js_divergence`).

And what is above the lidar's view (``above_view`` in ``realism.json``; :func:`above_view_rows`): the
image rows more than :data:`ABOVE_VIEW_DEG` above the optical axis (KITTI's K: rows 0 .. 135 of
375). For each source, the share of its valid flow pixels that lie there (ours and both KITTI
years); for the world itself, the share of those rows' pixels that show a surface rather than sky:
ours from the depth, KITTI's from its left colour images under the external folder
(:func:`kitti_images`) with a crude sky detector (:func:`sky_mask`), which takes large smooth white
facades for sky and misses only small holes of sky in crowns, so its figure for KITTI errs low.

Image statistics (``images`` in ``realism.json``, unless ``images=False``): the first frame's RGB
of each sequence (rendered for that frame only) against KITTI's pictures (:func:`kitti_images`) on
the statistics of :mod:`.images`, beside KITTI's pictures against each other (sorted, the
even-numbered against the odd-numbered).

Writes ``realism.json`` (``asdflow-realism/2``: the tables, the counts, the sources and the
settings; byte-identical on a rerun), ``timings.json`` (seconds in all and per sequence),
``realism.md`` (the tables) and ``fig4.png`` / ``histograms.png`` (log histograms of
direction, du/dx, du/dy and magnitude: ours sensor-matched and dense, KITTI 2015, KITTI 2012).
"""
from __future__ import annotations

import io
import logging
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import check_writable, staged_output, write_file, write_json
from .compare import js_divergence
from .histograms import FLOW_BINS, FlowStats

__all__ = ["ABOVE_VIEW_DEG", "HISTOGRAMS", "KITTI_K", "LIDAR_ABOVE_CAMERA_M", "LIDAR_BEHIND_CAMERA_M",
           "LIDAR_ELEVATION_DEG", "LIDAR_RANGE_M", "REALISM_FORMAT", "TARGETS", "VEHICLE_CLASSES", "above_view_rows",
           "kitti_ground_truth", "kitti_images", "lidar_mask", "lidar_position", "lidar_sees", "parse_seeds",
           "realism_report", "realism_table", "sky_mask", "town_flow_stats"]

log = logging.getLogger(__name__)

REALISM_FORMAT = "asdflow-realism/2"
HISTOGRAMS = ("direction", "dudx", "dudy", "magnitude")
#: the realism bar: as close to KITTI as KITTI 2015 is to KITTI 2012 (JS, nats)
#: what the sensor-matched row must reach: at most the distance between two real driving data
#: sets, KITTI 2015 and KITTI 2012 (the report's ``real_2015_vs_2012`` row, recomputed each run;
#: these are its values on the files of ../shared/external, for code that has no report at hand)
TARGETS = {"direction": 0.020, "dudx": 0.091, "dudy": 0.029, "magnitude": 0.027}


def kitti_ground_truth(external) -> dict[str, list[Path]]:
    """``{'2012': [...], '2015': [...]}``: the KITTI ground-truth flow PNGs under ``external``
    (see the module doc), sorted. Raises :class:`InputError` naming the folder if either is empty."""
    root = Path(external)
    if not root.is_dir():
        raise InputError("external data folder is missing" if not root.exists() else "is not a folder", root)
    kitti = root / "kitti" if (root / "kitti").is_dir() else root
    found = {"2012": sorted(kitti.glob("*kitti2012*/training/flow_occ/*.png")),
             "2015": sorted(kitti.glob("*kitti2015*/training/flow_occ/*.png"))
             + sorted(p for p in (kitti / "motion-rcnn_devkit" / "flow_gt.png",
                                  kitti / "OpticalFlowToolkit" / "flow_gt.png") if p.is_file())}
    for year, files in found.items():
        if not files:
            raise InputError(f"no KITTI {year} ground truth (*kitti{year}*/training/flow_occ/*.png)", kitti)
    return found


def kitti_images(external) -> list[Path]:
    """The KITTI left colour images (first frames, 375 rows) under ``external``: ``image_2/*_10.png``
    of any folder, and the devkits' ``OpticalFlowToolkit/frame1.png`` and ``motion-rcnn_devkit/image.png``;
    sorted, possibly none."""
    root = Path(external)
    kitti = root / "kitti" if (root / "kitti").is_dir() else root
    found = sorted(kitti.glob("**/image_2/*_10.png")) + sorted(
        p for p in (kitti / "OpticalFlowToolkit" / "frame1.png", kitti / "motion-rcnn_devkit" / "image.png")
        if p.is_file())
    return found


#: KITTI 2015's left colour camera (the ``kitti`` rig preset): fx = fy = 721.5, principal point (609.6, 172.9)
KITTI_K = np.array([[721.5, 0.0, 609.6], [0.0, 721.5, 172.9], [0.0, 0.0, 1.0]])
#: "above the lidar's view": more than this many degrees above the optical axis (the Velodyne's
#: +2 degrees, plus what KITTI gains by accumulating scans while it drives: its ground truth has
#: under 2 % of its valid pixels above this line)
ABOVE_VIEW_DEG = 3.0


def above_view_rows(K: np.ndarray, deg: float = ABOVE_VIEW_DEG) -> int:
    """How many top image rows (row v's centre at v, the optical axis horizontal) look more than
    ``deg`` degrees above the optical axis: the rows v < cy - fy tan(deg). 136 for :data:`KITTI_K`."""
    return max(0, int(np.ceil(K[1, 2] - K[1, 1] * np.tan(np.radians(deg)))))


def sky_mask(rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: a crude sky detector for daylight RGB (H, W, 3) uint8 images: bright (blue, or
    grey above 200) and smooth (standard deviation of grey under 5 over 15x15 pixels), opened by
    5x5, connected to the top three rows, then grown by 8 pixels into bright pixels (the fringe the
    window misses at edges). In the KITTI pictures we have (checked by eye) it takes large smooth
    white facades for sky and misses only small holes of sky in tree crowns, so ``1 - mean`` errs
    low as a measure of what is not sky."""
    import cv2
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected (H, W, 3) RGB, got {img.shape}")
    r, g, b = (img[..., k].astype(np.int32) for k in range(3))
    grey = (0.299 * r + 0.587 * g + 0.114 * b).astype(np.float32)
    mean = cv2.blur(grey, (15, 15))
    std = np.sqrt(np.maximum(cv2.blur(grey * grey, (15, 15)) - mean * mean, 0.0))
    bright = ((b > r + 25) & (b > g + 5) & (b > 120)) | (grey > 200)
    cand = cv2.morphologyEx(((std < 5) & bright).astype(np.uint8), cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    _, labels = cv2.connectedComponents(cand)
    top = np.unique(labels[:3][cand[:3] > 0])
    sky = np.isin(labels, top[top > 0])
    # the window's own reach: grow into bright pixels next to it (the sky's fringe at edges)
    near = cv2.dilate(sky.astype(np.uint8), np.ones((17, 17), np.uint8)) > 0
    return sky | (near & bright)


def _kitti_stats(paths) -> tuple[FlowStats, int]:
    """The flow statistics of KITTI ground-truth files, and how many of their valid pixels are
    above the lidar's view (:func:`above_view_rows`)."""
    from ..dataset.kitti import read_kitti_flow
    fs, above = FlowStats(), 0
    rows = above_view_rows(KITTI_K)
    for p in paths:
        flow, valid = read_kitti_flow(p)
        fs.add(flow[..., 0], flow[..., 1], valid)
        above += int(np.count_nonzero(valid[:rows]))
    return fs, above


def _kitti_pictures(paths, images: bool) -> tuple[int, int, tuple | None]:
    """One read of each KITTI picture of ``paths``: (pixels above the lidar's view, those of them not
    sky by :func:`sky_mask`, and with ``images`` the pictures' :class:`.images.ImageStats` split in
    the sorted even-numbered and odd-numbered ones, else None)."""
    from ..io.files import read_png
    from .images import ImageStats
    rows = above_view_rows(KITTI_K)
    n = surface = 0
    halves = (ImageStats(), ImageStats()) if images else None
    for k, p in enumerate(paths):
        picture = read_png(p)
        top = ~sky_mask(picture)[:rows]
        n, surface = n + top.size, surface + int(np.count_nonzero(top))
        if halves:
            halves[k % 2].add(picture)
    return n, surface, halves


#: KITTI's Velodyne HDL-64E: it sees from -24.9 to +2.0 degrees of elevation ...
LIDAR_ELEVATION_DEG = (-24.9, 2.0)
#: ... up to this distance (metres, 3D: the sensor's range is along its beam)
LIDAR_RANGE_M = 120.0
#: where KITTI's calibration puts it: about 0.08 m above and 0.27 m behind the left colour camera
LIDAR_ABOVE_CAMERA_M, LIDAR_BEHIND_CAMERA_M = 0.08, 0.27
#: the classes KITTI 2015 fitted CAD models to (dense ground truth on them): kept whole in one row
VEHICLE_CLASSES = ("car", "truck", "bus", "motorcycle", "bicycle")


def lidar_position(world_from_camera: np.ndarray) -> np.ndarray:
    """(3,) world position of the lidar of a camera pose ``world_from_camera`` (4, 4) (OpenCV
    camera axes, world z up): the camera's position, :data:`LIDAR_ABOVE_CAMERA_M` up in world z and
    :data:`LIDAR_BEHIND_CAMERA_M` back along the camera's viewing direction projected to the ground
    plane (straight up when the camera looks straight up or down: no shift back)."""
    wc = np.asarray(world_from_camera, np.float64)
    ahead = np.array([wc[0, 2], wc[1, 2], 0.0])
    n = np.linalg.norm(ahead)
    back = -ahead / n if n > 1e-9 else np.zeros(3)
    return wc[:3, 3] + np.array([0.0, 0.0, LIDAR_ABOVE_CAMERA_M]) + LIDAR_BEHIND_CAMERA_M * back


def lidar_sees(points_world: np.ndarray, lidar_xyz) -> np.ndarray:
    """(N,) bool: which world points (N, 3) lie in the lidar's view from ``lidar_xyz``: elevation
    (against the world's horizontal plane through the lidar) within :data:`LIDAR_ELEVATION_DEG`,
    inclusive, and 3D distance at most :data:`LIDAR_RANGE_M`. Occlusion is not tested here."""
    d = np.asarray(points_world, np.float64).reshape(-1, 3) - np.asarray(lidar_xyz, np.float64)
    elev = np.degrees(np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])))
    return ((elev >= LIDAR_ELEVATION_DEG[0]) & (elev <= LIDAR_ELEVATION_DEG[1])
            & (np.linalg.norm(d, axis=1) <= LIDAR_RANGE_M))


def lidar_mask(depth: np.ndarray, K: np.ndarray, world_from_camera: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels whose surface point (z-``depth`` (H, W) metres, 0 = none) KITTI's
    lidar, placed by :func:`lidar_position`, could measure (:func:`lidar_sees`): the sensor-matched
    mask of the report's headline. A point the camera sees is taken as seen by the lidar too (its
    0.3 m of parallax is not tested for occlusion)."""
    from ..geometry import transform_points, unproject
    h, w = depth.shape
    vs, us = np.mgrid[0:h, 0:w]
    hit = depth > 0
    pts = transform_points(world_from_camera, unproject(us[hit].astype(np.float64), vs[hit].astype(np.float64),
                                                        depth[hit].astype(np.float64), K))
    out = np.zeros((h, w), bool)
    out[hit] = lidar_sees(pts, lidar_position(world_from_camera))
    return out


def parse_seeds(text: str) -> range:
    """``"A:B"`` -> ``range(A, B)``: the town seeds A .. B - 1 (0 <= A < B). Raises
    :class:`InputError` (``--seeds``) for anything else."""
    a, sep, b = str(text).partition(":")
    try:
        lo, hi = int(a), int(b)
    except ValueError:
        lo = hi = None
    if not sep or lo is None or not 0 <= lo < hi:
        raise InputError(f"must be A:B with 0 <= A < B (the seeds A .. B-1), got {text!r}", param="--seeds")
    return range(lo, hi)


def _sequence_stats(seed: int, frames: int, town: dict, images: bool) -> tuple:
    """Render one town sequence (kitti rig, front camera) and count its forward samples' standard
    flow: dense, sensor-matched (:func:`lidar_mask`), sensor-matched with the vehicles whole;
    the first frame's pixels above the lidar's view; with ``images``, the first frame's RGB
    statistics (:class:`.images.ImageStats`; RGB is rendered for that frame only)."""
    from ..pipeline import compute_samples, sample_pairs
    from ..render.gl.capture import RenderOptions, render_capture
    from ..render.scene import CLASS_IDS
    from ..render.town import town_scene
    from .images import ImageStats
    t = time.perf_counter()
    scene = town_scene(seed, n_frames=frames, rig="kitti", **town).with_overrides(cameras=["front"])
    options = RenderOptions(rgb=True, rgb_frames=1) if images else RenderOptions(rgb=False)
    rendered = render_capture(scene, options=options)
    dense, sensor, whole = FlowStats(), FlowStats(), FlowStats()
    vehicle_ids = [CLASS_IDS[c] for c in VEHICLE_CLASSES]
    n = 0
    above = {"pixels": 0, "surface": 0, "valid": 0}
    image_stats = ImageStats()
    for s in compute_samples(rendered.capture, sample_pairs(rendered.capture, ["front"], None, "forward")):
        ch = s.channels
        valid = ch["full.valid"].astype(bool)
        cf = rendered.capture.camera_frame(s.frame, "front")
        seen = lidar_mask(cf.depth, cf.intrinsics.K, scene.world_from_camera("front", int(s.frame)))
        vehicles = np.isin(cf.semantic, vehicle_ids)
        dense.add(ch["full.u"], ch["full.v"], valid)
        sensor.add(ch["full.u"], ch["full.v"], valid & seen)
        whole.add(ch["full.u"], ch["full.v"], valid & (seen | vehicles))
        rows = above_view_rows(cf.intrinsics.K)
        above["pixels"] += int(cf.depth[:rows].size)
        above["surface"] += int(np.count_nonzero(cf.depth[:rows] > 0))
        above["valid"] += int(np.count_nonzero(valid[:rows]))
        if images and n == 0:
            image_stats.add(cf.rgb)
        n += 1
    return (dense, sensor, whole, above, image_stats), {"seed": seed, "samples": n,
                                                        "seconds": round(time.perf_counter() - t, 2)}


def town_flow_stats(seeds, frames: int, *, n_jobs: int = 1, town: dict | None = None, images: bool = False) -> dict:
    """Standard-flow statistics of the town sequences of ``seeds`` (see the module doc), counted in
    ``n_jobs`` joblib workers (exact sums: the same counts for any ``n_jobs``): ``{"dense": all
    valid pixels, "sensor": those the lidar could measure, "vehicles_whole": those and every
    vehicle pixel, "above": {pixels, surface, valid}: counts of the sample frames' pixels above the
    lidar's view (:func:`above_view_rows`), of those with a surface and of those with valid flow,
    "images": the first frames' :class:`.images.ImageStats` (empty without ``images``),
    "per_sequence": [{seed, samples, seconds}]}``."""
    from .images import ImageStats
    town = dict(town or {})
    if n_jobs == 1:
        parts = [_sequence_stats(s, frames, town, images) for s in seeds]
    else:
        from joblib import Parallel, delayed
        parts = Parallel(n_jobs=n_jobs)(delayed(_sequence_stats)(s, frames, town, images) for s in seeds)
    dense, sensor, whole, image_stats = FlowStats(), FlowStats(), FlowStats(), ImageStats()
    above = {"pixels": 0, "surface": 0, "valid": 0}
    for (d, s, v, ab, im), _ in parts:
        dense, sensor, whole = dense.merge(d), sensor.merge(s), whole.merge(v)
        image_stats = image_stats.merge(im)
        above = {k: above[k] + ab[k] for k in above}
    return {"dense": dense, "sensor": sensor, "vehicles_whole": whole, "above": above, "images": image_stats,
            "per_sequence": [info for _, info in parts]}


def _js_row(a: FlowStats, b: FlowStats) -> dict:
    # 6 decimals: the table shows 3, and rounding twice (to 4, then 3) would change some of them
    return {h: round(js_divergence(a.hist[h].clipped(), b.hist[h].clipped()), 6) for h in HISTOGRAMS}


def realism_report(out, *, external, seeds=None, sequences: int = 20, frames: int = 3, seed0: int = 0,
                   n_jobs: int = 1, town: dict | None = None, images: bool = True) -> dict:
    """Measure the town against KITTI and write the report into ``out`` (see the module doc);
    returns the ``realism.json`` document with ``seconds`` and ``per_sequence`` (timings.json) added.
    ``seeds`` (a ``range``, e.g. from :func:`parse_seeds`) gives the town seeds; without it they are
    ``seed0 .. seed0 + sequences - 1``. ``images``: also compare the first frames' RGB with KITTI's
    pictures (:mod:`.images`; renders RGB of one frame per sequence)."""
    seeds = range(seed0, seed0 + sequences) if seeds is None else seeds
    if not isinstance(seeds, range) or seeds.step != 1 or len(seeds) < 1 or seeds.start < 0:
        raise InputError(f"seeds must be a non-empty range(A, B) with 0 <= A, got {seeds!r}", param="seeds")
    if frames < 2:
        raise InputError(f"need sequences of at least 2 frames, got {frames}", param="frames")
    gt = kitti_ground_truth(external)
    check_writable(out, "report folder")                      # before rendering, not after it
    t = time.perf_counter()
    (k12, k12_above), (k15, k15_above) = _kitti_stats(gt["2012"]), _kitti_stats(gt["2015"])
    kitti = k12.merge(k15)
    pictures = kitti_images(external)
    image_pixels, image_surface, halves = _kitti_pictures(pictures, images)
    town_stats = town_flow_stats(seeds, frames, n_jobs=n_jobs, town=town, images=images)
    ours, dense, whole = town_stats["sensor"], town_stats["dense"], town_stats["vehicles_whole"]
    above, per_sequence = town_stats["above"], town_stats["per_sequence"]
    image_doc = _image_table(town_stats["images"], halves) if images else None
    seconds = time.perf_counter() - t
    rows = {"real_2015_vs_2012": _js_row(k15, k12), "town_vs_kitti": _js_row(ours, kitti),
            "town_vs_kitti_2015": _js_row(ours, k15), "town_vs_kitti_2012": _js_row(ours, k12),
            "town_vehicles_whole_vs_kitti": _js_row(whole, kitti),
            "town_vehicles_whole_vs_kitti_2015": _js_row(whole, k15),
            "dense_town_vs_kitti": _js_row(dense, kitti), "dense_town_vs_kitti_2015": _js_row(dense, k15),
            "dense_town_vs_kitti_2012": _js_row(dense, k12)}
    doc = {"format": REALISM_FORMAT,
           "settings": {"rig": "kitti", "camera": "front", "seeds": [seeds.start, seeds.stop],
                        "sequences": len(seeds), "seed0": seeds.start, "frames": frames,
                        "town": dict(town or {}), "source": "full (standard flow)", "images": bool(images)},
           "lidar": {"elevation_deg": list(LIDAR_ELEVATION_DEG), "range_m": LIDAR_RANGE_M, "range": "3D distance",
                     "above_camera_m": LIDAR_ABOVE_CAMERA_M, "behind_camera_m": LIDAR_BEHIND_CAMERA_M,
                     "occlusion": "not tested: a point the camera sees is taken as seen by the lidar",
                     "vehicle_classes": list(VEHICLE_CLASSES)},
           "kitti_files": {y: [str(Path(p).relative_to(Path(external))) for p in ps] for y, ps in gt.items()},
           "samples": sum(s["samples"] for s in per_sequence),
           "valid_pixels": {"town_sensor_matched": ours.pixels, "town_vehicles_whole": whole.pixels,
                            "town_dense": dense.pixels, "kitti_2012": k12.pixels, "kitti_2015": k15.pixels},
           "js_nats": rows, "targets": {h: rows["real_2015_vs_2012"][h] for h in HISTOGRAMS},
           "meets_targets": {h: rows["town_vs_kitti"][h] <= rows["real_2015_vs_2012"][h] for h in HISTOGRAMS},
           "above_view": {"elevation_deg": ABOVE_VIEW_DEG, "rows": above_view_rows(KITTI_K),
                          "valid_share": {"town": _share(above["valid"], dense.pixels),
                                          "kitti_2012": _share(k12_above, k12.pixels),
                                          "kitti_2015": _share(k15_above, k15.pixels)},
                          "surface_share": {"town": _share(above["surface"], above["pixels"]),
                                            "kitti_images_at_least": _share(image_surface, image_pixels)},
                          "kitti_images": [str(Path(p).relative_to(Path(external))) for p in pictures]},
           "images": image_doc,
           "samples_per_sequence": {str(p["seed"]): p["samples"] for p in per_sequence},
           "counts": {name: {h: fs.hist[h].cells.tolist() for h in HISTOGRAMS}
                      for name, fs in (("town_sensor_matched", ours), ("town_vehicles_whole", whole),
                                       ("town_dense", dense), ("kitti_2012", k12), ("kitti_2015", k15))}}
    with staged_output(out, "report folder") as stage:        # nothing in ``out`` unless all is written
        write_json(stage / "realism.json", doc, inline_number_lists=True)
        write_json(stage / "timings.json", {"seconds": round(seconds, 1), "per_sequence": per_sequence})
        write_file(stage / "realism.md", realism_table(doc))
        _plots(stage, {"town, sensor-matched": ours, "town, dense (all valid pixels)": dense,
                       "KITTI 2015": k15, "KITTI 2012": k12})
    log.info("realism: %s -> %s", rows["town_vs_kitti"], out)
    return {**doc, "seconds": round(seconds, 1), "per_sequence": per_sequence}


def _image_table(ours, halves) -> dict:
    """The image statistics' document: ours (first frames) against all KITTI pictures, and KITTI's
    pictures against each other (``halves``: the sorted even-numbered and odd-numbered ones)."""
    from .images import IMAGE_STATISTICS, image_distances
    kitti = halves[0].merge(halves[1])
    r6 = lambda d: {k: round(v, 6) for k, v in d.items()}
    doc = {"statistics": list(IMAGE_STATISTICS), "town_images": ours.images, "kitti_images": kitti.images,
           "mean_spectrum_slope": {"town": None if ours.mean_slope is None else round(ours.mean_slope, 6),
                                   "kitti": None if kitti.mean_slope is None else round(kitti.mean_slope, 6)},
           "rows": {}}
    if halves[0].images and halves[1].images:
        doc["rows"]["kitti_even_vs_odd"] = r6(image_distances(halves[0], halves[1]))
    if ours.images and kitti.images:
        doc["rows"]["town_vs_kitti"] = r6(image_distances(ours, kitti))
    doc["counts"] = {"town": {h: ours.counts[h].tolist() for h in ours.counts},
                     "kitti": {h: kitti.counts[h].tolist() for h in kitti.counts}}
    return doc


def _share(part: int, whole: int) -> float | None:
    return round(part / whole, 4) if whole else None


def realism_table(doc: dict) -> str:
    """The report's tables (Markdown): the sensor-matched measure with the dense row beside it,
    what is above the lidar's view, and the image statistics."""
    s, rows, lidar = doc["settings"], doc["js_nats"], doc["lidar"]
    n12, n15 = len(doc["kitti_files"]["2012"]), len(doc["kitti_files"]["2015"])
    head = "| source | direction | du/dx | du/dy | magnitude |\n|---|---|---|---|---|\n"
    seeds = f"seeds {s['seeds'][0]} .. {s['seeds'][1] - 1}"
    n = s["sequences"]

    def line(label, r):
        return f"| {label} | " + " | ".join(f"{r[h]:.3f}" for h in HISTOGRAMS) + " |\n"
    return (f"Sensor-matched: the town's flow kept where KITTI's lidar (elevation {lidar['elevation_deg'][0]:g} .. "
            f"+{lidar['elevation_deg'][1]:g} deg, at most {lidar['range_m']:g} m, {lidar['above_camera_m']:g} m above "
            f"and {lidar['behind_camera_m']:g} m behind the camera) could measure the surface\n\n"
            + head + line(f"KITTI 2015 ({n15} files) vs KITTI 2012 ({n12} files): real against real",
                          rows["real_2015_vs_2012"])
            + line(f"town, kitti rig, front camera, {n} sequence{'s' * (n != 1)} ({seeds}; "
                   f"{doc['samples']} sample{'s' * (doc['samples'] != 1)}), sensor-matched, "
                   f"vs all {n12 + n15} KITTI files", rows["town_vs_kitti"])
            + line("the same vs KITTI 2015 only", rows["town_vs_kitti_2015"])
            + line("the same vs KITTI 2012 only", rows["town_vs_kitti_2012"])
            + line("sensor-matched, vehicles whole (as KITTI 2015's CAD models), vs all KITTI",
                   rows["town_vehicles_whole_vs_kitti"])
            + "| target (real against real) | " + " | ".join(f"<= {doc['targets'][h]:.3f}" for h in HISTOGRAMS) + " |\n"
            + line("dense ground truth, not what KITTI measures: all valid pixels vs all KITTI",
                   rows["dense_town_vs_kitti"])
            + _above_view_table(doc["above_view"]) + _images_table(doc.get("images")))


def _images_table(im: dict | None) -> str:
    """The third table: our first frames' RGB against KITTI's pictures."""
    if im is None:
        return "\nImage statistics: not measured (--no-images)\n"
    head = (f"\nImage statistics (town: the first frame of each sequence, {im['town_images']} image"
            f"{'s' * (im['town_images'] != 1)}; KITTI: "
            f"{im['kitti_images']} pictures; JS nats, and the power spectrum's slope as ours minus theirs)\n\n"
            "| source | gradient magnitude | power spectrum slope | saturation | brightness |\n|---|---|---|---|---|\n")
    labels = {"kitti_even_vs_odd": "KITTI's pictures, even vs odd (sorted): real against real",
              "town_vs_kitti": "town vs all KITTI pictures"}
    body = "".join(f"| {labels[k]} | {r['gradient']:.3f} | {r['spectrum_slope']:+.3f} | {r['saturation']:.3f} | "
                   f"{r['brightness']:.3f} |\n" for k, r in im["rows"].items())
    slope = im["mean_spectrum_slope"]
    fmt = lambda x: "n/a" if x is None else f"{x:.3f}"
    return head + body + f"\nMean power spectrum slope: town {fmt(slope['town'])}, KITTI {fmt(slope['kitti'])}\n"


def _above_view_table(ab: dict) -> str:
    """The second table: what is above the lidar's view, in the flow and in the pictures."""
    pct = lambda x: "n/a" if x is None else f"{100 * x:.1f} %"
    n = len(ab["kitti_images"])
    return (f"\nAbove the lidar's view (image rows 0 .. {ab['rows'] - 1}: more than {ab['elevation_deg']:g} deg "
            "above the optical axis)\n\n| | town | KITTI 2012 | KITTI 2015 |\n|---|---|---|---|\n"
            f"| share of the valid flow pixels there | {pct(ab['valid_share']['town'])} | "
            f"{pct(ab['valid_share']['kitti_2012'])} | {pct(ab['valid_share']['kitti_2015'])} |\n"
            f"| share of the pixels there that show a surface, not sky | {pct(ab['surface_share']['town'])} | | "
            + (f"at least {pct(ab['surface_share']['kitti_images_at_least'])} ({n} images) |\n" if n else "no images |\n"))


#: line style, width and colour of the plots' sources, in order: the measure (sensor-matched),
#: the dense ground truth (thin, grey), KITTI 2015, KITTI 2012
_STYLES = (("-", 1.4, "C0"), ("-", 0.8, "0.6"), ("--", 1.2, "C1"), (":", 1.4, "C2"))


def _plots(out: Path, sources: dict) -> None:
    """``fig4.png`` (direction and du/dx, as the paper's Fig. 4) and ``histograms.png`` (all four),
    one line per source ``{label: FlowStats}`` (at most four, styled by :data:`_STYLES`)."""
    from ..extras import require
    matplotlib = require("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = {"direction": "flow direction (deg, v down)", "dudx": "du/dx (px/px)", "dudy": "du/dy (px/px)",
              "magnitude": "|flow| (px)"}
    for name, hists in (("fig4.png", ("direction", "dudx")), ("histograms.png", HISTOGRAMS)):
        fig, axes = plt.subplots(1, len(hists), figsize=(5.2 * len(hists), 3.6))
        for ax, h in zip(np.atleast_1d(axes), hists):
            bins = FLOW_BINS[h]
            x = np.degrees(bins.centres) if h == "direction" else bins.centres
            for (label, fs), (style, lw, colour) in zip(sources.items(), _STYLES):
                c = fs.hist[h].clipped().astype(np.float64)
                ax.semilogy(x, np.where(c > 0, c / max(c.sum(), 1), np.nan), style, label=label, lw=lw,
                            color=colour)
            if h in ("dudx", "dudy"):
                ax.set_xlim(-1.5, 1.5)
            if h == "magnitude":
                ax.set_xlim(0, 150)
            ax.set_xlabel(labels[h])
            ax.set_ylabel("fraction of valid pixels")
            ax.grid(alpha=0.3)
        np.atleast_1d(axes)[0].legend(fontsize=8)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
        write_file(out / name, buf.getvalue())
        plt.close(fig)
