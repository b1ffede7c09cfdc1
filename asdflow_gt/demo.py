"""``make demo``: the main job on a default scene, with pictures.

By default renders the procedural town of seed 0 (four cameras, 320x180, 4 frames, about 10 s on
two CPU cores without a GPU) with ``asdflow-gt render-sequence``, writing the capture, the samples
(forward and backward), ``report.json`` and pictures. ``--analytic`` runs the earlier exact
ray-cast example instead: writes its capture, runs ``from-capture`` and draws every sample.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from .cli import main as cli_main


def analytic_demo(out: Path) -> int:
    from .analytic import default_capture
    from .capture import write_capture
    from .sample import find_samples, read_sample
    from .viz import write_picture
    capture = write_capture(default_capture(), out / "capture")
    rc = cli_main(["from-capture", str(capture), "--out", str(out / "samples"), "--direction", "both"])
    if rc:
        return rc
    pics = [write_picture(read_sample(p), out / "pictures" / (p.relative_to(out / "samples").as_posix()
                                                             .replace("/", "_").replace(".flow.exr", ".png")))
            for p in find_samples(out / "samples")]
    print(f"capture:  {capture}\nsamples:  {out / 'samples'}\npictures: {', '.join(map(str, pics))}")
    return 0


def render_demo(out: Path, seed: int, frames: int, resolution: str) -> int:
    rc = cli_main(["render-sequence", "--seed", str(seed), "--frames", str(frames), "--resolution", resolution,
                   "--out", str(out / "samples"), "--capture-dir", str(out / "capture"),
                   "--save-scene", str(out / "scene.yaml"), "--direction", "both"])
    if rc:
        return rc
    seq = out / "samples" / f"town_{seed:04d}"
    pics = sorted((seq / "pictures").glob("*.png"))
    print(f"scene:    {out / 'scene.yaml'}\ncapture:  {out / 'capture'}\nsamples:  {out / 'samples'}\n"
          f"report:   {seq / 'report.json'}\npictures: {', '.join(map(str, pics))}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="out/demo")
    ap.add_argument("--analytic", action="store_true", help="the exact ray-cast example instead of the town")
    ap.add_argument("--seed", type=int, default=None, help="the town's seed (default 0)")
    ap.add_argument("--frames", type=int, default=None, help="frames (default 4)")
    ap.add_argument("--resolution", default=None, help="WxH (default 320x180)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if a.analytic:
        given = [f"--{n}" for n in ("seed", "frames", "resolution") if getattr(a, n) is not None]
        if given:          # the analytic example is one fixed scene
            ap.error(f"{', '.join(given)}: not with --analytic (its scene is fixed: 320x240, 3 frames)")
        return analytic_demo(out)
    return render_demo(out, 0 if a.seed is None else a.seed, 4 if a.frames is None else a.frames,
                       a.resolution or "320x180")


__all__ = ["analytic_demo", "main", "render_demo"]


if __name__ == "__main__":
    raise SystemExit(main())
