"""Mask propagation, Hungarian matching, degradation, Modal- vs Amodal-MaskProp and the track command."""
import json
import shutil

import numpy as np
import pytest

from asdflow_gt.cli import main
from asdflow_gt.dataset import iter_samples
from asdflow_gt.errors import InputError
from asdflow_gt.flow import FlowOptions
from asdflow_gt.pipeline import run_capture
from asdflow_gt.tracking.degrade import DegradeOptions, Detection, degrade, gt_detections, morph
from asdflow_gt.tracking.matching import iou_matrix, match
from asdflow_gt.tracking.propagate import BoxMask, box_mask, shift_mask, warp_mask
from asdflow_gt.tracking.run import TrackOptions, amodal_layer, propagate, track_samples
from asdflow_gt.tracking.scene import occlusion_capture

SHAPE = (40, 50)


def rect(y0, y1, x0, x1, shape=SHAPE) -> BoxMask:
    m = np.zeros(shape, bool)
    m[y0:y1, x0:x1] = True
    return box_mask(m)


def const_flow(du, dv, shape=SHAPE):
    f = np.zeros(shape + (2,), np.float32)
    f[..., 0], f[..., 1] = du, dv
    return f


# ---------------------------------------------------------------- propagation

def test_box_mask_round_trip():
    rng = np.random.default_rng(0)
    m = rng.random(SHAPE) < 0.1
    b = box_mask(m)
    assert np.array_equal(b.full(), m) and b.area == m.sum()
    assert box_mask(np.zeros(SHAPE)).is_empty


def test_constant_flow_is_an_exact_shift():
    rng = np.random.default_rng(1)
    m = np.zeros(SHAPE, bool)
    m[10:30, 10:30] = rng.random((20, 20)) < 0.6
    warped, disp = warp_mask(box_mask(m), const_flow(3.0, -2.0), close=0)
    assert np.array_equal(warped.full(), np.roll(m, (-2, 3), axis=(0, 1)))
    assert disp == pytest.approx([3.0, -2.0])
    # a solid rectangle stays exactly a rectangle under the default closing
    warped, _ = warp_mask(rect(5, 15, 5, 20), const_flow(-4.0, 7.0))
    assert np.array_equal(warped.full(), rect(12, 22, 1, 16).full())


def test_rounding_is_half_up():
    w, _ = warp_mask(rect(5, 8, 5, 8), const_flow(0.5, -0.5), close=0)
    assert np.array_equal(w.full(), rect(5, 8, 6, 9).full())   # +0.5 -> +1, -0.5 -> 0


def test_pixels_leaving_the_image_or_without_flow_are_dropped():
    w, _ = warp_mask(rect(0, 10, 40, 50), const_flow(5.0, 0.0), close=0)
    assert np.array_equal(w.full(), rect(0, 10, 45, 50).full())
    valid = np.ones(SHAPE, np.uint32)
    valid[:, :10] = 0
    w, _ = warp_mask(rect(0, 10, 5, 15), const_flow(1.0, 0.0), valid, close=0)
    assert np.array_equal(w.full(), rect(0, 10, 11, 16).full())
    w, d = warp_mask(rect(0, 10, 0, 5), const_flow(1.0, 0.0), valid)
    assert w.is_empty and np.all(d == 0)


def test_growing_object_is_closed():
    # scaling by 1.25 about the square's centre leaves splatting holes; closing removes them
    m = rect(10, 26, 10, 26)
    v, u = np.mgrid[0:SHAPE[0], 0:SHAPE[1]].astype(np.float32)
    flow = np.dstack([0.25 * (u - 17.5), 0.25 * (v - 17.5)])
    open_, _ = warp_mask(m, flow, close=0)
    closed, _ = warp_mask(m, flow, close=1)
    # corners 10 -> 17.5 - 1.25 * 7.5 = 8.125 -> 8 and 25 -> 26.875 -> 27: a 20 x 20 square
    assert open_.area == 256 and open_.bits.shape == (20, 20)                   # 256 px spread: gaps
    assert np.array_equal(closed.full(), rect(8, 28, 8, 28).full())             # closed: solid


