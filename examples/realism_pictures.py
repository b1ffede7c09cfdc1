"""Pictures of the town's looks for the README: sun shadows, fog, dusk, a turn at an
intersection with its flow, the optional camera model and a curved street, each through the
``kitti`` rig's front camera (1242x375).

    python examples/realism_pictures.py docs/images      # about a minute on 2 cores

The seeds are the town's own (``town_scene(seed, rig="kitti")``): their weather and manoeuvre
are what the seed draws, nothing is overridden.
"""
from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from asdflow_gt.errors import InputError
from asdflow_gt.flow import compute_sample
from asdflow_gt.io import check_writable, write_image
from asdflow_gt.render.gl.capture import render_capture
from asdflow_gt.render.town import town_scene
from asdflow_gt.viz import flow_to_rgb

#: picture -> (seed, caption): found by drawing seeds 0..59 and reading their lighting and drive
PICTURES = {"shadows": (29, "clear: the sun casts shadows"),
            "fog": (12, "fog from depth"),
            "dusk": (20, "dusk: low orange sun, long shadows"),
            "turn": (4, "a right turn at the crossing (frame t and its flow)"),
            "camera": (29, "the same, through a camera model (exposure, vignetting, noise)"),
            "curve": (233, "a curved street (radius 115 m, to the right)")}
#: the camera model of the picture ``camera`` (render-sequence --exposure 0.5 --vignetting 0.6 --noise 0.03)
CAMERA_MODEL = {"exposure_ev": 0.5, "vignetting": 0.6, "noise": 0.03}


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.putText(out, text, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(out, text, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def picture(name: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB: the picture ``name`` of :data:`PICTURES`."""
    seed, caption = PICTURES[name]
    scene = town_scene(seed, n_frames=2, rig="kitti", camera_model=CAMERA_MODEL if name == "camera" else None)
    rendered = render_capture(scene)
    rgb = rendered.capture.camera_frame("000000", "front").rgb
    img = _label(rgb, f"town {seed}: {caption}")
    if name == "turn":
        s = compute_sample(rendered.capture, "000000", "000001", "front")
        flow = np.dstack([s.channels["full.u"], s.channels["full.v"]])
        img = np.vstack([img, _label(flow_to_rgb(flow, s.channels["full.valid"].astype(bool)), "standard flow")])
    return img


def main(out: str) -> int:
    out_dir = Path(out)
    try:                                   # a place that cannot be written: one line, exit 2, before rendering
        check_writable(out_dir, "picture folder")
        for name in PICTURES:
            path = out_dir / f"realism_{name}.jpg"
            write_image(path, picture(name)[..., ::-1], (cv2.IMWRITE_JPEG_QUALITY, 85))
            print(path)
    except InputError as exc:
        print(f"realism_pictures.py: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "docs/images"))
