"""The README's picture of amodal instance masks (``docs/images/amodal_outlines.png``): one frame of
a procedural town, rendered headless at 640x360, with every object's amodal outline
(:func:`asdflow_gt.viz.amodal_outlines`): solid where the object is visible, dashed where a nearer
one hides it, one colour per object, its class name at its box.

    .venv/bin/python tools/amodal_outlines_picture.py [OUT.png] [--seed N]

One camera pair of frames, in memory (no capture or sample files are written); a few seconds on
two cores.
"""
from __future__ import annotations

import sys

from picture_script import run_picture   # tools/ is the script's folder, so on sys.path

from asdflow_gt.io import write_png  # noqa: E402  (picture_script puts the repository on sys.path)

OUT = "docs/images/amodal_outlines.png"
#: the town whose front camera shows cars and pedestrians behind one another (several levels deep)
SEED = 3


def main(argv: list[str] | None = None) -> int:
    return run_picture(__doc__, "amodal_outlines_picture.py", OUT, SEED, _picture, argv)


def _picture(out: str, seed: int) -> None:
    import cv2
    from asdflow_gt.flow import compute_sample
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.render.town import town_scene
    from asdflow_gt.viz import amodal_outlines

    scene = town_scene(seed, n_frames=2, width=640, height=360).with_overrides(cameras=["front"])
    cap = render_capture(scene).capture
    s = compute_sample(cap, "000000", "000001", "front")
    picture = amodal_outlines(s, thickness=2)
    text = "amodal outlines: solid = visible, dashed = hidden"
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    picture[:th + base + 8, :tw + 10] //= 3
    cv2.putText(picture, text, (5, th + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    write_png(out, picture)
    objs = [o for o in s.meta["objects"] if o["level"] is not None]
    hidden = sum(o["visible_pixels"] < o["amodal_pixels"] for o in objs)
    print(f"{out}: {picture.shape[1]}x{picture.shape[0]}, {len(objs)} objects in the levels, "
          f"{hidden} of them partly hidden, levels up to M{max(s.levels)}")


if __name__ == "__main__":
    sys.exit(main())