def test_shift_and_flow_errors():
    assert np.array_equal(shift_mask(rect(2, 4, 2, 4), (2.2, 1.0)).full(), rect(3, 5, 4, 6).full())
    with pytest.raises(ValueError, match="flow"):
        warp_mask(rect(2, 4, 2, 4), np.zeros((40, 50), np.float32))
    with pytest.raises(ValueError, match="leaves"):
        BoxMask(38, 0, np.ones((5, 5), bool), SHAPE)


# ---------------------------------------------------------------- matching

def test_iou_matrix_by_hand():
    a = [rect(0, 2, 0, 2), rect(10, 12, 10, 12), BoxMask.empty(SHAPE)]
    b = [rect(0, 2, 1, 3), rect(30, 31, 30, 31)]
    iou = iou_matrix(a, b)
    assert iou.shape == (3, 2)
    assert iou[0, 0] == pytest.approx(2 / 6)
    assert np.count_nonzero(iou) == 1


def test_hungarian_beats_greedy():
    # greedy would take (0, 0) = 0.9 and leave row 1 unmatched; the assignment takes 0.6 + 0.8
    assert match(np.array([[0.9, 0.6], [0.8, 0.1]])) == [(0, 1), (1, 0)]


def test_match_threshold_and_shapes():
    assert match(np.array([[0.5]])) == []
    assert match(np.array([[0.51]])) == [(0, 0)]
    assert match(np.array([[0.3, 0.0, 0.7], [0.0, 0.9, 0.6]])) == [(0, 2), (1, 1)]
    assert match(np.array([[0.3, 0.0, 0.7], [0.0, 0.9, 0.6]]), min_iou=0.8) == [(1, 1)]
    assert match(np.zeros((0, 3))) == []
    with pytest.raises(ValueError):
        match(np.array([0.7]))


# ---------------------------------------------------------------- degradation

def dets():
    return [Detection(3, 1, rect(5, 15, 5, 12), rect(5, 15, 5, 20)),
            Detection(8, 4, rect(20, 35, 30, 45), rect(20, 35, 30, 45))]


def same(a, b):
    return len(a) == len(b) and all(x.instance_id == y.instance_id and x.class_id == y.class_id
                                    and np.array_equal(x.visible.full(), y.visible.full())
                                    and np.array_equal(x.amodal.full(), y.amodal.full()) for x, y in zip(a, b))


def test_degradation_is_deterministic_per_seed():
    opts = DegradeOptions(p_drop=0.3, spurious_rate=2.0, max_radius=2)
    runs = {s: [degrade(dets(), SHAPE, key=f"seq/cam/{i:06d}", seed=s, options=opts) for i in range(8)]
            for s in (0, 1)}
    again = [degrade(dets(), SHAPE, key=f"seq/cam/{i:06d}", seed=0, options=opts) for i in reversed(range(8))]
    assert all(same(a, b) for a, b in zip(runs[0], reversed(again)))      # order-independent too
    assert not all(same(a, b) for a, b in zip(runs[0], runs[1]))
    for frame in runs[0]:
        for d in frame:
            assert not (d.visible.full() & ~d.amodal.full()).any()          # visible within amodal
            if d.instance_id == 0:
                assert d.class_id in (1, 4)


def test_degradation_extremes():
    none = DegradeOptions(p_drop=0.0, spurious_rate=0.0, max_radius=0)
    assert same(degrade(dets(), SHAPE, key="k", seed=5, options=none), dets())
    drop_all = DegradeOptions(p_drop=1.0, spurious_rate=0.0)
    assert degrade(dets(), SHAPE, key="k", seed=5, options=drop_all) == []
    with pytest.raises(ValueError):
        DegradeOptions(p_drop=1.5)


def test_morph_by_hand():
    r = rect(10, 20, 10, 20)
    assert np.array_equal(morph(r, 1).full(), rect(9, 21, 9, 21).full())
    assert np.array_equal(morph(r, -2).full(), rect(12, 18, 12, 18).full())
    edge = rect(0, 10, 0, 10)     # touches the top and left image border: erosion keeps those sides
    assert np.array_equal(morph(edge, -1).full(), rect(0, 9, 0, 9).full())


# ---------------------------------------------------------------- tracking on analytic samples

