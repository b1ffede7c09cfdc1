"""``make bench``: speed and size of each stage against what the machine allows, measured side by
side in one run. Writes ``benchmarks/results.json`` and the table in ``BENCHMARKS.md``.

    python benchmarks/bench.py [--quick | --smallest] [--only flow,nonrigid,encode,decode,render,end_to_end,exports,tracks]

``--smallest`` runs every stage at its smallest settings (160x90 frames, a one-sequence analytic split of
two frames, one repeat): a check that the benchmark runs, in seconds; its figures mean nothing.

Stages (see BENCHMARKS.md for the goals):
- flow: ms per sample at 1920x1080 with 20 objects, against the memory floor (copying the bytes the
  stage must read and write) and the obvious dense version (full-frame arrays per object).
- nonrigid: the flow stage on the same street with every object non-rigid (per-pixel next.*):
  extra ns per non-rigid amodal pixel, and the two kernels' ns per pixel.
- encode: bytes and ms per sample (EXR, lossless) against raw float32 bytes and np.savez_compressed;
  every layout (boxed, single-part) and compression (ZIP, ZSTD) on the street and on a 1080p town
  sample, each against the flow stage's time on the same sample, and what the layers' depth
  channels add (the same sample's bytes without them, as samples were written before them).
- decode: the default layout's decode time against the flow stage's (from the encode stage), with
  what the header checks before decoding cost (reading and checking the flow EXR's headers) and
  OpenEXR's own decode of the same bytes (every part, no checks).
- render: per-object crop passes against a full-frame render per object; all passes against
  full-scene renders.
- end_to_end: samples per second on the mini split, --jobs 1 vs --jobs 2; peak memory per worker.
- exports: the kins export (amodal instance segmentation) of the mini split against its KITTI flow
  export.
- tracks: 1024 point tracks over a 24-frame sequence of one camera against its flow ground truth.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from asdflow_gt.analytic import (AnalyticCapture, AnalyticObject, AnalyticScene, Box, Plane, Sphere,  # noqa: E402
                                 camera_pose, pose, rot_z)
from asdflow_gt.capture import Intrinsics  # noqa: E402


#: frame size of the 1080p stages, and the split of end_to_end (``--smallest`` makes both tiny)
SIZE = (1920, 1080)
SMALLEST_SIZE = (160, 90)
SPLIT = ROOT / "pipelines" / "splits" / "mini.yaml"
SMALLEST_SPLIT = {"name": "bench_smallest", "sequences": 1, "frames": 2, "cameras": ["front"], "resolution": "64x48",
                  "source": "analytic"}     # a check that the stage runs: the town renders in the other stages


def timed(fn, repeat=5):
    """Median and best wall time (s) of ``fn()`` over ``repeat`` runs, and its last result."""
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), min(times), out


def street_1080p(n_objects=20, width=None, height=None):
    width, height = width or SIZE[0], height or SIZE[1]
    f = 0.8 * width
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])
    rng = np.random.default_rng(0)
    objs = []
    for i in range(n_objects):
        x, y, r = rng.uniform(6, 40), rng.uniform(-6, 6), rng.uniform(0.5, 1.5)
        shape = Box((2 * r, r, r)) if i % 2 else Sphere(r)
        objs.append(AnalyticObject(i + 1, 3, shape, (pose(rot_z(0.1 * i), (x, y, r)),
                                                     pose(rot_z(0.1 * i + 0.05), (x + 0.5, y + 0.1, r)))))
    return AnalyticScene(cameras={"front": Intrinsics(width, height, K)},
                         camera_poses={"front": (camera_pose((0, 0, 1.5)), camera_pose((1.0, 0.02, 1.5), 0.01))},
                         background=(Plane((0, 0, 1), 0.0), Plane((1, 0, 0), 80.0)), objects=tuple(objs), n_frames=2)


def memcpy_seconds(nbytes: int, repeat=5) -> float:
    """Best time to copy ``nbytes`` between two arrays already in memory (the strict floor)."""
    src = np.ones(nbytes // 8, np.float64)
    dst = np.empty_like(src)
    np.copyto(dst, src)
    return min(timed(lambda: np.copyto(dst, src), repeat)[:2])


def fresh_copy_seconds(nbytes: int, repeat=3) -> float:
    """Best time to copy ``nbytes`` into newly allocated memory (what producing new arrays costs:
    the kernel must supply and clear every page)."""
    src = np.ones(nbytes // 8, np.float64)

    def copy():
        dst = np.empty_like(src)
        np.copyto(dst, src)
    return min(timed(copy, repeat)[:2])


def bench_flow(quick: bool) -> dict:
    from asdflow_gt.flow import SampleBuffers, compute_sample
    from asdflow_gt.reference import dense_layers
    cap = AnalyticCapture(street_1080p())
    cf0, cf1 = cap.camera_frame("000000", "front"), cap.camera_frame("000001", "front")
    buffers = SampleBuffers()               # as the pipeline runs: one sample's arrays reused by the next
    run = lambda: compute_sample(cap, "000000", "000001", "front", cf0=cf0, cf1=cf1, buffers=buffers)
    run()
    med, best, sample = timed(run, 3 if quick else 7)
    new_med, _, _ = timed(lambda: compute_sample(cap, "000000", "000001", "front", cf0=cf0, cf1=cf1),
                          3 if quick else 7)
    amodal = int(sum(o.mask.sum() for o in cf0.objects.values()))
    read = cf0.depth.nbytes + cf0.instance.nbytes + cf0.background.nbytes + cf1.depth.nbytes + \
        sum(o.depth.nbytes for o in cf0.objects.values())
    written = sum(a.nbytes for a in sample.channels.values())
    floor = memcpy_seconds(read + written)
    fresh = fresh_copy_seconds(read + written)
    dense_t, _, _ = timed(lambda: dense_layers(cap, "000000", "000001", "front"), 1 if quick else 2)
    return {"ms_per_sample": round(med * 1e3, 1), "ms_best": round(best * 1e3, 1),
            "resolution": list(SIZE), "objects": len(cf0.objects), "levels": sample.levels,
            "amodal_pixels": amodal, "bytes_read": read, "bytes_written": written,
            "floor_ms": round(floor * 1e3, 1), "ratio_to_floor": round(med / floor, 2),
            "new_arrays_ms": round(new_med * 1e3, 1), "new_arrays_ratio_to_floor": round(new_med / floor, 2),
            "fresh_copy_ms": round(fresh * 1e3, 1), "ratio_to_fresh_copy": round(med / fresh, 2),
            "dense_ms": round(dense_t * 1e3, 1), "speedup_vs_dense": round(dense_t / med, 1)}


def bench_nonrigid(quick: bool) -> dict:
    """Cost per non-rigid pixel: the flow stage's 1080p street with every object rigid, then with
    every object carrying per-pixel motion (next.*; the same camera frames otherwise), arrays
    reused as in the pipeline. The difference over the non-rigid objects' amodal pixels is what a
    non-rigid pixel costs beyond a rigid one; the rigid path's own cost per object pixel is the
    time of the objects' rigid window flows over their pixels."""
    import dataclasses
    from asdflow_gt.analytic import TwistUpperHalf
    from asdflow_gt.flow import SampleBuffers, compute_sample
    from asdflow_gt.flow.kernels import folded_transform, points_flow, window_flow
    sc = street_1080p()
    rigid = AnalyticCapture(sc)
    moving = AnalyticCapture(dataclasses.replace(sc, objects=tuple(dataclasses.replace(o, motion=TwistUpperHalf(0.2))
                                                                   for o in sc.objects)))
    out = {}
    for name, cap in (("rigid", rigid), ("nonrigid", moving)):
        cf0, cf1 = cap.camera_frame("000000", "front"), cap.camera_frame("000001", "front")
        buffers = SampleBuffers()
        run = lambda: compute_sample(cap, "000000", "000001", "front", cf0=cf0, cf1=cf1, buffers=buffers)
        run()
        out[name] = (timed(run, 3 if quick else 9)[0], cf0, cap)
    amodal = int(sum(o.mask.sum() for o in out["nonrigid"][1].objects.values()))
    cf0, cap = out["nonrigid"][1], out["nonrigid"][2]
    p0, p1 = cap.poses("000000"), cap.poses("000001")
    wc0, wc1 = p0.world_from_camera["front"], p1.world_from_camera["front"]
    K = cf0.intrinsics.K

    def kernels(per_pixel: bool):
        for oid, od in cf0.objects.items():
            if per_pixel:
                points_flow(od.next_points, od.mask, od.x0, od.y0, K, np.linalg.inv(wc1) @ p1.objects[oid].world_from_object)
            else:
                window_flow(od.depth, od.x0, od.y0, K, K, folded_transform(wc0, wc1, p0.objects[oid].world_from_object,
                                                                            p1.objects[oid].world_from_object))
    k_nr = timed(lambda: kernels(True), 3 if quick else 9)[0]
    k_r = timed(lambda: kernels(False), 3 if quick else 9)[0]
    extra = out["nonrigid"][0] - out["rigid"][0]
    return {"resolution": list(SIZE), "objects": len(cf0.objects), "nonrigid_amodal_pixels": amodal,
            "rigid_ms_per_sample": round(out["rigid"][0] * 1e3, 1),
            "nonrigid_ms_per_sample": round(out["nonrigid"][0] * 1e3, 1),
            "extra_ns_per_nonrigid_pixel": round(extra / amodal * 1e9, 1),
            "points_kernel_ns_per_pixel": round(k_nr / amodal * 1e9, 1),
            "rigid_kernel_ns_per_pixel": round(k_r / amodal * 1e9, 1)}


