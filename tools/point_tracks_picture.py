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


def _colour(i: int) -> tuple:
    import numpy as np
    rng = np.random.default_rng(i)
    c = rng.integers(80, 256, 3)
    c[rng.integers(3)] = 255
    return tuple(int(x) for x in c)


def _picture(out: str, seed: int) -> None:
    import cv2
    import numpy as np
    from asdflow_gt.points import RASTER_OFFSET, point_tracks
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.render.town import town_scene

    scene = town_scene(seed, n_frames=FRAMES, width=480, height=270).with_overrides(cameras=["front"])
    cap = render_capture(scene).capture
    tr = point_tracks(cap, "front", n=2048, seed=0)
    xy = tr.target_points - RASTER_OFFSET                      # our pixel centres, for drawing
    in_frame = ~tr.out_of_frame & ~tr.behind_camera & np.isfinite(xy).all(axis=-1)
    hidden = tr.occluded & in_frame
    # points of participants that are hidden on some frames and seen on later ones
    comes_back = [i for i in range(len(xy)) if tr.instance_id[i] > 0 and hidden[i].any()
                  and (~tr.occluded[i] & in_frame[i])[int(np.argmax(hidden[i])):].any()]
    rng = np.random.default_rng(1)
    pick = sorted(rng.choice(comes_back, min(60, len(comes_back)), replace=False)) if comes_back else []
    shown = (0, FRAMES // 2, FRAMES - 1)
    panels = []
    for t in shown:
        rgb = cap.camera_frame(tr.frames[t], "front").rgb
        img = np.ascontiguousarray((rgb[..., ::-1] * 0.7).astype(np.uint8))      # BGR for OpenCV, dimmed
        for i in pick:
            colour = _colour(int(i))
            path = [tuple(np.round(xy[i, k] * 4).astype(int)) for k in range(t + 1) if in_frame[i, k]]
            for a, b in zip(path, path[1:]):
                cv2.line(img, a, b, colour, 1, cv2.LINE_AA, shift=2)
            if in_frame[i, t]:
                centre = tuple(np.round(xy[i, t] * 4).astype(int))
                cv2.circle(img, centre, 12, colour, 1 if hidden[i, t] else -1, cv2.LINE_AA, shift=2)
        cv2.putText(img, f"frame {t}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        panels.append(img)
    picture = np.concatenate([np.pad(p, ((0, 0), (0, 4), (0, 0))) for p in panels], axis=1)[:, :-4]
    text = "point tracks: dot = seen, ring = hidden behind another surface"
    cv2.putText(picture, text, (6, picture.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                cv2.LINE_AA)
    write_png(out, np.ascontiguousarray(picture[..., ::-1]))
    print(f"{out}: {picture.shape[1]}x{picture.shape[0]}, {len(pick)} of {len(comes_back)} tracks that go "
          f"behind something and come out, frames {', '.join(map(str, shown))}")


if __name__ == "__main__":
    sys.exit(main())
