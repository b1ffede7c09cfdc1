"""Exports (kitti, sintel, flo, asd) round-trip through their readers; clamping is counted; frames t
and t+1 pair across sequences, cameras and gaps; the asd layout is read the way the paper authors'
loader reads it (mirrored below from robot-learning-freiburg/amodal-optical-flow, core/datasets.py
``AmSynthDrive`` + core/utils/frame_utils.py ``readFlowKITTI``). RAFT's own readers of the kitti and
sintel layouts: tests/test_export_raft.py."""
from __future__ import annotations

import dataclasses
import itertools
import json
import re
import shutil
from glob import glob
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from asdflow_gt.analytic import AnalyticCapture, random_street
from asdflow_gt.cli import main
from asdflow_gt.dataset import iter_samples, pack
from asdflow_gt.dataset.export import INDEX, REPORT, export
from asdflow_gt.dataset.flo import read_flo
from asdflow_gt.dataset.kitti import read_kitti_flow
from asdflow_gt.errors import InputError
from asdflow_gt.io import read_png
from asdflow_gt.pipeline import run_capture
from asdflow_gt.sample import write_sample

from dataset_helpers import add_rgb, make_samples

BIG_KEY = "analytic_0000/front/000001"
ASD_STEP = (695 - (-1687)) / 65535          # 0.0363 px per code


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Samples with RGB, one of them with flow values beyond the formats' ranges; and its shards."""
    root = tmp_path_factory.mktemp("export")
    samples = add_rgb(make_samples(root / "samples"))
    s = next(x for x in iter_samples(samples) if x.key == BIG_KEY)
    ch = dict(s.channels)
    injected = {}
    full_valid = np.flatnonzero(ch["full.valid"].ravel())
    u = ch["full.u"].copy().ravel()
    u[full_valid[:5]] = 600.0          # beyond KITTI's +-512, inside asd's range
    u[full_valid[5:8]] = 800.0         # beyond both
    ch["full.u"] = u.reshape(s.shape)
    m1 = np.flatnonzero(ch["M1.valid"].ravel())
    v = ch["M1.v"].copy().ravel()
    v[m1[:4]] = -1200.0                # encodable for asd, but |v| >= 1000: the loader calls it invalid
    v[m1[4:6]] = -2000.0               # beyond asd's range
    ch["M1.v"] = v.reshape(s.shape)
    injected.update(kitti=8, asd_full=3, asd_amodal_clamped=2, asd_amodal_loader_invalid=6)
    write_sample(dataclasses.replace(s, channels=ch), samples)
    pack(samples, root / "data", shard_size="100KB")
    return {"samples": samples, "data": root / "data", "injected": injected, "root": root}


def _frame_t1(samples: dict, s):
    """Frame t+1's RGB: the next sample's (its frame is ``frame_target``), else the sample's rgb1."""
    nxt = samples.get(f"{s.sequence}/{s.camera}/{s.meta['frame_target']}")
    return s.rgb1 if nxt is None or nxt.rgb is None else nxt.rgb