def town_sample_1080p(seed: int = 3):
    """The benchmark's town sample: seed 3, front camera, 1920x1080, frames 0 -> 1 (rendered here);
    returns (capture, render ms per camera-frame)."""
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.render.town import town_scene
    scene = town_scene(seed, n_frames=2, width=SIZE[0], height=SIZE[1]).with_overrides(cameras=["front"])
    t = time.perf_counter()
    r = render_capture(scene)
    return r.capture, (time.perf_counter() - t) / 2


def flow_ms(cap, quick: bool) -> tuple[float, object]:
    """Median ms of the flow stage on frames 0 -> 1 of the front camera, arrays reused as in the
    pipeline, and a sample of it computed into new arrays."""
    from asdflow_gt.flow import SampleBuffers, compute_sample
    cf0, cf1 = cap.camera_frame("000000", "front"), cap.camera_frame("000001", "front")
    buffers = SampleBuffers()
    run = lambda: compute_sample(cap, "000000", "000001", "front", cf0=cf0, cf1=cf1, buffers=buffers)
    run()
    med, _, _ = timed(run, 3 if quick else 7)
    return med * 1e3, compute_sample(cap, "000000", "000001", "front", cf0=cf0, cf1=cf1)


def codec_figures(sample, flow: float, quick: bool) -> dict:
    """Bytes, encode and decode ms of ``sample``'s flow.exr + meta.json (RGB not included) in
    every layout and compression, with ratios to the flow stage's ``flow`` ms on the same sample."""
    import dataclasses

    import OpenEXR
    from asdflow_gt.io.exr import read_header
    from asdflow_gt.io.headers import check_exr_header
    from asdflow_gt.sample import SAMPLE_EXR, decode_entry, encode_sample
    s = dataclasses.replace(sample, rgb=None, rgb1=None)

    def read_parts_header(flow: bytes):
        """What decode_entry adds before decoding: the flow EXR's headers read and checked."""
        parts = read_header("flow.exr", stream=io.BytesIO(flow), max_parts=SAMPLE_EXR.max_parts)
        check_exr_header(parts, "flow.exr", size=s.shape[::-1], channels=SAMPLE_EXR.types)
    raw = sum(a.nbytes for a in s.channels.values())
    old = dataclasses.replace(s, channels={k: a for k, a in s.channels.items() if not k.endswith((".depth", ".depth1"))})
    out = {}
    for layout in ("boxed", "single"):
        for comp in ("zip", "zstd"):
            before = sum(len(b) for b in encode_sample(old, comp, layout).values())
            enc, _, members = timed(lambda: encode_sample(s, comp, layout), 2 if quick else 5)
            dec, _, _ = timed(lambda: decode_entry(s.key, members, directions=("forward",)), 2 if quick else 5)
            size = sum(len(b) for b in members.values())
            flow_bytes = members["flow.exr"]
            head, _, _ = timed(lambda: read_parts_header(flow_bytes), 5 if quick else 20)
            plain, _, _ = timed(lambda: [dict(p.channels) for p in
                                         OpenEXR.File(io.BytesIO(flow_bytes), separate_channels=True).parts],
                                2 if quick else 5)
            out[f"{layout}_{comp}"] = {"bytes": size, "fraction_of_raw": round(size / raw, 4),
                                       "encode_ms": round(enc * 1e3, 1), "decode_ms": round(dec * 1e3, 1),
                                       "header_check_ms": round(head * 1e3, 3),
                                       "openexr_decode_ms": round(plain * 1e3, 1),
                                       "encode_vs_flow": round(enc * 1e3 / flow, 2),
                                       "decode_vs_flow": round(dec * 1e3 / flow, 2),
                                       "bytes_without_depth": before, "depth_growth": round(size / before - 1, 4)}
    return {"raw_bytes": raw, "levels": s.levels, "flow_ms": round(flow, 1), "layouts": out}


