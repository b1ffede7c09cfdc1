"""Modal-MaskProp vs Amodal-MaskProp on two analytic scenes, with and without degraded masks.

    python examples/panoptic_tracking.py OUT_DIR [--size 320x240] [--seeds 0,1,2] [--max-age 0]

Writes ground-truth samples of the occlusion scene (a car passing fully behind a truck, samples
made with --min-visible-pixels 0 so the hidden car keeps its amodal layer) and of the default
analytic scene (6 frames), then one report per scene and setting (``asdflow-gt track`` does the
same for any sample directory) and pictures of the perfect-mask runs, and prints a table.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from asdflow_gt.analytic import default_capture
from asdflow_gt.dataset import iter_samples
from asdflow_gt.errors import InputError
from asdflow_gt.flow import FlowOptions
from asdflow_gt.pipeline import run_capture
from asdflow_gt.tracking import DegradeOptions, TrackOptions, track_samples, write_report
from asdflow_gt.tracking.scene import occlusion_capture


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--seeds", default="0,1,2", help="degradation seeds (the table shows their mean)")
    ap.add_argument("--max-age", type=int, default=0)
    a = ap.parse_args(argv)
    try:                                   # bad input (an output that cannot be written): one line, exit 2
        _run(a)
    except InputError as exc:
        print(f"panoptic_tracking.py: error: {exc}", file=sys.stderr)
        return 2
    return 0


def _run(a) -> None:
    w, h = (int(x) for x in a.size.lower().split("x"))
    out = Path(a.out)
    scenes = {"occlusion": (occlusion_capture(w, h, 7), 0), "default": (default_capture(w, h, 6), 1)}
    print(f"{'scene':10s} {'masks':9s} {'method':7s} {'PQ':>7s} {'TQ':>7s} {'PAT':>7s}")
    for name, (capture, min_visible) in scenes.items():
        samples = out / name / "samples"
        run_capture(capture, samples, options=FlowOptions(min_visible_pixels=min_visible))
        settings = [("perfect", None, [0])] + [("degraded", DegradeOptions(), [int(s) for s in a.seeds.split(",")])]
        for label, deg, seeds in settings:
            reports = []
            for seed in seeds:
                opts = TrackOptions(max_age=a.max_age, degrade=deg, seed=seed)
                pics = out / name / "pictures" if deg is None else None
                rep = track_samples(iter_samples(samples), options=opts, pictures=pics)
                write_report(rep, out / name / f"report_{label}_seed{seed}.json")
                reports.append(rep)
            for m in ("modal", "amodal"):
                pq, tq, pat = (np.mean([r[m][k] for r in reports]) for k in ("PQ", "TQ", "PAT"))
                print(f"{name:10s} {label:9s} {m:7s} {pq:7.2f} {tq:7.2f} {pat:7.2f}")
    print(f"reports and pictures under {out}")


if __name__ == "__main__":
    sys.exit(main())
