"""Many kinds of broken capture, each through the CLI: exit 2, exactly one line on stderr that
names the file, no traceback, nothing under --out. A failure of our own code (any other
exception) escapes main() and fails the test with its traceback."""
from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from asdflow_gt.cli import main
from asdflow_gt.io.exr import read_channels, write_channels


def edit_json(rel, fn):
    def apply(cap):
        p = cap / rel
        raw = json.loads(p.read_text())
        raw = fn(raw)
        p.write_text(json.dumps(raw))
        return p
    return apply


def set_key(*path, value):
    def fn(raw):
        d = raw
        for k in path[:-1]:
            d = d[k]
        if value is KeyError:
            del d[path[-1]]
        else:
            d[path[-1]] = value
        return raw
    return fn


def write_text(rel, text):
    def apply(cap):
        (cap / rel).write_text(text)
        return cap / rel
    return apply


def exr_channels(rel, fn):
    def apply(cap):
        p = cap / rel
        ch, (x0, y0), size = read_channels(p)
        ch = fn(dict(ch))
        a = next(iter(ch.values()))
        write_channels(p, ch, data_window=(x0, y0, x0 + a.shape[1] - 1, y0 + a.shape[0] - 1), display_size=size)
        return p
    return apply


def png(rel, fn):
    def apply(cap):
        p = cap / rel
        cv2.imwrite(str(p), fn(cv2.imread(str(p), cv2.IMREAD_UNCHANGED)))
        return p
    return apply


def garbage(rel, data=b"\x89PNG garbage"):
    def apply(cap):
        (cap / rel).write_bytes(data)
        return cap / rel
    return apply


LAST = "frames/000002"
CASES = {
    "capture-not-json": write_text("capture.json", "{"),
    "capture-a-list": write_text("capture.json", "[]"),
    "cameras-a-list": edit_json("capture.json", set_key("cameras", value=[])),
    "camera-no-width": edit_json("capture.json", set_key("cameras", "front", "width", value=KeyError)),
    "camera-K-2x2": edit_json("capture.json", set_key("cameras", "front", "K", value=[[1, 0], [0, 1]])),
    "camera-K-text": edit_json("capture.json", set_key("cameras", "front", "K", value="eye")),
    "frames-a-number": edit_json("capture.json", set_key("frames", value=5)),
    "depth-kind": edit_json("capture.json", set_key("depth", value="disparity")),
    "frame-rate-text": edit_json("capture.json", set_key("frame_rate_hz", value="fast")),
    "classes-a-list": edit_json("capture.json", set_key("classes", value=[1, 2])),
    "camera-width-fraction": edit_json("capture.json", set_key("cameras", "front", "width", value=48.5)),
    "camera-width-text": edit_json("capture.json", set_key("cameras", "front", "width", value="48")),
    "camera-width-bool": edit_json("capture.json", set_key("cameras", "front", "width", value=True)),
    "class-id-text": edit_json("capture.json", set_key("classes", value={"car": 26})),
    "class-name-number": edit_json("capture.json", set_key("classes", value={"26": 7})),
    "object-class-id-text": edit_json(f"{LAST}/poses.json", set_key("objects", "10", "class_id", value="car")),
    "poses-not-json": write_text(f"{LAST}/poses.json", "nope"),
    "poses-a-list": write_text(f"{LAST}/poses.json", "[1]"),
    "object-no-class-id": edit_json(f"{LAST}/poses.json", set_key("objects", "10", "class_id", value=KeyError)),
    "objects-a-list": edit_json(f"{LAST}/poses.json", set_key("objects", value=[])),
    "object-id-text": edit_json(f"{LAST}/poses.json", lambda r: {**r, "objects": {"car": r["objects"]["10"]}}),
    "camera-pose-number": edit_json(f"{LAST}/poses.json", set_key("world_from_camera", "front", value=3)),
    "camera-poses-a-list": edit_json(f"{LAST}/poses.json", set_key("world_from_camera", value=[])),
    "object-pose-nan": edit_json(f"{LAST}/poses.json", lambda r: (r["objects"]["10"]["world_from_object"][0].__setitem__(3, float("nan")), r)[1]),
    "object-pose-scaled": edit_json(f"{LAST}/poses.json", lambda r: (r["objects"]["10"]["world_from_object"][0].__setitem__(0, 2.0), r)[1]),
    "depth-wrong-channel": exr_channels(f"{LAST}/front/depth.exr", lambda ch: {"Y": ch["Z"]}),
    "depth-uint32": exr_channels(f"{LAST}/front/depth.exr", lambda ch: {"Z": ch["Z"].astype(np.uint32)}),
    "depth-nan": exr_channels(f"{LAST}/front/depth.exr", lambda ch: {"Z": np.full_like(ch["Z"], np.nan)}),
    "depth-minus-inf": exr_channels(f"{LAST}/front/depth.exr", lambda ch: {"Z": np.full_like(ch["Z"], -np.inf)}),
    "background-garbage": garbage(f"{LAST}/front/background.exr", b"v/1\x01 not an exr"),
    "object-empty-file": garbage(f"{LAST}/front/objects/10.exr", b""),
    "instance-garbage": garbage(f"{LAST}/front/instance.png"),
    "instance-small": png(f"{LAST}/front/instance.png", lambda a: a[:-2]),
    "instance-rgb": png(f"{LAST}/front/instance.png", lambda a: np.dstack([a.astype(np.uint8)] * 3)),
    "instance-unknown-id": png(f"{LAST}/front/instance.png", lambda a: np.where(a == 0, 77, a).astype(a.dtype)),
}


#: what the line must say, where Python's own wording would not do
NEEDLES = {
    "camera-width-fraction": "key 'cameras.front.width': expected a positive integer, got 48.5",
    "camera-width-text": "key 'cameras.front.width': expected a positive integer, got '48'",
    "camera-width-bool": "key 'cameras.front.width': expected a positive integer, got True",
    "class-id-text": "key 'classes.car': expected a decimal string (digits only) as the key",
    "class-name-number": "key 'classes.26': expected a non-empty string, got 7",
    "object-class-id-text": "key 'objects.10.class_id': expected a non-negative integer, got 'car'",
    "frames-a-number": "key 'frames': expected a list, each a decimal string (digits only), got 5",
    "frame-rate-text": "key 'frame_rate_hz': expected a positive finite number, got 'fast'",
}


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    from asdflow_gt.analytic import default_capture
    from asdflow_gt.capture import write_capture
    return write_capture(default_capture(48, 36, 3), tmp_path_factory.mktemp("fuzz") / "capture")


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_capture_gives_one_line(tmp_path, base, capsys, case):
    cap = tmp_path / "capture"
    shutil.copytree(base, cap)
    bad = CASES[case](cap)
    out = tmp_path / "out"
    rc = main(["from-capture", str(cap), "--out", str(out), "--direction", "both"])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert bad.name in lines[0], lines[0]
    assert NEEDLES.get(case, "") in lines[0], lines[0]
    assert not out.exists()