def bench_encode(quick: bool) -> dict:
    """The street sample of the flow stage in every layout (the single-part ZIP and ZSTD keys as
    before), and the 1080p town sample; ``default`` is the writer's default layout and
    compression on the town sample, beside the same on the street."""
    from asdflow_gt.sample import DEFAULT_COMPRESSION, DEFAULT_LAYOUT, write_sample
    cap = AnalyticCapture(street_1080p())
    street_flow, s = flow_ms(cap, quick)
    raw = sum(a.nbytes for a in s.channels.values())
    out = {"raw_bytes": raw, "channels": len(s.channels)}
    tmp = Path(tempfile.mkdtemp())
    try:
        for comp in ("zip", "zstd"):
            med, _, paths = timed(lambda: write_sample(s, tmp / comp, compression=comp, layout="single"),
                                  2 if quick else 5)
            size = paths["flow"].stat().st_size + paths["meta"].stat().st_size
            out[comp] = {"bytes": size, "ms": round(med * 1e3, 1), "fraction_of_raw": round(size / raw, 4)}
        buf = io.BytesIO()

        def savez():
            buf.seek(0)
            buf.truncate()
            np.savez_compressed(buf, **s.channels)
        med, _, _ = timed(savez, 2 if quick else 3)
        out["savez_compressed"] = {"bytes": buf.getbuffer().nbytes, "ms": round(med * 1e3, 1),
                                   "fraction_of_raw": round(buf.getbuffer().nbytes / raw, 4)}
    finally:
        shutil.rmtree(tmp)
    out["fraction_of_raw"] = out["zip"]["fraction_of_raw"]
    out["speedup_vs_savez"] = round(out["savez_compressed"]["ms"] / out["zip"]["ms"], 2)
    town_cap, render_ms = town_sample_1080p()
    town_flow, town = flow_ms(town_cap, quick)
    out["samples"] = {"street": codec_figures(s, street_flow, quick), "town": codec_figures(town, town_flow, quick)}
    out["samples"]["town"]["render_ms_per_camera_frame"] = round(render_ms * 1e3, 1)
    import cv2
    png_ms, _, png = timed(lambda: cv2.imencode(".png", np.ascontiguousarray(town.rgb[..., ::-1]))[1], 3)
    out["samples"]["town"]["rgb_png"] = {"bytes": int(png.nbytes), "ms": round(png_ms * 1e3, 1)}
    key = f"{DEFAULT_LAYOUT}_{DEFAULT_COMPRESSION}"

    def default(name):
        f = out["samples"][name]["layouts"][key]
        return {"layout": DEFAULT_LAYOUT, "compression": DEFAULT_COMPRESSION, "bytes": f["bytes"],
                "ms": f["encode_ms"], "fraction_of_raw": f["fraction_of_raw"], "ms_vs_flow": f["encode_vs_flow"],
                "bytes_without_depth": f["bytes_without_depth"], "depth_growth": f["depth_growth"]}
    png_bytes = out["samples"]["town"]["rgb_png"]["bytes"]
    town_default = default("town")
    # the whole sample's files (flow.exr, meta.json, rgb.png) with and without the depth channels
    sample_bytes = {"bytes": town_default["bytes"] + png_bytes,
                    "bytes_without_depth": town_default["bytes_without_depth"] + png_bytes}
    sample_bytes["depth_growth"] = round(sample_bytes["bytes"] / sample_bytes["bytes_without_depth"] - 1, 4)
    out["default"] = dict(town_default, sample=f"town 3, front, {SIZE[0]}x{SIZE[1]}, frames 0 -> 1",
                          street=default("street"), with_rgb=sample_bytes)
    return out