def test_kitti_export_round_trip(data, tmp_path):
    r = export(data["data"], tmp_path / "k", "kitti")
    assert r.counts["samples"] == 4 and r.counts["images"] == 8 and r.counts["placeholder_images"] == 0
    assert r.counts["occ_clamped"] == data["injected"]["kitti"]
    assert json.loads((tmp_path / "k" / REPORT).read_text())["counts"] == r.counts
    samples = {s.key: s for s in iter_samples(data["samples"])}
    index = json.loads((tmp_path / "k" / INDEX).read_text())
    assert index == {f"{n:06d}": key for n, key in enumerate(sorted(samples))}
    train = tmp_path / "k" / "training"
    assert sorted(p.name for p in train.iterdir()) == ["flow_noc", "flow_occ", "image_2"]
    assert sorted(p.name for p in (train / "image_2").iterdir()) == [f"{n:06d}_{t}.png" for n in range(4)
                                                                      for t in (10, 11)]
    for n, key in index.items():
        s = samples[key]
        assert np.array_equal(read_png(train / "image_2" / f"{n}_10.png"), s.rgb)
        assert np.array_equal(read_png(train / "image_2" / f"{n}_11.png"), _frame_t1(samples, s))
        flow, valid = read_kitti_flow(train / "flow_occ" / f"{n}_10.png")
        assert np.array_equal(valid, s.channels["full.valid"] > 0)
        ref = np.clip(s.flow("full"), -512, 511.984375)
        assert np.abs(flow[valid] - ref[valid]).max() <= 1 / 128 + 1e-5
        _, noc = read_kitti_flow(train / "flow_noc" / f"{n}_10.png")
        assert np.array_equal(noc, s.channels["full.noc"] > 0)
    n_noc = sum(int(((s.channels["full.noc"] > 0) & (np.abs(s.flow("full")) > 511.99).any(-1)).sum())
                for s in samples.values())
    assert r.counts["noc_clamped"] == n_noc
    assert "training/image_2" in r.line() and "0 placeholder images" in r.line()


def test_sintel_export_round_trip(data, tmp_path):
    r = export(data["data"], tmp_path / "s", "sintel")
    c = r.counts
    assert (c["samples"], c["sequences"], c["images"], c["placeholder_images"], c["clamped"]) == (4, 2, 6, 0, 0)
    samples = {s.key: s for s in iter_samples(data["samples"])}
    index = json.loads((tmp_path / "s" / INDEX).read_text())
    assert index == {"analytic_0000_back/frame_0001": "analytic_0000/back/000000",
                     "analytic_0000_back/frame_0002": "analytic_0000/back/000001",
                     "analytic_0000_front/frame_0001": "analytic_0000/front/000000",
                     "analytic_0000_front/frame_0002": "analytic_0000/front/000001"}
    train = tmp_path / "s" / "training"
    assert sorted(p.name for p in train.iterdir()) == ["clean", "flow", "invalid", "occlusions"]
    for scene in ("analytic_0000_back", "analytic_0000_front"):
        assert sorted(p.name for p in (train / "clean" / scene).iterdir()) == [f"frame_{k:04d}.png" for k in (1, 2, 3)]
        for d, ext in (("flow", "flo"), ("occlusions", "png"), ("invalid", "png")):
            assert sorted(p.name for p in (train / d / scene).iterdir()) == [f"frame_{k:04d}.{ext}" for k in (1, 2)]
    occluded = invalid = 0
    for name, key in index.items():
        s = samples[key]
        valid, noc = s.channels["full.valid"] > 0, s.channels["full.noc"] > 0
        scene, frame = name.split("/")
        k = int(frame.split("_")[1])
        assert np.array_equal(read_png(train / "clean" / scene / f"{frame}.png"), s.rgb)
        assert np.array_equal(read_png(train / "clean" / scene / f"frame_{k + 1:04d}.png"), _frame_t1(samples, s))
        flow, ok = read_flo(train / "flow" / scene / f"{frame}.flo")
        assert np.array_equal(ok, valid) and np.array_equal(flow[ok], s.flow("full")[ok])      # exact
        raw = np.fromfile(train / "flow" / scene / f"{frame}.flo", "<f4")[3:].reshape(s.shape + (2,))
        assert (raw[~valid] == np.float32(1e10)).all()
        occ = read_png(train / "occlusions" / scene / f"{frame}.png", flags="unchanged")
        inv = read_png(train / "invalid" / scene / f"{frame}.png", flags="unchanged")
        assert occ.dtype == inv.dtype == np.uint8 and occ.shape == inv.shape == s.shape
        assert set(np.unique(occ)) <= {0, 255} and set(np.unique(inv)) <= {0, 255}
        assert np.array_equal(occ == 255, valid & ~noc) and np.array_equal(inv == 255, ~valid)
        occluded += int((valid & ~noc).sum())
        invalid += int((~valid).sum())
    assert 0 < occluded == c["occluded_pixels"] and 0 < invalid == c["invalid_pixels"]
    assert "1e10" in r.line() and "2 scenes" in r.line()


