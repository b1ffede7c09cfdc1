"""Write the embedded analytic example capture (exact ray-cast depth) to a directory.

    python examples/analytic_capture.py OUT_DIR [--size 320x240] [--frames 3]
    asdflow-gt from-capture OUT_DIR --out SAMPLES
"""
from __future__ import annotations

import argparse
import sys

from asdflow_gt.analytic import default_capture
from asdflow_gt.capture import write_capture
from asdflow_gt.errors import InputError


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--frames", type=int, default=3)
    a = ap.parse_args(argv)
    w, h = (int(x) for x in a.size.lower().split("x"))
    try:
        path = write_capture(default_capture(w, h, a.frames), a.out)
    except InputError as exc:              # bad input (a folder of someone else's files): one line, exit 2
        print(f"analytic_capture.py: error: {exc}", file=sys.stderr)
        return 2
    print(f"analytic capture written to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
