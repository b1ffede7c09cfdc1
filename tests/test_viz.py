"""Pictures: the colour wheel, the panels of a sample, ``show`` on a sample file and on DATA KEY."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from asdflow_gt.cli import main
from asdflow_gt.dataset import DataSet, pack
from asdflow_gt.viz import (amodal_outlines, flow_scale, flow_to_rgb, outline_colour, picture_shape, sample_panels,
                            sample_picture, wheel_legend, write_picture)

from dataset_helpers import add_rgb, make_samples

KEY = "analytic_0000/front/000001"


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("viz")
    samples = add_rgb(make_samples(root / "samples"))
    pack(samples, root / "data")
    return root


def test_flow_to_rgb_wheel():
    flow = np.array([[[0, 0], [4, 0], [-4, 0], [0, 4], [2, 0]]], np.float32)
    valid = np.array([[1, 1, 1, 1, 0]], bool)
    rgb = flow_to_rgb(flow, valid, 4.0)
    assert rgb[0, 0].tolist() == [255, 255, 255]            # zero flow: white
    assert rgb[0, 1].tolist() == [255, 0, 0]                # +u at full scale: red (Middlebury wheel)
    assert rgb[0, 2, 2] > 200 and rgb[0, 2, 0] < 60         # -u: cyan / blue side
    assert rgb[0, 4].tolist() == [0, 0, 0]                  # invalid: black
    # continuous across the +u direction (no seam at angle +-pi)
    a = 1e-3
    up = flow_to_rgb(np.array([[[np.cos(a), np.sin(a)], [np.cos(a), -np.sin(a)]]], np.float32), None, 1.0)
    assert np.abs(up[0, 0].astype(int) - up[0, 1].astype(int)).max() <= 2
    legend = wheel_legend(33)
    assert legend.shape == (33, 33, 3) and legend[16, 16].tolist() == [255, 255, 255]
    assert legend[16, 32].tolist() == [255, 0, 0]           # rim, pointing right


def test_panels_and_shared_scale(data):
    s = DataSet(data / "data").get(KEY, "forward")[0]
    names = [n for n, _ in sample_panels(s)]
    assert s.rgb1 is not None                                # last pair of the sequence: frame t+1 stored
    assert names[:2] == ["frame t", "frame t+1"]
    assert names[2].startswith("standard flow, scale ") and names[3].startswith("M0 background, scale ")
    assert [n.split(" ")[0] for n in names[4:4 + len(s.levels) - 1]] == [f"M{n}" for n in s.levels[1:]]
    assert names[-3:-1] == [f"composite M0..M{s.levels[-1]}", "visible (green) / occluded (red)"]
    mags = [np.hypot(*np.moveaxis(s.flow(l), -1, 0))[s.channels[f"{l}.valid"] > 0].max()
            for l in ["full"] + [f"M{n}" for n in s.levels]]
    assert flow_scale(s) == pytest.approx(max(mags))
    assert names[-1] == "wheel radius = each panel's scale"
    # each flow panel on its own scale: the 99th percentile of its valid |flow|
    for name, layer in zip(names[2:4 + len(s.levels) - 1], ["full"] + [f"M{n}" for n in s.levels]):
        m = np.hypot(*np.moveaxis(s.flow(layer), -1, 0))[s.channels[f"{layer}.valid"] > 0]
        assert name.endswith(f"scale {max(np.percentile(m, 99), 1e-3):.2f} px"), name
    panels = dict(sample_panels(s))
    vis = panels["visible (green) / occluded (red)"]
    occluded = np.zeros(s.shape, bool)
    for n in s.levels[1:]:
        occluded |= (s.channels[f"M{n}.mask"] > 0) & (s.channels[f"M{n}.visible"] == 0)
    assert occluded.any() and ((vis == (220, 0, 0)).all(-1) <= occluded).all()   # red only where occluded


def test_show_writes_picture(data, tmp_path, capsys):
    s = DataSet(data / "data").get(KEY, "forward")[0]
    n_panels = len(sample_panels(s))
    assert picture_shape(s) == (-(-n_panels // 4) * 72 * 5, 4 * 96 * 5)       # 96 px panels enlarged 5x
    assert main(["show", str(data / "data"), KEY, "--out", str(tmp_path / "a.png")]) == 0
    img = cv2.imread(str(tmp_path / "a.png"))
    assert img.shape == picture_shape(s) + (3,)
    assert np.array_equal(img[..., ::-1], sample_picture(s))
    f = data / "samples" / "analytic_0000" / "front" / "000001.backward.flow.exr"
    assert main(["show", str(f), "--out", str(tmp_path / "b.png")]) == 0
    assert "backward" in capsys.readouterr().out
    assert cv2.imread(str(tmp_path / "b.png")).shape[1] == 4 * 480
    assert main(["show", str(data / "samples"), KEY, "--direction", "backward", "--out", str(tmp_path / "c.png")]) == 0
    assert main(["show", str(data / "data"), "no/such/key", "--out", str(tmp_path / "d.png")]) == 2
    assert not (tmp_path / "d.png").exists()


def test_large_frames_are_shrunk(data, tmp_path):
    s = DataSet(data / "data").get(KEY, "forward")[0]
    h, w = picture_shape(s, max_panel_width=48)
    assert w == 4 * 48 and h % 36 == 0
    assert sample_picture(s, max_panel_width=48).shape == (h, w, 3)
    assert write_picture(s, tmp_path / "p" / "x.png").is_file()


def test_small_frames_are_enlarged_pixel_blocks(data):
    s = DataSet(data / "data").get(KEY, "forward")[0]
    panels = sample_panels(s)
    grid = sample_picture(s, min_panel_width=300)             # 96 px -> ceil(300 / 96) = 4x
    assert grid.shape[1] == 4 * 384
    i = next(k for k, (n, _) in enumerate(panels) if n.startswith("standard flow"))
    r, c = divmod(i, 4)
    block = grid[r * 288:(r + 1) * 288, c * 384:(c + 1) * 384]
    expect = np.repeat(np.repeat(panels[i][1], 4, axis=0), 4, axis=1)
    assert np.array_equal(block[40:], expect[40:])             # below the label: every pixel a 4x4 block
    assert sample_picture(s, min_panel_width=1).shape[1] == 4 * 96


def test_shared_scale_can_be_set(data, tmp_path):
    s = DataSet(data / "data").get(KEY, "forward")[0]
    panels = dict(sample_panels(s, max_flow=0.5))
    assert np.array_equal(panels["standard flow"], flow_to_rgb(s.flow("full"), s.channels["full.valid"], 0.5))
    assert "wheel radius 0.50 px" in panels
    assert main(["show", str(data / "data"), KEY, "--max-flow", "0.5", "--out", str(tmp_path / "m.png")]) == 0
    assert np.array_equal(cv2.imread(str(tmp_path / "m.png"))[..., ::-1], sample_picture(s, max_flow=0.5))
    assert main(["show", str(data / "data"), KEY, "--max-flow", "0", "--out", str(tmp_path / "z.png")]) == 2
    assert not (tmp_path / "z.png").exists()


def test_levels_over_the_dimmed_frame_and_dark_outlines(data):
    s = DataSet(data / "data").get(KEY, "forward")[0]
    panels = dict(sample_panels(s))
    dimmed = (cv2.cvtColor(s.rgb, cv2.COLOR_RGB2GRAY) // 3)[..., None].repeat(3, axis=2)
    m1 = s.channels["M1.mask"] > 0
    level1 = next(img for n, img in panels.items() if n.startswith("M1 "))
    assert np.array_equal(level1[~m1], dimmed[~m1])           # off the mask: where the objects are in the frame
    inst = s.channels[f"M{s.levels[-1]}.instance"]             # painted last: its outlines stay whole
    edge = np.zeros(inst.shape, bool)
    edge[:, 1:] |= inst[:, 1:] != inst[:, :-1]
    edge[:, :-1] |= inst[:, 1:] != inst[:, :-1]
    edge &= inst > 0
    comp = panels[f"composite M0..M{s.levels[-1]}"]
    assert edge.any() and (comp[edge] == 0).all()             # black outlines: visible on pale, slow flow


def test_amodal_outlines_solid_where_visible_dashed_where_hidden(data):
    """Object 11 of the analytic street is at level 2, partly behind object 10: its amodal outline
    is solid (its colour) wherever the object is visible there, and dashed (its colour, and gaps)
    where it is hidden; nothing of its colour lies off that outline. Without RGB the frame is grey."""
    import dataclasses

    from asdflow_gt.sample import read_sample
    s = read_sample(data / "samples" / "analytic_0000" / "front" / "000000.flow.exr")
    obj = next(o for o in s.meta["objects"] if o["instance_id"] == 11)
    assert obj["level"] == 2 and 0 < obj["visible_pixels"] < obj["amodal_pixels"]
    before = {k: v.copy() for k, v in s.channels.items()}
    img = amodal_outlines(s, dash=2, labels=False)
    assert img.shape == (*s.shape, 3) and img.dtype == np.uint8
    assert np.array_equal(img, amodal_outlines(s, dash=2, labels=False))            # deterministic
    assert all(np.array_equal(v, s.channels[k]) for k, v in before.items())
    ch = s.channels
    amodal = (ch["M2.mask"] > 0) & (ch["M2.instance"] == 11)
    inner = np.pad(amodal, 1)
    outline = amodal & ~(inner[:-2, 1:-1] & inner[2:, 1:-1] & inner[1:-1, :-2] & inner[1:-1, 2:])
    seen = cv2.dilate((ch["full.instance"] == 11).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    mine = (img == outline_colour(11)).all(-1)
    others = [outline_colour(o["instance_id"]) for o in s.meta["objects"] if o["instance_id"] != 11]
    theirs = np.any([(img == c).all(-1) for c in others], axis=0)
    visible, hidden = outline & seen, outline & ~seen & ~theirs
    assert visible.sum() > 10 and hidden.sum() >= 8
    assert (mine | theirs)[visible].all()                                           # solid
    assert 0.25 < mine[hidden].mean() < 0.75                                        # dashed: on and off
    assert not (mine & ~outline).any()
    plain = ~np.any([(img == outline_colour(o["instance_id"])).all(-1) for o in s.meta["objects"]], axis=0)
    assert np.array_equal(img[plain], (s.rgb[plain].astype(np.uint16) * 3 // 5).astype(np.uint8))
    grey = amodal_outlines(dataclasses.replace(s, rgb=None), dash=2, labels=False)
    assert np.array_equal(grey[~plain], img[~plain]) and (grey[plain] == 128 * 3 // 5).all()
    assert not np.array_equal(amodal_outlines(s, thickness=2, dash=2, labels=False), img)
    with pytest.raises(ValueError, match="thickness"):
        amodal_outlines(s, thickness=0)


def test_show_data_without_key_names_a_key(data, tmp_path, capsys):
    assert main(["show", str(data / "data"), "--out", str(tmp_path / "a.png")]) == 2
    assert "needs a KEY" in capsys.readouterr().err and not (tmp_path / "a.png").exists()


@pytest.fixture(scope="module")
def occluded_frame():
    """A camera frame of the analytic street where one object hides part of another."""
    from asdflow_gt.analytic import default_capture
    cap = default_capture(width=160, height=120, n_frames=2)
    for cam in cap.info.cameras:
        cf = cap.camera_frame("000000", cam)
        for oid, od in cf.objects.items():
            x0, y0, x1, y1 = od.window
            if (od.mask & (cf.instance[y0:y1, x0:x1] != oid)).sum() > 50:
                return cf
    raise AssertionError("the analytic street has no occluded object")


def _behind_a_wall(cf):
    """``cf`` with a wall (background, id 0) in front of the left half of its biggest object."""
    import dataclasses
    oid, od = max(cf.objects.items(), key=lambda kv: kv[1].mask.sum())
    x0, y0, x1, y1 = od.window
    instance = cf.instance.copy()
    wall = np.zeros(instance.shape, bool)
    wall[y0:y1, x0:(x0 + x1) // 2] = True
    instance[wall & (instance == oid)] = 0
    return dataclasses.replace(cf, instance=instance), oid


def test_the_amodal_panel_shows_the_hidden_parts_unlike_the_instance_panel(occluded_frame):
    from asdflow_gt.viz import amodal_to_rgb, ids_to_rgb
    cf = occluded_frame
    out = amodal_to_rgb(cf).astype(int)
    H, W = cf.intrinsics.shape
    covered, outline = np.zeros((H, W), bool), np.zeros((H, W), bool)
    for od in cf.objects.values():
        x0, y0, x1, y1 = od.window
        m = np.pad(od.mask, 1)
        outline[y0:y1, x0:x1] |= od.mask & ~(m[:-2, 1:-1] & m[2:, 1:-1] & m[1:-1, :-2] & m[1:-1, 2:])
        covered[y0:y1, x0:x1] |= od.mask
    assert (out[outline] == 255).all()                            # every whole mask outlined
    assert (out[~covered] == 0).all()                             # black where there is no object
    for oid, od in cf.objects.items():
        x0, y0, x1, y1 = od.window
        colour = ids_to_rgb(np.array([oid]))[0].astype(int)
        win, inst = out[y0:y1, x0:x1], cf.instance[y0:y1, x0:x1]
        inner = od.mask & ~outline[y0:y1, x0:x1]
        vis, hid = inner & (inst == oid), inner & (inst != oid)
        assert (win[vis] == colour).all(), oid                    # the visible part in the instance colour
        # the hidden part: hatched (lightened halfway to white, or at a quarter), unless another
        # object's visible part (nearer) or hatching is drawn there
        mine = (win[hid] == (colour + 255) // 2).all(axis=1) | (win[hid] == colour // 4).all(axis=1)
        others = np.isin(inst[hid], [o for o in cf.objects if o != oid])
        assert (mine | others).all(), oid                         # else a nearer object's visible part
    walled, oid = _behind_a_wall(cf)
    od = walled.objects[oid]
    x0, y0, x1, y1 = od.window
    colour = ids_to_rgb(np.array([oid]))[0].astype(int)
    win = amodal_to_rgb(walled).astype(int)[y0:y1, x0:x1]
    behind = od.mask & ~outline[y0:y1, x0:x1] & (walled.instance[y0:y1, x0:x1] == 0)
    light, dark = (win[behind] == (colour + 255) // 2).all(axis=1), (win[behind] == colour // 4).all(axis=1)
    assert behind.sum() > 50 and (light | dark).all() and light.sum() > 10 and dark.sum() > 10   # hatched stripes
    inst_panel = ids_to_rgb(cf.instance).astype(int)
    assert ((out != inst_panel).any(axis=2) & outline & (cf.instance != 0)).sum() > 20   # outlines cross occluders


def test_the_depth_bar_ticks_have_the_colour_of_their_depth():
    from asdflow_gt.viz import depth_bar_geometry, depth_scale, depth_to_rgb, draw_depth_bar
    depth = np.linspace(2.0, 80.0, 240 * 320, dtype=np.float32).reshape(240, 320)
    top = depth_scale(depth)
    assert top == pytest.approx(float(np.quantile(1 / depth, 0.99)))
    tile = depth_to_rgb(depth, top)
    ticks = draw_depth_bar(tile, top)
    x0, y0, x1, y1 = depth_bar_geometry(*tile.shape[:2])
    assert len(ticks) >= 3 and [d for d, _ in ticks] == sorted(d for d, _ in ticks)     # nearest first
    assert all(y0 <= y < y1 for _, y in ticks)
    for d, y in ticks:
        bar = tile[y, (x0 + x1) // 2].astype(int)
        expected = depth_to_rgb(np.full((1, 1), d, np.float32), top)[0, 0].astype(int)
        assert np.abs(bar - expected).max() <= 12, (d, bar, expected)
    # a scale twice as large draws the same depth at half the brightness: further down the bar
    ticks2 = draw_depth_bar(depth_to_rgb(depth, 2 * top), 2 * top)
    rows = dict(ticks)
    assert any(d in rows and y > rows[d] for d, y in ticks2)