def bench_decode(quick: bool, encode: dict | None = None) -> dict:
    """Decode time of the default layout (from the encode stage's measurements of the same run)."""
    from asdflow_gt.sample import DEFAULT_COMPRESSION, DEFAULT_LAYOUT
    encode = encode or bench_encode(quick)
    key = f"{DEFAULT_LAYOUT}_{DEFAULT_COMPRESSION}"

    def figures(name):
        f = encode["samples"][name]["layouts"][key]
        return {"ms": f["decode_ms"], "ms_vs_flow": f["decode_vs_flow"], "header_check_ms": f["header_check_ms"],
                "openexr_decode_ms": f["openexr_decode_ms"]}
    return {"default": dict(figures("town"), layout=DEFAULT_LAYOUT, compression=DEFAULT_COMPRESSION,
                            sample=encode["default"]["sample"], street=figures("street"),
                            one_level="the OpenEXR binding decodes every part of a file, so one level "
                                      "costs the whole sample's decode")}


def bench_render(quick: bool) -> dict:
    """Town 0 at 1920x1080, front camera, 2 frames: every pass timed by the renderer itself; every
    object of frame 0 also rendered at full frame to compare (crop pixels are bit-identical)."""
    import dataclasses
    from asdflow_gt.render.gl.capture import RenderOptions, render_capture
    from asdflow_gt.render.town import town_scene
    scene = town_scene(0, n_frames=2, width=SIZE[0], height=SIZE[1]).with_overrides(cameras=["front"])
    scene = dataclasses.replace(scene, name="bench_render")
    r = render_capture(scene, options=RenderOptions(compare_full_frame=True))
    ms, calls = r.stats["mean_ms"], r.stats["passes"]
    cmp_ = r.stats["full_frame_comparison"]
    frames = calls["full"]
    objects_per_frame = calls["objects"] / frames
    crop_all = ms["objects"] * objects_per_frame
    full_all = cmp_["full_frame_ms_per_object"] * objects_per_frame
    passes = ms["full"] + ms["rgb"] + ms["background"] + crop_all
    return {"resolution": list(SIZE), "camera_frames": frames, "objects_per_camera_frame": objects_per_frame,
            "mean_crop_pixels": round(r.stats["mean_crop_pixels"]),
            "pass_ms": {k: ms[k] for k in ("full", "rgb", "background", "objects", "objects_full_frame")},
            "objects_ms_per_camera_frame": round(crop_all, 1),
            "objects_full_frame_ms_per_camera_frame": round(full_all, 1),
            "crop_speedup": round(full_all / crop_all, 2),
            "all_passes_ms_per_camera_frame": round(passes, 1),
            "full_render_equivalents": round(passes / ms["rgb"], 2),
            "full_render_equivalents_vs_id_pass": round(passes / ms["full"], 2),
            "crop_vs_full_frame": {k: cmp_[k] for k in ("objects", "mask_mismatch_pixels", "max_depth_difference_m")}}


