"""Blender benchmark (``make bench-blender``): seconds per camera-frame of ``blender-capture`` and of
``render-sequence --renderer blender`` against the GL backend, at 320x240 and 1280x720.

Writes ``out/bench/blender.json`` and prints a Markdown table. Needs Blender's environment
(``make blender``). One process, run on an otherwise idle machine for figures worth quoting.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SIZES = ((320, 240), (1280, 720))


def street(tmp: Path, python: Path) -> Path:
    blend = tmp / "street.blend"
    subprocess.run([str(python), str(ROOT / "examples" / "blender_scene.py"), str(blend)], check=True,
                   capture_output=True)
    return blend


def per_frame(seconds: dict, n: int, keys) -> dict:
    return {k: round(seconds[k] / n, 4) for k in keys if k in seconds}


def main() -> int:
    from asdflow_gt.blender import blender_capture, blender_python
    from asdflow_gt.io import write_json
    from asdflow_gt.blender.town import render_capture_blender
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.render.town import town_scene

    out = {"machine": {"cpus": __import__("os").cpu_count()}, "street": {}, "town": {}}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        blend = street(tmp, blender_python())
        for w, h in SIZES:
            frames = (1, 5) if w < 1000 else (1, 3)          # 1280x720: 3 frames (RGB dominates)
            r = blender_capture(blend, tmp / f"cap{w}", resolution=(w, h), samples=16, frames=frames)
            spf = r["seconds_per_camera_frame"]
            out["street"][f"{w}x{h}"] = {
                "capture_s_per_camera_frame": round(spf["capture_total"], 3),
                "ground_truth_passes_s": round(spf["render.passes"] + spf["render.background"]
                                               + spf["render.objects"], 3),
                "rgb_16_samples_s": round(spf["render.rgb"], 3),
                "flow_within_1e-3_worst_pair": r["standard_flow_vs_vector_pass"]["worst_within_1e-3"]}
            print(f"street {w}x{h}: {out['street'][f'{w}x{h}']}", flush=True)
        for w, h in SIZES:
            n = 3 if w < 1000 else 2
            scene = town_scene(0, n_frames=n, width=w, height=h).with_overrides(cameras=["front"])
            t = time.perf_counter()
            rb = render_capture_blender(scene, samples=16)
            tb = time.perf_counter() - t
            t = time.perf_counter()
            rp = render_capture(scene)
            tp = time.perf_counter() - t
            gt_b = sum(rb.seconds.get(f"blender.{k}", 0.0) for k in ("passes", "background", "objects")) / n
            out["town"][f"{w}x{h}"] = {
                "blender_s_per_camera_frame": round(tb / n, 3), "pyrender_s_per_camera_frame": round(tp / n, 3),
                "blender_ground_truth_passes_s": round(gt_b, 3),
                "blender_rgb_16_samples_s": round(rb.seconds.get("blender.rgb", 0.0) / n, 3),
                "pyrender_ground_truth_passes_s": round(sum(rp.seconds.get(k, 0.0) for k in ("full", "background",
                                                                                          "objects")), 3),
                "pyrender_pass_seconds": {k: round(v, 4) for k, v in rp.seconds.items()}}
            print(f"town {w}x{h}: {out['town'][f'{w}x{h}']}", flush=True)
    dest = ROOT / "out" / "bench"
    dest.mkdir(parents=True, exist_ok=True)
    write_json(dest / "blender.json", out)          # atomic
    print("\n| scene | size | Blender s / camera-frame (ground-truth passes, RGB 16 spp) | pyrender s / camera-frame (ground-truth passes) |")
    print("|---|---|---|---|")
    for w, h in SIZES:
        s = out["street"][f"{w}x{h}"]
        print(f"| example street (blender-capture) | {w}x{h} | {s['capture_s_per_camera_frame']} "
              f"({s['ground_truth_passes_s']}, {s['rgb_16_samples_s']}) | - |")
    for w, h in SIZES:
        s = out["town"][f"{w}x{h}"]
        print(f"| town seed 0, front (render-sequence --renderer) | {w}x{h} | {s['blender_s_per_camera_frame']} "
              f"({s['blender_ground_truth_passes_s']}, {s['blender_rgb_16_samples_s']}) | {s['pyrender_s_per_camera_frame']} "
              f"({s['pyrender_ground_truth_passes_s']}) |")
    print(f"-> {dest / 'blender.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
