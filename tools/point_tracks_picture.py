"""The picture of amodal point tracks (``docs/images/point_tracks.png``): three frames of a
procedural town, rendered headless at 480x270, side by side, with the tracks of points that go
behind something and come out again: a filled dot while the point is seen, a hollow ring while
it is hidden, and its path so far.

    .venv/bin/python tools/point_tracks_picture.py [OUT.png] [--seed N]

Frames in memory (no capture is written); about half a minute on two cores.
"""
from __future__ import annotations

import sys

from picture_script import run_picture   # tools/ is the script's folder, so on sys.path

from asdflow_gt.io import write_png  # noqa: E402  (picture_script puts the repository on sys.path)

OUT = "docs/images/point_tracks.png"
SEED = 3
FRAMES = 8


def main(argv: list[str] | None = None) -> int:
    return run_picture(__doc__, "point_tracks_picture.py", OUT, SEED, _picture, argv)


def _picture(out: str, seed: int) -> None:
    import numpy as np
    from asdflow_gt.points import point_tracks
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.render.town import town_scene
    from asdflow_gt.viz import tracks_coming_back, tracks_strip

    scene = town_scene(seed, n_frames=FRAMES, width=480, height=270).with_overrides(cameras=["front"])
    cap = render_capture(scene).capture
    tr = point_tracks(cap, "front", n=2048, seed=0)
    comes_back = tracks_coming_back(tr)
    rng = np.random.default_rng(1)
    pick = sorted(rng.choice(comes_back, min(60, len(comes_back)), replace=False).tolist()) if len(comes_back) else []
    shown = (0, FRAMES // 2, FRAMES - 1)
    images = {t: cap.camera_frame(tr.frames[t], "front").rgb for t in shown}
    picture = tracks_strip(tr, images, shown, pick)
    import cv2
    text = "point tracks: dot = seen, ring = hidden behind another surface"
    cv2.putText(picture, text, (6, picture.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                cv2.LINE_AA)
    write_png(out, picture)
    print(f"{out}: {picture.shape[1]}x{picture.shape[0]}, {len(pick)} of {len(comes_back)} tracks that go "
          f"behind something and come out, frames {', '.join(map(str, shown))}")


if __name__ == "__main__":
    sys.exit(main())