def split_file(tmp: Path) -> Path:
    """The split the split stages build: the mini split, or with --smallest its smallest variant
    (written into ``tmp``)."""
    if not SMALLEST:
        return SPLIT
    import yaml
    config = dict(yaml.safe_load(SPLIT.read_text()), **SMALLEST_SPLIT)
    split = tmp / "smallest.yaml"
    split.write_text(yaml.safe_dump(config, sort_keys=False))
    return split


def bench_end_to_end(quick: bool) -> dict:
    """The mini split built from scratch by the CLI (a fresh process each, as a user runs it) with
    --jobs 1 and --jobs 2, alternating, 5 times each (1 with --quick) on the same machine in the same
    run; the medians are compared, and the run report of the median run gives the stages."""
    import subprocess
    runs = {1: [], 2: []}
    tmp = Path(tempfile.mkdtemp())
    try:
        split = split_file(tmp)
        for rep in range(1 if quick else 5):
            for jobs in (1, 2):
                data = tmp / f"j{jobs}-{rep}"
                t = time.perf_counter()
                subprocess.run([sys.executable, "-m", "asdflow_gt.cli", "build-split", str(split), "--out", str(data),
                                "--jobs", str(jobs)], check=True, capture_output=True, cwd=ROOT)
                dt = time.perf_counter() - t
                report = json.loads(next((data / "run").glob("report-*.json")).read_text())
                runs[jobs].append((dt, report))
                shutil.rmtree(data)
    finally:
        shutil.rmtree(tmp)
    out = {}
    for jobs, rs in runs.items():
        dt, report = sorted(rs, key=lambda r: r[0])[len(rs) // 2]
        summary = report["summary"]
        out[f"jobs_{jobs}"] = {"seconds": round(dt, 2), "runs_seconds": [round(r[0], 2) for r in rs],
                               "samples": summary["samples"],
                               "samples_per_second": round(summary["samples"] / dt, 2),
                               "stage_seconds": {k: round(v, 2) for k, v in summary["stages"].items()},
                               "peak_rss_mb_per_worker": summary["peak_rss_mb"],
                               "start_method": report.get("start_method")}
    out["scaling_2_jobs"] = round(out["jobs_2"]["samples_per_second"] / out["jobs_1"]["samples_per_second"], 2)
    out["split"] = SMALLEST_SPLIT["name"] if SMALLEST else "mini"
    return out


def bench_exports(quick: bool) -> dict:
    """``export --format kins`` against ``export --format kitti`` of the same data, the mini split
    (built once, ``--jobs 2``): the median of 3 runs each (1 with --quick), alternating, in this
    process (the library call the command makes)."""
    import subprocess
    from asdflow_gt.dataset.export import export
    tmp = Path(tempfile.mkdtemp())
    try:
        split = split_file(tmp)
        data = tmp / "data"
        subprocess.run([sys.executable, "-m", "asdflow_gt.cli", "build-split", str(split), "--out", str(data),
                        "--jobs", "2"], check=True, capture_output=True, cwd=ROOT)
        times, reports = {"kitti": [], "kins": []}, {}
        for rep in range(1 if quick else 3):
            for fmt in ("kitti", "kins"):
                t = time.perf_counter()
                reports[fmt] = export(data, tmp / f"{fmt}-{rep}", fmt, missing_rgb="grey")   # analytic frames have none
                times[fmt].append(time.perf_counter() - t)
                shutil.rmtree(tmp / f"{fmt}-{rep}")
    finally:
        shutil.rmtree(tmp)
    med = {f: statistics.median(t) for f, t in times.items()}
    return {"split": SMALLEST_SPLIT["name"] if SMALLEST else "mini", "samples": reports["kins"].counts["samples"],
            "annotations": reports["kins"].counts["annotations"],
            "kitti_seconds": round(med["kitti"], 3), "kins_seconds": round(med["kins"], 3),
            "runs_seconds": {f: [round(x, 3) for x in t] for f, t in times.items()},
            "kins_vs_kitti": round(med["kins"] / med["kitti"], 2)}


def bench_tracks(quick: bool) -> dict:
    """1024 point tracks over a 24-frame town sequence of one camera (480x270, the paper's size)
    against that sequence's flow ground truth (the flow stage of its 23 forward pairs), on the same
    rendered capture (the render is in neither), median of 3 runs each (1 with --quick)."""
    from asdflow_gt.flow import compute_sample
    from asdflow_gt.points import point_tracks
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.render.town import town_scene
    frames, (w, h) = (3, (160, 90)) if SMALLEST else (24, (480, 270))
    if SMALLEST:                       # a check that the stage runs: the exact analytic street, no render
        from asdflow_gt.analytic import default_capture
        cap = default_capture(w, h, frames)
    else:
        scene = town_scene(3, n_frames=frames, width=w, height=h).with_overrides(cameras=["front"])
        cap = render_capture(scene).capture
    names = list(cap.info.frames)
    cfs = {f: cap.camera_frame(f, "front") for f in names}

    def flow():
        for a, b in zip(names, names[1:]):
            compute_sample(cap, a, b, "front", cf0=cfs[a], cf1=cfs[b])

    def tracks():
        return point_tracks(cap, "front", n=1024, seed=0)
    repeat = 1 if quick or SMALLEST else 3
    flow_s, _, _ = timed(flow, repeat)
    tracks_s, _, tr = timed(tracks, repeat)
    return {"frames": frames, "size": [w, h], "tracks": int(tr.target_points.shape[0]),
            "flow_seconds": round(flow_s, 3), "tracks_seconds": round(tracks_s, 3),
            "tracks_vs_flow": round(tracks_s / flow_s, 2)}


SMALLEST = False
STAGES = {"flow": bench_flow, "nonrigid": bench_nonrigid, "encode": bench_encode, "decode": bench_decode, "render": bench_render,
          "end_to_end": bench_end_to_end, "exports": bench_exports, "tracks": bench_tracks}


def versions() -> dict:
    import importlib.metadata as md
    return {p: md.version(p) for p in ("numpy", "OpenEXR", "opencv-python-headless", "pyrender", "trimesh",
                                       "joblib", "dask")}


def machine() -> dict:
    return {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine()}


def table(r: dict) -> str:
    """The results table of BENCHMARKS.md (with the goal of each stage)."""
    f, e, rd, ee = r.get("flow", {}), r.get("encode", {}), r.get("render", {}), r.get("end_to_end", {})
    ok = lambda c: "met" if c else "**not met**"
    rows = ["| stage | measured | compared with (same run) | goal | status |", "|---|---|---|---|---|"]
    if f:
        rows.append(f"| flow (unproject -> stratify), 1920x1080, {f['objects']} objects, {f['amodal_pixels']:,} amodal px, "
                    f"levels {f['levels'][-1]} | {f['ms_per_sample']} ms/sample (best {f['ms_best']}), arrays reused as in "
                    f"the pipeline; {f['new_arrays_ms']} ms into new arrays ({f['new_arrays_ratio_to_floor']}x) | memory floor "
                    f"{f['floor_ms']} ms ({(f['bytes_read'] + f['bytes_written']) / 1e6:.0f} MB read+written, hot memory): "
                    f"**{f['ratio_to_floor']}x** (copy into new memory {f['fresh_copy_ms']} ms: "
                    f"{f['ratio_to_fresh_copy']}x); dense version {f['dense_ms']:.0f} ms: **{f['speedup_vs_dense']}x faster** "
                    f"| <= 3x floor; >= 10x dense | {ok(f['ratio_to_floor'] <= 3)}; {ok(f['speedup_vs_dense'] >= 10)} |")
    nr = r.get("nonrigid", {})
    if nr:
        rows.append(f"| non-rigid objects (per-pixel next.*), the same street, {nr['objects']} objects, "
                    f"{nr['nonrigid_amodal_pixels']:,} amodal px | {nr['nonrigid_ms_per_sample']} ms/sample: "
                    f"**{nr['extra_ns_per_nonrigid_pixel']} ns per non-rigid pixel** more than rigid (kernel "
                    f"{nr['points_kernel_ns_per_pixel']} ns/px) | all rigid {nr['rigid_ms_per_sample']} ms/sample "
                    f"(rigid kernel {nr['rigid_kernel_ns_per_pixel']} ns/px) | (measured) | - |")
    if rd:
        rows.append(f"| per-object rendering, 1920x1080, {rd['objects_per_camera_frame']:.0f} objects per camera-frame | "
                    f"{rd['objects_ms_per_camera_frame']} ms per camera-frame for all objects | full-frame render per "
                    f"object {rd['objects_full_frame_ms_per_camera_frame']} ms: **{rd['crop_speedup']}x faster**; all passes "
                    f"{rd['all_passes_ms_per_camera_frame']} ms = **{rd['full_render_equivalents']} full-scene (RGB) renders** "
                    f"({rd['full_render_equivalents_vs_id_pass']} id passes) | >= 5x; <= 3 full-scene renders | "
                    f"{ok(rd['crop_speedup'] >= 5)}; {ok(rd['full_render_equivalents'] <= 3)} |")
    if e:
        rows.append(f"| encoding, 1080p sample ({e['channels']} channels) | ZIP {e['zip']['bytes'] / 1e6:.1f} MB, "
                    f"{e['zip']['ms']} ms (zstd {e['zstd']['bytes'] / 1e6:.1f} MB, {e['zstd']['ms']} ms) | raw "
                    f"{e['raw_bytes'] / 1e6:.0f} MB: **{100 * e['fraction_of_raw']:.1f}%**; savez_compressed "
                    f"{e['savez_compressed']['bytes'] / 1e6:.1f} MB, {e['savez_compressed']['ms']} ms: "
                    f"**{e['speedup_vs_savez']}x faster** | <= 10% of raw, lossless, faster than savez | "
                    f"{ok(e['fraction_of_raw'] <= 0.1)}; {ok(e['speedup_vs_savez'] > 1)} |")
    if e.get("default") and r.get("decode"):
        d, dd, t = e["default"], r["decode"]["default"], e["samples"]["town"]
        st = e["default"]["street"]
        rows.append(f"| sample codec, default ({d['layout']} {d['compression'].upper()}), {d['sample']} | "
                    f"{d['bytes'] / 1e6:.2f} MB = **{100 * d['fraction_of_raw']:.2f}% of raw**; encode {d['ms']} ms = "
                    f"**{d['ms_vs_flow']}x flow**; decode {dd['ms']} ms = **{dd['ms_vs_flow']}x flow**"
                    + (f" (headers read and checked first: {dd['header_check_ms']} ms)" if "header_check_ms" in dd else "")
                    + f" | flow stage {t['flow_ms']} ms on the same sample; "
                    + (f"OpenEXR's own decode of the same bytes {dd['openexr_decode_ms']} ms; "
                       if "openexr_decode_ms" in dd else "")
                    + f"single-part ZIP (the old default) "
                    f"{t['layouts']['single_zip']['bytes'] / 1e6:.1f} MB, {t['layouts']['single_zip']['encode_ms']} ms, "
                    f"decode {t['layouts']['single_zip']['decode_ms']} ms | <= 1.5% of raw; encode <= 3x flow; "
                    f"decode <= 2x flow | {ok(d['fraction_of_raw'] <= 0.015)}; {ok(d['ms_vs_flow'] <= 3)}; "
                    f"{ok(dd['ms_vs_flow'] <= 2)} |")
        if "depth_growth" in d:
            w = d["with_rgb"]
            rows.append(f"| what the layers' depth channels add to that sample | EXR + meta "
                        f"{d['bytes_without_depth'] / 1e6:.2f} -> {d['bytes'] / 1e6:.2f} MB (**+{100 * d['depth_growth']:.0f}%**); "
                        f"with its RGB PNG {w['bytes_without_depth'] / 1e6:.2f} -> {w['bytes'] / 1e6:.2f} MB "
                        f"(**+{100 * w['depth_growth']:.0f}%**); street +{100 * st['depth_growth']:.0f}% | samples "
                        f"as written before depth | sample files <= +50% | {ok(w['depth_growth'] <= 0.5)} |")
        rows.append(f"| the same on the flow stage's street (20 objects, levels over 70% of the frame) | "
                    f"{st['bytes'] / 1e6:.2f} MB = **{100 * st['fraction_of_raw']:.2f}%**; encode **{st['ms_vs_flow']}x "
                    f"flow**; decode **{dd['street']['ms_vs_flow']}x flow** | flow {e['samples']['street']['flow_ms']} ms | "
                    f"as above | {ok(st['fraction_of_raw'] <= 0.015)}; {ok(st['ms_vs_flow'] <= 3)}; "
                    f"{ok(dd['street']['ms_vs_flow'] <= 2)} |")
    if e.get("samples", {}).get("town", {}).get("rgb_png"):
        t = e["samples"]["town"]
        d = t["layouts"][f"{e['default']['layout']}_{e['default']['compression']}"]
        total = t["render_ms_per_camera_frame"] + t["flow_ms"] + d["encode_ms"] + t["rgb_png"]["ms"]
        rows.append(f"| one 1080p town camera-frame, as a split makes it (one process) | render "
                    f"{t['render_ms_per_camera_frame']:.0f} ms + flow {t['flow_ms']:.0f} ms + encode {d['encode_ms']:.0f} ms "
                    f"+ RGB PNG {t['rgb_png']['ms']:.0f} ms = **{total:.0f} ms**; sample {(d['bytes'] + t['rgb_png']['bytes']) / 1e6:.1f} MB "
                    f"(EXR + meta {d['bytes'] / 1e6:.1f} MB, PNG {t['rgb_png']['bytes'] / 1e6:.1f} MB) | the old default "
                    f"(single-part ZIP) encoded in {t['layouts']['single_zip']['encode_ms']:.0f} ms | (breakdown) | - |")
    if ee:
        j1, j2 = ee["jobs_1"], ee["jobs_2"]
        mem = max(j2["peak_rss_mb_per_worker"].values())
        rows.append(f"| end to end, mini split ({j1['samples']} samples), median of {len(j1['runs_seconds'])} runs | "
                    f"--jobs 2: {j2['samples_per_second']} samples/s ({j2['seconds']} s; runs "
                    f"{', '.join(map(str, j2['runs_seconds']))}), workers started by {j2['start_method']}, "
                    f"peak {mem:.0f} MB per worker | --jobs 1: {j1['samples_per_second']} samples/s ({j1['seconds']} s; runs "
                    f"{', '.join(map(str, j1['runs_seconds']))}): **{ee['scaling_2_jobs']}x** | >= 1.7x | "
                    f"{ok(ee['scaling_2_jobs'] >= 1.7)} |")
    tk = r.get("tracks")
    if tk:
        rows.append(f"| point tracks, {tk['tracks']} tracks over a {tk['frames']}-frame town sequence of one camera, "
                    f"{tk['size'][0]}x{tk['size'][1]} | {tk['tracks_seconds']} s | that sequence's flow ground truth "
                    f"({tk['frames'] - 1} forward samples) {tk['flow_seconds']} s: **{tk['tracks_vs_flow']}x** | <= 1x | "
                    f"{ok(tk['tracks_vs_flow'] <= 1)} |")
    ex = r.get("exports")
    if ex:
        rows.append(f"| kins export (amodal instance segmentation), {ex['split']} split ({ex['samples']} samples, "
                    f"{ex['annotations']} annotations), median of {len(ex['runs_seconds']['kins'])} runs | "
                    f"{ex['kins_seconds']} s | KITTI flow export of the same data {ex['kitti_seconds']} s: "
                    f"**{ex['kins_vs_kitti']}x** | <= 2x | {ok(ex['kins_vs_kitti'] <= 2)} |")
    return "\n".join(rows)


def write_markdown(results: dict, path: Path) -> None:
    """Replace the generated block of BENCHMARKS.md (between the markers) with the current table."""
    text = path.read_text() if path.exists() else "<!-- results -->\n<!-- /results -->\n"
    head, rest = text.split("<!-- results -->", 1)
    _, tail = rest.split("<!-- /results -->", 1)
    m = results["machine"]
    block = (f"Measured {results['date']} on {m['cpus']} CPU cores ({m['processor']}, {m['platform']}), "
             f"Python {m['python']}, no GPU; " + ", ".join(f"{k} {v}" for k, v in results["versions"].items()) +
             ".\n\n" + table(results) + "\n")
    path.write_text(head + "<!-- results -->\n" + block + "<!-- /results -->" + tail)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--smallest", action="store_true",
                    help="every stage at its smallest settings (160x90, a one-sequence split, one repeat): "
                         "checks that the benchmark runs; its figures mean nothing (not with --record)")
    ap.add_argument("--only", default=None, help="comma-separated stages")
    ap.add_argument("--out", default=str(ROOT / "out" / "bench" / "results.json"),
                    help="results file (default out/bench/results.json; --record: benchmarks/results.json)")
    ap.add_argument("--markdown", default=None, help="file whose results table to rewrite ('' to skip; "
                                                     "default out/bench/BENCHMARKS.md, --record: BENCHMARKS.md)")
    ap.add_argument("--record", action="store_true",
                    help="write the tracked benchmarks/results.json and BENCHMARKS.md (only when asked)")
    a = ap.parse_args(argv)
    global SMALLEST, SIZE
    if a.smallest:
        if a.record:
            ap.error("--smallest cannot be recorded: its figures mean nothing")
        SMALLEST, SIZE, a.quick = True, SMALLEST_SIZE, True
    if a.record:
        a.out, a.markdown = str(ROOT / "benchmarks" / "results.json"), str(ROOT / "BENCHMARKS.md")
    elif a.markdown is None:
        a.markdown = str(Path(a.out).with_name("BENCHMARKS.md"))
        if not Path(a.markdown).exists() and (ROOT / "BENCHMARKS.md").exists():
            Path(a.markdown).parent.mkdir(parents=True, exist_ok=True)
            Path(a.markdown).write_text((ROOT / "BENCHMARKS.md").read_text())
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    stages = a.only.split(",") if a.only else list(STAGES)
    path = Path(a.out)
    results = json.loads(path.read_text()) if path.exists() else {}
    for name in stages:
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        t = time.perf_counter()
        results[name] = bench_decode(a.quick, results.get("encode")) if name == "decode" else STAGES[name](a.quick)
        print(f"bench: {name} done in {time.perf_counter() - t:.1f} s: {json.dumps(results[name])[:300]}",
              file=sys.stderr, flush=True)
    results["machine"] = machine()
    results["versions"] = versions()
    results["date"] = time.strftime("%Y-%m-%d")
    path.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    if a.markdown:
        write_markdown(results, Path(a.markdown))
    print(f"results in {path}" + (f", table in {a.markdown}" if a.markdown else ""), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