@pytest.fixture(scope="module")
def occlusion_samples(tmp_path_factory):
    root = tmp_path_factory.mktemp("track")
    for mv in (0, 1):
        run_capture(occlusion_capture(96, 72, 7), root / f"mv{mv}", options=FlowOptions(min_visible_pixels=mv))
    return root


def test_gt_detections_match_the_sample(occlusion_samples):
    s = list(iter_samples(occlusion_samples / "mv0"))[3]     # car fully hidden at frame 3
    d = {x.instance_id: x for x in gt_detections(s)}
    assert sorted(d) == [1, 2, 3]
    assert d[2].visible.is_empty and d[2].amodal.area == 58
    for oid, x in d.items():
        assert np.array_equal(x.visible.full(), s.channels["full.instance"] == oid)
    assert amodal_layer(s, d[2].amodal) == "M2"                # not the truck's M1 that contains it
    assert amodal_layer(s, d[1].amodal) == "M1"
    assert amodal_layer(s, rect(0, 2, 0, 2, s.shape)) == "full"     # background: the standard flow


def test_unlevelled_object_moves_with_its_own_flow(tmp_path):
    # with 2 levels the half-hidden car of frame 1 (level 2) is dropped: visible, but without a
    # layer; Amodal-MaskProp must warp it with `full` (its motion), not M0 (the static world: zero)
    run_capture(occlusion_capture(96, 72, 7), tmp_path / "s", options=FlowOptions(levels=2))
    s = list(iter_samples(tmp_path / "s"))[1]
    car = next(o for o in s.meta["objects"] if o["instance_id"] == 2)
    assert car["level"] is None and car["visible_pixels"] > 0
    d = next(x for x in gt_detections(s) if x.instance_id == 2)
    assert amodal_layer(s, d.amodal) == "full"
    amodal, v_amodal = propagate(s, d.amodal, "amodal")
    modal, v_modal = propagate(s, d.visible, "modal")
    assert np.array_equal(amodal.full(), modal.full()) and abs(v_amodal[0]) > 2
    assert np.array_equal(v_amodal, v_modal)


def track_of(report, method, oid):
    return next(t for t in report[method]["tracks"] if t["instance_id"] == oid)


def test_amodal_keeps_the_id_through_a_full_occlusion(occlusion_samples):
    r = track_samples(iter_samples(occlusion_samples / "mv0"))
    # the car is visible at frames 0, 1 and 5; amodal follows its amodal mask while hidden
    assert track_of(r, "amodal", 2) == {**track_of(r, "amodal", 2), "length": 3, "id_switches": 0, "TQ": 100.0}
    assert (r["amodal"]["PQ"], r["amodal"]["TQ"], r["amodal"]["PAT"]) == (100.0, 100.0, 100.0)
    # modal: the half-hidden car at frame 1 no longer overlaps its warped full mask, then it is
    # gone; three ids a, b, c: AQ = 3 (1/3) / 3, IS = 1 - 2/2 = 0 -> TQ 0; others tracked
    car = track_of(r, "modal", 2)
    assert (car["id_switches"], car["TQ"]) == (2, 0.0)
    assert r["modal"]["TQ"] == pytest.approx(200 / 3, abs=1e-4)
    assert r["modal"]["PQ"] == 100.0
    assert r["modal"]["PAT"] == pytest.approx(2 * 100 * (200 / 3) / (100 + 200 / 3), abs=1e-3)


def test_coasting_bridges_the_occlusion_without_hidden_amodal_masks(occlusion_samples):
    data = occlusion_samples / "mv1"     # the hidden car has no layer at frames 2..4
    r0 = track_samples(iter_samples(data), options=TrackOptions(max_age=0))
    car = track_of(r0, "amodal", 2)
    assert car["id_switches"] == 1       # ids a, a, b: IS = 1/2, AQ = (4/3 + 1/3) / 3
    assert car["TQ"] == pytest.approx(100 * np.sqrt(0.5 * 5 / 9), abs=1e-4)
    r3 = track_samples(iter_samples(data), options=TrackOptions(max_age=3))
    assert track_of(r3, "amodal", 2)["id_switches"] == 0 and r3["amodal"]["TQ"] == 100.0
    assert track_of(r3, "modal", 2)["id_switches"] == 2     # the coasted visible sliver misses


