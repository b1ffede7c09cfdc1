"""``make demo``: the main job on the embedded default scene, with pictures.

Writes the analytic example capture, runs ``asdflow-gt from-capture`` on it and draws a picture
of every sample; prints where everything is.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from .analytic import default_capture
from .capture import write_capture
from .cli import main as cli_main
from .sample import find_samples, read_sample
from .viz import write_picture


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="out/demo")
    a = ap.parse_args(argv)
    out = Path(a.out)
    capture = write_capture(default_capture(), out / "capture")
    rc = cli_main(["from-capture", str(capture), "--out", str(out / "samples"), "--direction", "both"])
    if rc:
        return rc
    pics = [write_picture(read_sample(p), out / "pictures" / (p.relative_to(out / "samples").as_posix()
                                                             .replace("/", "_").replace(".flow.exr", ".png")))
            for p in find_samples(out / "samples")]
    print(f"capture:  {capture}\nsamples:  {out / 'samples'}\npictures: {', '.join(map(str, pics))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