def test_flo_export_round_trip(data, tmp_path):
    r = export(data["samples"], tmp_path / "f", "flo")
    assert r.counts["samples"] == 4 and r.counts["clamped"] == 0
    for s in iter_samples(data["samples"]):
        flow, valid = read_flo(tmp_path / "f" / f"{s.sequence}_{s.camera}_{s.frame}.flo")
        assert np.array_equal(valid, s.channels["full.valid"] > 0)
        assert np.array_equal(flow, s.flow("full"))           # float32: exact
    assert "1e10" in r.line()


def test_export_from_shards_equals_export_from_directory(data, tmp_path):
    export(data["samples"], tmp_path / "a", "asd")
    export(data["data"], tmp_path / "b", "asd")
    fa = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    fb = sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file())
    assert fa == fb and len(fa) > 30
    assert all((tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes() for f in fa)


def test_export_refuses_and_leaves_nothing(data, tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(InputError, match="not empty"):
        export(data["data"], tmp_path / "full", "kitti")
    plain = data["root"] / "plain"
    if not plain.exists():
        make_samples(plain, "forward")                        # no RGB
    with pytest.raises(InputError, match="no RGB"):
        export(plain, tmp_path / "asd", "asd")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full"]     # no partial export, no temp dir
    for fmt in ("kitti", "sintel"):
        with pytest.raises(InputError, match="analytic_0000/back/000000: no RGB frame") as e:
            export(plain, tmp_path / fmt, fmt)
        assert e.value.suggestion.param == "missing_rgb"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full"]     # no partial export, no temp dir
    r = export(plain, tmp_path / "asd", "asd", missing_rgb="grey")
    assert r.counts["placeholder_images"] == 6 and r.counts["images"] == 0     # 3 frames x 2 cameras
    r = export(plain, tmp_path / "kitti", "kitti", missing_rgb="grey")
    assert r.counts["placeholder_images"] == 8 and r.counts["images"] == 0     # 2 per sample
    grey = read_png(tmp_path / "kitti" / "training" / "image_2" / "000003_11.png")
    assert grey.shape == (72, 96, 3) and (grey == 128).all()
    r = export(plain, tmp_path / "sintel", "sintel", missing_rgb="grey")
    assert r.counts["placeholder_images"] == 6 and r.counts["images"] == 0     # 3 frames x 2 cameras
    assert main(["export", str(data["data"]), "--format", "png", "--out", str(tmp_path / "z")]) == 2
    with pytest.raises(ValueError, match="missing_rgb"):
        export(plain, tmp_path / "z", "kitti", missing_rgb="black")


# ------------------------------------------------------------------ the authors' loader, mirrored
# Path templates as in AmSynthDrive (core/datasets.py); kept here on purpose, not imported.
T_IMG = "full/images/{camera}/{sequence}/{camera}_full_{frame}_rgb.jpg"
T_FLOW_FULL = "full/flow/{camera}/{sequence}/{camera}_full_{frame}_flow.png"
T_FLOW_EMPTY = "empty/flow/{camera}/{sequence}/{camera}_empty_{frame}_flow.png"
T_AMFLOW = "full/amodal_optical_flow/{camera}/{sequence}/{frame}/{camera}_full_{frame}_amflow.json"
T_SSEG_FULL = "full/semantic_seg/{camera}/{sequence}/{camera}_full_{frame}_seg.png"
T_SSEG_EMPTY = "empty/semantic_seg/{camera}/{sequence}/{camera}_empty_{frame}_seg.png"
T_AMSSEG = "full/amodal_semantic_seg_for_flow/{camera}/{sequence}/{frame}/{camera}_full_{frame}_amsemseg.json"
LABEL_IDS = range(37)                     # keys of ID_MAP_FULL / ID_MAP_AMODAL (core/utils/labels.py)
AMODAL_IDS = {24: 1, 25: 2, 26: 3, 27: 4, 28: 5, 29: 6, 30: 7, 31: 8, 32: 9, 33: 10}


def _parse_amflow(path: str) -> dict:
    """What ``parse.parse(PATH_AMFLOW, path)`` returns: repeated fields must match the same text."""
    m = re.fullmatch(r"full/amodal_optical_flow/(?P<camera>.+?)/(?P<sequence>.+?)/(?P<frame>.+?)/"
                     r"(?P=camera)_full_(?P=frame)_amflow\.json", path)
    assert m, path
    return m.groupdict()


def _read_flow_kitti_like_authors(path: str):
    """frame_utils.readFlowKITTI: OpenCV ANYDEPTH|COLOR, BGR -> RGB, linear map of 0..65535."""
    flow = cv2.imread(path, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_COLOR)
    flow = flow[:, :, ::-1].astype(np.float32)
    flow, valid = flow[:, :, :2], flow[:, :, 2]
    return (flow / np.iinfo(np.uint16).max) * (695 - -1687) + -1687, valid


def _semantic_like_authors(path: str, amodal: bool):
    s = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    table = {i: (AMODAL_IDS.get(i, 0) if amodal else i) for i in LABEL_IDS}
    return np.vectorize(table.__getitem__)(s)           # KeyError for an id outside the table


def load_like_authors(root: Path, split_cfg: Path, cameras, split="train"):
    """AmSynthDrive.__init__ + FlowDataset.__getitem__ (amodal=True), without torch and augmentation."""
    sequences = json.loads(split_cfg.read_text())[split]
    paths = set()
    for camera, sequence, frame in itertools.product(cameras, sequences, ["*"]):
        paths |= set(glob(str(root / T_AMFLOW.format(camera=camera, sequence=sequence, frame=frame))))
    items = []
    for path in sorted(Path(p).relative_to(root) for p in paths):
        attr = _parse_amflow(str(path))
        frame1 = attr["frame"]
        frame2 = str(int(frame1, 10) + 1).zfill(4)
        img1 = root / T_IMG.format_map({**attr, "frame": frame1})
        img2 = root / T_IMG.format_map({**attr, "frame": frame2})
        full, empty = root / T_FLOW_FULL.format_map(attr), root / T_FLOW_EMPTY.format_map(attr)
        sseg_full, sseg_empty = root / T_SSEG_FULL.format_map(attr), root / T_SSEG_EMPTY.format_map(attr)
        amsseg_info = root / T_AMSSEG.format_map(attr)
        am_flow_info = json.loads((root / path).read_text())
        am_sseg_info = json.loads(amsseg_info.read_text())
        amflow = sorted((k, v["file_name"]) for k, v in am_flow_info["flow"].items())
        paths_amflow = [(root / path).parent / f for _, f in amflow]
        amsseg = sorted((k, v["file_name"]) for k, v in am_sseg_info["seg"].items())
        paths_amsseg = [amsseg_info.parent / f for _, f in amsseg]
        for p in [img1, img2, full, empty, sseg_full, sseg_empty, *paths_amflow, *paths_amsseg]:
            assert p.exists(), p
        flows = [_read_flow_kitti_like_authors(str(p)) for p in [full, empty, *paths_amflow]]
        flow, bvalid = zip(*flows)
        sseg = [_semantic_like_authors(str(p), False) for p in (sseg_full, sseg_empty)] + \
               [_semantic_like_authors(str(p), True) for p in paths_amsseg]
        valid = [(np.abs(f[..., 0]) < 1000) & (np.abs(f[..., 1]) < 1000) for f in flow]
        items.append({"attr": attr, "img1": np.array(Image.open(img1)).astype(np.uint8)[..., :3],
                      "img2": np.array(Image.open(img2)).astype(np.uint8)[..., :3],
                      "flow": list(flow), "mask": list(bvalid), "valid": valid, "sseg": sseg})
    return items


def test_asd_export_reads_with_the_authors_loader(data, tmp_path):
    out = tmp_path / "asd"
    r = export(data["data"], out, "asd", split="train")
    inj = data["injected"]
    assert r.counts["full_clamped"] == inj["asd_full"]
    assert r.counts["amodal_clamped"] == inj["asd_amodal_clamped"]
    assert r.counts["amodal_loader_invalid"] == inj["asd_amodal_loader_invalid"]
    assert r.counts["M0_clamped"] == 0 and r.counts["unmapped_classes"] == []
    items = load_like_authors(out, out / "amsynthdrive.json", ["front", "back"])
    samples = {s.key: s for s in iter_samples(data["samples"])}
    assert len(items) == len(samples) == 4
    assert load_like_authors(out, out / "amsynthdrive.json", ["front"], "val") == []
    tol = ASD_STEP / 2 + 1e-3
    compared = 0
    for it in items:
        a = it["attr"]
        s = samples[f"{a['sequence']}/{a['camera']}/{int(a['frame']):06d}"]
        ch = s.channels
        assert len(it["flow"]) == 2 + len(s.levels) - 1
        layers = [("full", ch["full.valid"] > 0), ("M0", ch["M0.valid"] > 0)] + \
                 [(f"M{n}", ch[f"M{n}.valid"] > 0) for n in s.levels[1:]]
        for i, (name, ok) in enumerate(layers):
            ref = s.flow(name).astype(np.float64)
            in_range = ok & (np.abs(ref) < 695).all(-1)
            assert np.abs(it["flow"][i][in_range] - ref[in_range]).max(initial=0) <= tol, name
            compared += int(in_range.sum())
            loader_ok = ok & (ref > -1000).all(-1) & (ref < 1000).all(-1)
            assert np.array_equal(it["valid"][i], loader_ok), name
            if i >= 2:
                assert np.array_equal(it["mask"][i] > 0, ch[f"{name}.mask"] > 0)   # B = amodal mask
                classes = it["sseg"][i][ch[f"{name}.mask"] > 0]
                assert set(np.unique(classes).tolist()) <= set(range(1, 6))    # person..bus, amodal ids
            elif i == 0:
                assert np.array_equal(it["mask"][0] > 0, ok)
        vis = ch["full.instance"] > 0
        assert set(np.unique(it["sseg"][0][vis]).tolist()) <= {24, 25, 26, 27, 28}
        assert (it["sseg"][1] == 0).all()                                       # every pixel has a surface
        assert np.abs(it["img1"].astype(int) - s.rgb.astype(int)).mean() < 3    # JPEG of frame t
        nxt = samples.get(f"{s.sequence}/{s.camera}/{int(s.frame) + 1:06d}")
        ref1 = nxt.rgb if nxt is not None else s.rgb1
        assert np.abs(it["img2"].astype(int) - ref1.astype(int)).mean() < 3    # frame t+1
    assert compared > 4 * 96 * 72


def test_cli_export_and_show(data, tmp_path, capsys):
    assert main(["export", str(data["data"]), "--format", "kitti", "--out", str(tmp_path / "k")]) == 0
    assert "8 occ" in capsys.readouterr().out
    shutil.rmtree(tmp_path / "k")
    assert main(["export", str(data["data"]), "--format", "sintel", "--out", str(tmp_path / "s")]) == 0
    assert "export sintel: 4 samples" in capsys.readouterr().out
    assert (tmp_path / "s" / "training" / "clean" / "analytic_0000_front" / "frame_0003.png").is_file()
    plain = data["root"] / "plain"
    if not plain.exists():
        make_samples(plain, "forward")                        # no RGB
    assert main(["export", str(plain), "--format", "kitti", "--out", str(tmp_path / "k")]) == 2
    assert "--missing-rgb grey" in capsys.readouterr().err
    assert main(["export", str(plain), "--format", "kitti", "--out", str(tmp_path / "k"), "--missing-rgb", "grey"]) == 0
    assert "8 placeholder images" in capsys.readouterr().out
    assert main(["export", str(data["samples"]), "--format", "asd", "--out", str(tmp_path / "a"),
                 "--split", "val"]) == 0
    assert json.loads((tmp_path / "a" / "amsynthdrive.json").read_text())["val"] == ["analytic_0000"]


def test_keys_that_flatten_to_one_file_name_are_refused(data, tmp_path):
    s = next(iter(iter_samples(data["samples"])))
    for seq, cam in (("a_b", "c"), ("a", "b_c")):
        meta = {**s.meta, "sequence": seq, "camera": cam}
        write_sample(dataclasses.replace(s, sequence=seq, camera=cam, meta=meta), tmp_path / "samples")
    with pytest.raises(InputError, match="both become the file name 'a_b_c_000000'"):
        export(tmp_path / "samples", tmp_path / "flo", "flo")
    with pytest.raises(InputError, match="both become the Sintel scene 'a_b_c'"):
        export(tmp_path / "samples", tmp_path / "sintel", "sintel", missing_rgb="grey")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["samples"]
    export(tmp_path / "samples", tmp_path / "kitti", "kitti", missing_rgb="grey")         # numbered: no clash
    assert sorted(json.loads((tmp_path / "kitti" / INDEX).read_text()).values()) == ["a/b_c/000000", "a_b/c/000000"]


# ------------------------------------------------------------------ frames t and t+1 across sequences and gaps
def _drop(root: Path, key: str) -> None:
    for p in (root / key).parent.glob(f"{Path(key).name}.*"):
        p.unlink()


@pytest.fixture(scope="module")
def streets(tmp_path_factory):
    """Two sequences x two cameras x four forward samples (five frames), with RGB; and two copies
    with a gap (street_b/front/000002 removed): ``gap_rgb1`` where the sample before the gap has
    its frame t+1 as rgb1 (as a sequence end has), ``gap_bare`` where it has none."""
    root = tmp_path_factory.mktemp("streets")
    for name in ("full", "gap_rgb1", "gap_bare"):
        for seq in ("street_a", "street_b"):
            run_capture(AnalyticCapture(random_street(1, 48, 36, 5, n_objects=3, sequence=seq), seed=0),
                        root / name)
    _drop(root / "gap_rgb1", "street_b/front/000002")
    for name in ("full", "gap_rgb1", "gap_bare"):
        add_rgb(root / name)
    _drop(root / "gap_bare", "street_b/front/000002")
    return root


def test_frame_t1_pairs_within_each_sequence_and_camera(streets, tmp_path):
    samples = {s.key: s for s in iter_samples(streets / "full")}
    assert len(samples) == 16
    r = export(streets / "full", tmp_path / "k", "kitti")
    assert r.counts["images"] == 32 and r.counts["placeholder_images"] == 0
    index = json.loads((tmp_path / "k" / INDEX).read_text())
    assert list(index.values()) == sorted(samples)
    img = tmp_path / "k" / "training" / "image_2"
    for n, key in index.items():
        s = samples[key]
        assert np.array_equal(read_png(img / f"{n}_10.png"), s.rgb)
        t1 = read_png(img / f"{n}_11.png")
        assert np.array_equal(t1, _frame_t1(samples, s))
        if s.frame == "000003":                                        # sequence end: rgb1
            assert s.rgb1 is not None and np.array_equal(t1, s.rgb1)
        else:                                                          # the next sample's frame t
            assert np.array_equal(read_png(img / f"{int(n) + 1:06d}_10.png"), t1)
    r = export(streets / "full", tmp_path / "s", "sintel")
    assert r.counts["sequences"] == 4 and r.counts["images"] == 20        # 4 scenes x 5 frames
    clean = tmp_path / "s" / "training" / "clean"
    assert sorted(p.name for p in clean.iterdir()) == ["street_a_back", "street_a_front", "street_b_back",
                                                       "street_b_front"]
    index = json.loads((tmp_path / "s" / INDEX).read_text())
    for name, key in index.items():
        s = samples[key]
        scene, frame = name.split("/")
        assert scene == f"{s.sequence}_{s.camera}" and int(frame[6:]) == int(s.frame) + 1
        assert np.array_equal(read_png(clean / scene / f"{frame}.png"), s.rgb)
    for scene in ("street_a_front", "street_b_back"):
        last = samples[f"{scene.replace('_front', '/front').replace('_back', '/back')}/000003"]
        assert np.array_equal(read_png(clean / scene / "frame_0005.png"), last.rgb1)


def test_a_gap_takes_frame_t1_from_rgb1_in_kitti_and_is_refused_by_sintel(streets, tmp_path):
    before = "street_b/front/000001"
    for name in ("gap_rgb1", "gap_bare"):
        samples = {s.key: s for s in iter_samples(streets / name)}
        assert len(samples) == 15 and "street_b/front/000002" not in samples
        with pytest.raises(InputError, match="frame 000003 does not follow frame 000001 .* without gaps") as e:
            export(streets / name, tmp_path / f"s_{name}", "sintel")
        assert e.value.path == "street_b/front/000003"
        assert not (tmp_path / f"s_{name}").exists()
    samples = {s.key: s for s in iter_samples(streets / "gap_rgb1")}
    r = export(streets / "gap_rgb1", tmp_path / "k", "kitti")
    assert r.counts["samples"] == 15 and r.counts["placeholder_images"] == 0
    n = {key: n for n, key in json.loads((tmp_path / "k" / INDEX).read_text()).items()}
    img = tmp_path / "k" / "training" / "image_2"
    assert np.array_equal(read_png(img / f"{n[before]}_11.png"), samples[before].rgb1)
    assert not np.array_equal(samples[before].rgb1, samples["street_b/front/000003"].rgb)
    with pytest.raises(InputError, match=f"{before} \\(frame t\\+1\\): no RGB frame"):
        export(streets / "gap_bare", tmp_path / "k2", "kitti")
    assert not (tmp_path / "k2").exists()
    r = export(streets / "gap_bare", tmp_path / "k2", "kitti", missing_rgb="grey")
    assert r.counts["placeholder_images"] == 1 and r.counts["images"] == 29
    assert (read_png(tmp_path / "k2" / "training" / "image_2" / f"{n[before]}_11.png") == 128).all()


def test_asd_flow_png_reader_round_trip(tmp_path):
    """``asd.read_flow_png`` and ``asd.loader_valid`` read back what ``asd.encode`` writes."""
    import cv2
    from asdflow_gt.dataset import asd
    flow = np.zeros((4, 5, 2), np.float32)
    flow[..., 0] = np.linspace(-1600, 690, 20).reshape(4, 5)
    flow[..., 1] = 3.25
    valid = np.ones((4, 5), bool)
    valid[0, 0] = False
    rgb, counts = asd.encode(flow, valid)
    p = tmp_path / "f.png"
    cv2.imwrite(str(p), rgb[..., ::-1])
    back, b = asd.read_flow_png(p)
    step = (asd.MAX_FLOW - asd.MIN_FLOW) / 65535
    assert np.abs(back[valid] - flow[valid]).max() <= step / 2 + 1e-3
    assert (b == valid).all()
    ok = asd.loader_valid(back)
    assert not ok[0, 0] and ok[valid & (np.abs(flow[..., 0]) < 1000)].all()
    assert counts["loader_invalid"] == int((valid & (np.abs(flow[..., 0]) >= 1000)).sum())
    with pytest.raises(Exception, match="not a 16-bit flow PNG"):
        bad = tmp_path / "b.png"
        cv2.imwrite(str(bad), np.zeros((2, 2, 3), np.uint8))
        asd.read_flow_png(bad)
