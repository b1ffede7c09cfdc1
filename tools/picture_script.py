"""What the picture scripts of tools/ share: their command line (``[OUT.png] [--seed N]``) and
their one line with exit 2 for an output that cannot be written, checked before rendering."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from asdflow_gt.errors import InputError  # noqa: E402
from asdflow_gt.io import check_writable  # noqa: E402


def run_picture(doc: str, script: str, out: str, seed: int, picture, argv=None) -> int:
    """Parse ``[OUT.png] [--seed N]`` (defaults ``out``, ``seed``) and call ``picture(out, seed)``;
    bad input is one line naming ``script``, exit 2."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default=out, help=f"the PNG to write [default: {out}]")
    ap.add_argument("--seed", type=int, default=seed, help=f"the town's seed [default: {seed}]")
    args = ap.parse_args(argv)
    try:                                   # a place that cannot be written: one line, exit 2, before rendering
        check_writable(Path(args.out).parent, "picture folder")
        picture(args.out, args.seed)
    except InputError as exc:
        print(f"{script}: error: {exc}", file=sys.stderr)
        return 2
    return 0
