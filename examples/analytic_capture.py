"""Write the embedded analytic example capture (exact ray-cast depth) to a directory.

    python examples/analytic_capture.py OUT_DIR [--size 320x240] [--frames 3]
    asdflow-gt from-capture OUT_DIR --out SAMPLES
"""
from __future__ import annotations

import argparse

from asdflow_gt.analytic import default_capture
from asdflow_gt.capture import write_capture


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--frames", type=int, default=3)
    a = ap.parse_args(argv)
    w, h = (int(x) for x in a.size.lower().split("x"))
    path = write_capture(default_capture(w, h, a.frames), a.out)
    print(f"analytic capture written to {path}")


if __name__ == "__main__":
    main()