def test_amodal_not_worse_on_the_default_scene(tmp_path):
    from asdflow_gt.analytic import default_capture
    run_capture(default_capture(96, 72, 4), tmp_path / "s")
    r = track_samples(iter_samples(tmp_path / "s"))
    assert r["amodal"]["TQ"] >= r["modal"]["TQ"]
    assert r["amodal"]["PQ"] == r["modal"]["PQ"] == 100.0     # same detections, same segmentation


def test_gap_in_a_sequence_is_an_error(occlusion_samples, tmp_path):
    data = tmp_path / "gap"
    shutil.copytree(occlusion_samples / "mv0", data)
    for p in data.rglob("000002.*"):
        p.unlink()
    with pytest.raises(InputError, match="gap"):
        track_samples(iter_samples(data))


# ---------------------------------------------------------------- command line

def test_cli_end_to_end_and_deterministic(occlusion_samples, tmp_path):
    out = [tmp_path / "a.json", tmp_path / "b.json"]
    for o in out:
        rc = main(["track", str(occlusion_samples / "mv0"), "--out", str(o), "--degrade", "--seed", "3",
                   "--pictures", str(tmp_path / "pics")])
        assert rc == 0
    assert out[0].read_bytes() == out[1].read_bytes()
    rep = json.loads(out[0].read_text())
    for m in ("modal", "amodal"):
        assert {"PQ", "TQ", "PAT", "tracks", "per_class"} <= set(rep[m])
        assert 0 <= rep[m]["PAT"] <= 100
    assert rep["options"]["degrade"]["p_drop"] == 0.1 and rep["options"]["seed"] == 3
    assert (tmp_path / "pics" / "occlusion_0000_front.png").stat().st_size > 0
    rc = main(["track", str(occlusion_samples / "mv0"), "--out", str(tmp_path / "c.json")])
    assert rc == 0 and json.loads((tmp_path / "c.json").read_text())["amodal"]["TQ"] == 100.0


