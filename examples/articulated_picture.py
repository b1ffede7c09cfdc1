"""Picture of articulated participants: a person walking across, a cyclist and a car behind
(``asdflow_gt.render.town.crossing_scene``), rendered headless, with their standard flow and the
part of it that no rigid motion explains (the flow minus each object's own rigid motion).

    python examples/articulated_picture.py docs/images/articulated_flow.png

The legs and arms of the person, the cyclist's shins and the wheels light up in the third panel;
torsos, heads and car bodies stay black: they move with their object's pose.
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from asdflow_gt.errors import InputError  # noqa: E402
from asdflow_gt.flow import compute_sample  # noqa: E402
from asdflow_gt.io import check_writable, write_image  # noqa: E402
from asdflow_gt.render.gl.capture import render_capture  # noqa: E402
from asdflow_gt.render.town import crossing_scene  # noqa: E402
from asdflow_gt.viz import flow_to_rgb  # noqa: E402


def rigid(cap):
    """The capture without per-pixel motion: every object moved by its pose alone."""
    return dataclasses.replace(cap, frames_by_camera={
        k: dataclasses.replace(cf, objects={i: dataclasses.replace(od, next_points=None, prev_points=None)
                                            for i, od in cf.objects.items()})
        for k, cf in cap.frames_by_camera.items()})


def label(img, text):
    """``img`` with ``text`` on a black band at its top left, the font shrunk to fit the panel."""
    out = img.copy()
    scale = 0.5
    while scale > 0.25 and cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] + 8 > out.shape[1]:
        scale -= 0.05
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    cv2.rectangle(out, (0, 0), (min(w + 8, out.shape[1] - 1), h + 10), (0, 0, 0), -1)
    cv2.putText(out, text, (4, h + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def main(out: str) -> int:
    try:                                   # a place that cannot be written: one line, exit 2, before rendering
        check_writable(Path(out).parent, "picture folder")
        _picture(out)
    except InputError as exc:
        print(f"articulated_picture.py: error: {exc}", file=sys.stderr)
        return 2
    return 0


def _picture(out: str) -> None:
    cap = render_capture(crossing_scene(width=480, height=270, n_frames=3)).capture
    s = compute_sample(cap, "000001", "000002", "front")
    r = compute_sample(rigid(cap), "000001", "000002", "front")
    valid = s.channels["full.valid"] > 0
    objects = s.channels["full.instance"] > 0
    flow = s.flow("full")
    residual = np.where((valid & objects)[..., None], flow - r.flow("full"), 0)
    mag = np.hypot(residual[..., 0], residual[..., 1])
    ys, xs = np.nonzero(objects)
    y0, y1 = max(ys.min() - 10, 0), min(ys.max() + 10, flow.shape[0])
    x0, x1 = max(xs.min() - 10, 0), min(xs.max() + 10, flow.shape[1])
    crop = (slice(y0, y1), slice(x0, x1))
    heat = cv2.applyColorMap(np.uint8(np.clip(mag / 2.0, 0, 1) * 255), cv2.COLORMAP_INFERNO)[..., ::-1]
    heat[~objects] = 0
    panels = [label(cap.camera_frame("000001", "front").rgb[crop], "frame t"),
              label(flow_to_rgb(flow, valid, float(np.quantile(np.hypot(*flow[valid].T), 0.99)))[crop],
                    "standard flow"),
              label(heat[crop], "flow - rigid (0..2 px)")]
    picture = np.concatenate(panels, axis=1)
    scale = max(2, 1100 // picture.shape[1])
    picture = cv2.resize(picture, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    write_image(out, picture[..., ::-1])
    legs = mag[objects]
    print(f"{out}: {picture.shape[1]}x{picture.shape[0]}; |flow - rigid| over the objects' visible pixels: "
          f"median {np.median(legs):.3f} px, max {legs.max():.2f} px")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "docs/images/articulated_flow.png"))