def test_cli_bad_input_exits_2(occlusion_samples, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["track", str(tmp_path / "missing"), "--out", str(out)]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["track", str(tmp_path / "empty"), "--out", str(out)]) == 2
    bad = tmp_path / "bad"
    shutil.copytree(occlusion_samples / "mv0", bad)
    next(bad.rglob("000001.meta.json")).write_text("{not json")
    assert main(["track", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "000001.meta.json" in err and "Traceback" not in err
    assert main(["track", str(bad), "--out", str(out), "--min-iou", "1.5"]) == 2
    for option in (["--degrade", "--seed", "-5"], ["--degrade", "--max-radius", "3000"],
                   ["--degrade", "--spurious-rate", "1e9"]):
        assert main(["track", str(occlusion_samples / "mv0"), "--out", str(out), *option]) == 2, option
    capsys.readouterr()
    # a gap names the data and the sample; data with nothing to score says so, naming the option
    gap = tmp_path / "gap"
    shutil.copytree(occlusion_samples / "mv0", gap)
    for p in gap.rglob("000002.*"):
        p.unlink()
    assert main(["track", str(gap), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{gap}:" in err[0] and "the sequence has a gap" in err[0], err
    assert main(["track", str(occlusion_samples / "mv0"), "--out", str(out), "--min-pixels", "100000000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--min-pixels" in err[0] and "nothing to score" in err[0], err
    assert not out.exists()


def test_shards_give_the_directory_report_with_progress(occlusion_samples, tmp_path, monkeypatch):
    from asdflow_gt.cli import track as track_cmd
    from asdflow_gt.dataset import pack
    calls = []

    def recording_bar(label):
        return (lambda done, total: calls.append((done, total))), (lambda: None)
    monkeypatch.setattr(track_cmd, "progress_bar", recording_bar)
    shards = tmp_path / "shards"
    pack(occlusion_samples / "mv0", shards)
    tar, = shards.rglob("*.tar")
    reports = {}
    for name, data in (("dir", occlusion_samples / "mv0"), ("shards", shards), ("tar", tar)):
        calls.clear()
        out = tmp_path / f"{name}.json"
        assert main(["track", str(data), "--out", str(out), "--degrade", "--seed", "1"]) == 0
        reports[name] = out.read_bytes()
        if name != "tar":      # a lone .tar is not counted in advance: no bar
            assert calls[-1] == (6, 6) and len(calls) == 6
    assert reports["dir"] == reports["shards"] == reports["tar"]


# ---------------------------------------------------------------- pictures

def test_render_tile_by_hand():
    from asdflow_gt.tracking.pictures import IdTile, id_colour, render_tile
    labels = np.zeros((6, 5), np.uint32)
    labels[2:4, 1:3] = 5
    ring = rect(1, 5, 1, 4, (6, 5))                  # 4 x 3 box: every pixel but (2..3, 2) on its boundary
    img = render_tile(IdTile(labels, new_boxes=((1, 2, 3, 4),), outlines=((9, ring),)), band=(1, 5), scale=2)
    assert img.shape == (8, 10, 3)
    white = np.all(img == 255, axis=2)
    # the box of rows 2..3, cols 1..2 one pixel outside at x2: rows (2-1)*2-1 = 1 .. 6, cols 1 .. 6
    expected = np.zeros((8, 10), bool)
    expected[1, 1:7] = expected[6, 1:7] = expected[1:7, 1] = expected[1:7, 6] = True
    assert np.array_equal(white, expected)
    # row 1 (band row 0) is the outline's top: colour 9 across cols 1..3 -> enlarged cols 2..7
    assert np.all(img[0, 2:8] == id_colour(9)) and np.all(img[0, :2] == 0)
    # the interior pixel (2, 2) of the ring keeps the label's colour 5 (inside the white box)
    assert np.all(img[2:4, 4:6] == id_colour(5))


def picture_cells(path, n_cols, n_rows, width):
    import cv2
    img = cv2.imread(str(path))[..., ::-1]
    h = (img.shape[0] - 18 - 2 * (n_rows - 1)) // n_rows
    assert img.shape[0] == 18 + n_rows * h + 2 * (n_rows - 1) and img.shape[1] == n_cols * width + 2 * (n_cols - 1)
    return [[img[18 + r * (h + 2):18 + r * (h + 2) + h, c * (width + 2):c * (width + 2) + width]
             for c in range(n_cols)] for r in range(n_rows)]


def test_picture_shows_hidden_tracks_and_new_ids(occlusion_samples, tmp_path):
    from asdflow_gt.tracking.pictures import id_colour
    track_samples(iter_samples(occlusion_samples / "mv0"), pictures=tmp_path)
    cells = picture_cells(tmp_path / "occlusion_0000_front.png", 3, 6, 96 * 4)   # 96 px wide: x4
    has = lambda cell, colour: bool(np.any(np.all(cell == colour, axis=2)))
    car = id_colour(2)                  # track ids follow instance order at frame 0: the car is 2
    for r in (2, 3, 4):                 # hidden: amodal outlines it, modal has lost it
        assert has(cells[r][2], car) and not has(cells[r][1], car) and not has(cells[r][0], car)
    white = (255, 255, 255)
    # modal starts new ids for the car at frames 1 and 5; ground truth and amodal start none
    assert [has(cells[r][1], white) for r in range(6)] == [False, True, False, False, False, True]
    assert not any(has(cells[r][c], white) for r in range(6) for c in (0, 2))


def test_pictures_removed_on_error(tmp_path):
    from asdflow_gt.analytic import default_capture
    data = tmp_path / "s"
    run_capture(default_capture(64, 48, 3), data)
    bad = sorted(data.rglob("000001.meta.json"))[-1]   # the second camera's: the first's picture exists
    bad.write_text("{not json")
    with pytest.raises(InputError):
        track_samples(iter_samples(data), pictures=tmp_path / "pics")
    assert list((tmp_path / "pics").glob("*")) == []


def test_degrade_options_need_degrade(occlusion_samples, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["track", str(occlusion_samples / "mv0"), "--out", str(out), "--p-drop", "0.5"]) == 2
    assert "--p-drop: only with --degrade" in capsys.readouterr().err and not out.exists()
    assert main(["track", str(occlusion_samples / "mv0"), "--out", str(out), "--p-drop", "0.5", "--degrade"]) == 0
