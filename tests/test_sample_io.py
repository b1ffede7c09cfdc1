"""Sample write/read round trip, atomic writes, determinism, capture round trip."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from asdflow_gt.capture import DirectoryCapture, write_capture
from asdflow_gt.flow import compute_sample
from asdflow_gt.pipeline import run_capture
from asdflow_gt.sample import find_samples, read_sample, write_sample


def digest_tree(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_write_read_round_trip(tmp_path, small_capture):
    s = compute_sample(small_capture, "000000", "000001", "front")
    before = {k: a.copy() for k, a in s.channels.items()}
    paths = write_sample(s, tmp_path)
    assert all(np.array_equal(before[k], a) for k, a in s.channels.items())   # the writer copies nothing, changes nothing
    assert paths["flow"].name == "000000.flow.exr" and paths["meta"].name == "000000.meta.json"
    r = read_sample(paths["flow"])
    assert r.key == s.key == "analytic_0000/front/000000"
    assert r.levels == s.levels and r.meta == json.loads(json.dumps(s.meta))
    assert sorted(r.channels) == sorted(s.channels)
    for k, a in s.channels.items():
        assert r.channels[k].dtype == a.dtype
        np.testing.assert_array_equal(r.channels[k], a)
    assert not [p for p in tmp_path.rglob("*tmp*")]


def test_backward_sample_has_its_own_suffix(tmp_path, small_capture):
    s = compute_sample(small_capture, "000001", "000000", "front", direction="backward")
    paths = write_sample(s, tmp_path)
    assert paths["flow"].name == "000001.backward.flow.exr"
    r = read_sample(paths["flow"])
    assert r.direction == "backward" and r.meta["frame_target"] == "000000"
    assert find_samples(tmp_path) == [] and find_samples(tmp_path, "backward") == [paths["flow"]]
    stem = read_sample(str(paths["flow"])[: -len(".flow.exr")])        # the path without its suffixes
    assert stem.direction == "backward" and stem.meta["direction"] == "backward"


def test_meta_that_disagrees_with_its_file_is_an_error(tmp_path, small_capture):
    """The readers refuse a meta.json whose key, direction, format or image size is not the
    file's (the sample would carry a wrong key or direction into every reader)."""
    from asdflow_gt.errors import InputError
    s = compute_sample(small_capture, "000000", "000001", "front")
    meta_path = write_sample(s, tmp_path)["meta"]
    good = json.loads(meta_path.read_text())
    for edit, needle in (({"frame": "000001"}, "meta says frame '000001', stored as frame '000000'"),
                         ({"direction": "backward"}, "meta direction 'backward' but stored as forward sample"),
                         ({"format": "asdflow-sample/9"}, "key 'format': expected 'asdflow-sample/1', got 'asdflow-sample/9'"),
                         ({"image_size": [10, 10]}, "meta image_size [10, 10] but the channels are 96x72")):
        meta_path.write_text(json.dumps({**good, **edit}))
        with pytest.raises(InputError) as e:
            read_sample(meta_path)
        assert e.value.path == str(meta_path) and needle in e.value.message, e.value.message
    from asdflow_gt.dataset import iter_samples
    meta_path.write_text(json.dumps({**good, "camera": "back"}))     # read as a data set: the whole key
    with pytest.raises(InputError, match="meta says 'analytic_0000/back/000000', stored under key "
                                         "'analytic_0000/front/000000'"):
        list(iter_samples(tmp_path))


def test_sample_layers_and_identity(tmp_path, small_capture):
    s = compute_sample(small_capture, "000000", "000001", "front")
    assert set(s.layer("M1")) >= {"u", "v", "mask", "valid", "visible", "instance", "class"}
    for absent in ("M7", "m1", "bogus", 7):
        with pytest.raises(KeyError, match="has no layer"):
            s.layer(absent)
    level = s.levels[-1]                                  # level numbers name the same layers
    assert s.layer(level).keys() == s.layer(f"M{level}").keys()
    assert np.array_equal(s.flow(level), s.flow(f"M{level}"))
    with pytest.raises(TypeError, match="a layer is a name"):
        s.layer(None)
    r1 = read_sample(write_sample(s, tmp_path)["flow"])
    r2 = read_sample(tmp_path / f"{s.key}.flow.exr")
    assert r1 == r1 and r1 != r2 and len({r1, r2}) == 2                 # by identity: no array comparison error


def test_count_samples_checks_the_folder_as_the_readers_do(tmp_path, small_capture):
    from asdflow_gt.dataset import count_samples, iter_samples
    from asdflow_gt.errors import InputError
    run_capture(small_capture, tmp_path / "s")
    assert count_samples(tmp_path / "s") == len(list(iter_samples(tmp_path / "s"))) == 4
    for sub in (tmp_path / "s" / "analytic_0000", tmp_path / "s" / "analytic_0000" / "front"):
        with pytest.raises(InputError, match="must lie at"):
            count_samples(sub)
        with pytest.raises(InputError, match="must lie at"):
            list(iter_samples(sub))


def test_backward_flow_inverts_forward_on_noc_pixels(small_capture):
    fw = compute_sample(small_capture, "000000", "000001", "front")
    bw = compute_sample(small_capture, "000001", "000000", "front", direction="backward")
    noc = fw.channels["full.noc"] > 0
    v, u = np.nonzero(noc)
    fu, fv = fw.channels["full.u"][noc], fw.channels["full.v"][noc]
    x1, y1 = np.rint(u + fu).astype(int), np.rint(v + fv).astype(int)
    ok = (x1 >= 0) & (x1 < 96) & (y1 >= 0) & (y1 < 72)
    # a pixel near an integer landing point: backward flow there returns close to the start
    near = ok & (np.abs(u + fu - x1) < 0.05) & (np.abs(v + fv - y1) < 0.05)
    assert near.sum() > 20
    back_u = bw.channels["full.u"][y1[near], x1[near]]
    assert np.median(np.abs(fu[near] + back_u)) < 0.2


def test_failed_write_leaves_nothing(tmp_path, small_capture, monkeypatch):
    s = compute_sample(small_capture, "000000", "000001", "front")
    import io

    from asdflow_gt.io import files
    real = files._open_temporary

    class Full(io.BytesIO):
        def write(self, data):
            raise OSError("disk full")

    def open_temporary(tmp, target):      # the disk fills up at meta.json (its temporary name), the last file written
        if ".meta." in tmp.name and tmp.name.endswith(".json"):
            real(tmp, target).close()
            return Full()
        return real(tmp, target)
    monkeypatch.setattr(files, "_open_temporary", open_temporary)
    with pytest.raises(OSError, match="disk full"):
        write_sample(s, tmp_path)
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


def test_same_input_gives_byte_identical_samples(tmp_path, small_capture):
    run_capture(small_capture, tmp_path / "a", direction="both")
    run_capture(small_capture, tmp_path / "b", direction="both")
    a, b = digest_tree(tmp_path / "a"), digest_tree(tmp_path / "b")
    assert len(a) == 16 and a == b


def test_capture_round_trip_gives_identical_samples(tmp_path, small_capture, capture_dir):
    run_capture(small_capture, tmp_path / "mem")
    run_capture(DirectoryCapture(capture_dir), tmp_path / "disk")
    assert digest_tree(tmp_path / "mem") == digest_tree(tmp_path / "disk")


def test_object_depth_is_stored_as_a_crop(capture_dir):
    import OpenEXR
    f = OpenEXR.File(str(capture_dir / "frames/000000/front/objects/10.exr"))
    (x0, y0), (x1, y1) = f.header()["dataWindow"]
    assert (x1 - x0 + 1) < 96 and (y1 - y0 + 1) < 72
    cf = DirectoryCapture(capture_dir).camera_frame("000000", "front")
    od = cf.objects[10]
    assert (od.x0, od.y0) == (x0, y0)


def test_range_depth_gives_the_same_flow_as_z(tmp_path, small_capture):
    write_capture(small_capture, tmp_path / "range", depth="range")
    cap = DirectoryCapture(tmp_path / "range")
    assert cap.info.depth == "range"
    sz = compute_sample(small_capture, "000000", "000001", "front")
    sr = compute_sample(cap, "000000", "000001", "front")
    assert sr.levels == sz.levels
    for k in sz.channels:
        if k.endswith((".u", ".v")):
            np.testing.assert_allclose(sr.channels[k], sz.channels[k], atol=2e-3)
        elif k.endswith((".depth", ".depth1")):        # z from range: float32 rounding
            np.testing.assert_allclose(sr.channels[k], sz.channels[k], rtol=1e-5, err_msg=k)
            assert ((sr.channels[k] > 0) != (sz.channels[k] > 0)).sum() <= 3, k
        else:
            assert (sr.channels[k] != sz.channels[k]).sum() <= 3, k


def test_rgb_is_written_and_last_pair_gets_rgb1(tmp_path, small_capture):
    import dataclasses
    from asdflow_gt.capture import InMemoryCapture
    cap = InMemoryCapture(small_capture.info)
    for f in small_capture.info.frames:
        cap.frame_poses[f] = small_capture.poses(f)
        for c in small_capture.info.cameras:
            cf = small_capture.camera_frame(f, c)
            rgb = np.full(cf.depth.shape + (3,), int(f) * 50, np.uint8)
            cap.frames_by_camera[(f, c)] = dataclasses.replace(cf, rgb=rgb)
    run_capture(cap, tmp_path, cameras=["front"])
    d = tmp_path / "analytic_0000" / "front"
    assert (d / "000000.rgb.png").exists() and (d / "000001.rgb.png").exists()
    assert not (d / "000000.rgb1.png").exists() and (d / "000001.rgb1.png").exists()
    s = read_sample(d / "000001.flow.exr")
    assert s.rgb[0, 0, 0] == 50 and s.rgb1[0, 0, 0] == 100


def test_exr_bytes_do_not_depend_on_threads_and_zstd_is_lossless(tmp_path, small_capture):
    import OpenEXR
    import asdflow_gt.io.exr as exr
    s = compute_sample(small_capture, "000000", "000001", "front")
    blobs = []
    exr._use_threads()
    for n in (1, 2):
        OpenEXR.set_global_thread_count(n)
        blobs.append(write_sample(s, tmp_path / f"t{n}")["flow"].read_bytes())
    exr._pool_pid = None            # the next call sets the pool up as the package does
    assert blobs[0] == blobs[1]
    z = read_sample(write_sample(s, tmp_path / "zstd", compression="zstd")["flow"])
    for k, a in s.channels.items():
        np.testing.assert_array_equal(z.channels[k], a)


def test_a_forked_child_reads_and_writes_exr_without_hanging(tmp_path, small_capture):
    """A process forked after the parent used OpenEXR's thread pool (a torch DataLoader worker)
    inherits a pool without threads: the child must not wait on it."""
    import os
    import time
    s = compute_sample(small_capture, "000000", "000001", "front")
    path = write_sample(s, tmp_path / "parent")["flow"]
    read_sample(path)                                           # the parent's pool is in use
    pid = os.fork()
    if pid == 0:                                                # the child: read and write, then leave
        try:
            back = read_sample(path)
            write_sample(back, tmp_path / "child")
            os._exit(0 if np.array_equal(back.channels["full.u"], s.channels["full.u"]) else 3)
        except BaseException:
            os._exit(4)
    deadline = time.time() + 20
    while time.time() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            assert os.WEXITSTATUS(status) == 0
            assert (tmp_path / "child").is_dir()
            return
        time.sleep(0.05)
    os.kill(pid, 9)
    os.waitpid(pid, 0)
    raise AssertionError("the forked child hung in OpenEXR")


def test_a_sample_prints_in_one_line_and_names_its_layers(small_capture):
    s = compute_sample(small_capture, "000000", "000001", "front")
    text = repr(s)
    assert "\n" not in text and len(text) < 300 and s.key in text and "levels=" in text
    with pytest.raises(KeyError, match="has no layer 'M7'; its layers are full, M0"):
        s.flow("M7")


def test_the_analytic_demo_refuses_the_town_demos_options(tmp_path, capsys):
    from asdflow_gt.demo import main
    with pytest.raises(SystemExit) as e:
        main(["--analytic", "--seed", "3", "--out", str(tmp_path / "d")])
    assert e.value.code == 2 and "--seed: not with --analytic" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def _without_depth(s):
    """The sample as written before the format had depth channels."""
    from asdflow_gt.sample import Sample
    return Sample(sequence=s.sequence, camera=s.camera, frame=s.frame, meta=s.meta, direction=s.direction,
                  rgb=s.rgb, rgb1=s.rgb1,
                  channels={k: a for k, a in s.channels.items() if not k.endswith((".depth", ".depth1"))})


@pytest.mark.parametrize("layout", ["boxed", "single"])
def test_a_sample_without_depth_channels_still_reads(tmp_path, small_capture, layout):
    """Samples written before the depth channels read, verify and load as before (no depth keys);
    with them, the readers and loaders carry both channels of every layer; half a set is refused."""
    from asdflow_gt.dataset import FlowPairs, to_record
    from asdflow_gt.dataset.verify import check_sample, check_storage
    s = compute_sample(small_capture, "000000", "000001", "front")
    assert s.has_depth and {"depth", "depth1"} <= set(s.layer("M0")) and {"depth", "depth1"} <= set(s.layer("M1"))
    for root, sample in ((tmp_path / "old", _without_depth(s)), (tmp_path / "new", s)):
        r = read_sample(write_sample(sample, root, layout=layout)["flow"])
        assert r.has_depth == sample.has_depth and sorted(r.channels) == sorted(sample.channels)
        assert all(np.array_equal(r.channels[k], a) for k, a in sample.channels.items())
        assert check_sample(r, r.key) == [] and check_storage(r) == []
        rec, item = to_record(r), FlowPairs(root, images=False, levels="fixed")[0]
        if sample.has_depth:
            assert np.array_equal(rec["full"]["depth1"], s.channels["full.depth1"])
            assert np.array_equal(rec["layers"][1]["depth"], s.channels["M1.depth"])
            assert np.array_equal(item["depth"], s.channels["full.depth"])
            assert np.array_equal(item["layer_depth1"][1], s.channels["M1.depth1"])
        else:
            assert "depth" not in rec["full"] and "depth1" not in rec["layers"][0]
            assert "depth" not in item and "layer_depth" not in item
    half = {k: a for k, a in s.channels.items() if k != "M1.depth1"}
    with pytest.raises(ValueError, match=r"missing channels \['M1.depth1'\]"):
        type(s)(sequence=s.sequence, camera=s.camera, frame=s.frame, meta=s.meta, channels=half)


def test_verify_holds_depth1_to_valid_and_depth_to_the_mask(small_capture):
    from asdflow_gt.dataset.verify import check_sample
    s = compute_sample(small_capture, "000000", "000001", "front")
    assert check_sample(s) == []
    ch = s.channels
    outside = np.argwhere(ch["M1.mask"] == 0)[0]
    invalid = np.argwhere((ch["M1.mask"] > 0) & (ch["M1.valid"] == 0))
    ch["M1.depth"][tuple(outside)] = 5.0
    ch["full.depth1"][0, 0] = -1.0
    problems = check_sample(s)
    assert any("M1.depth is nonzero at 1 pixels outside M1.mask" in p for p in problems), problems
    assert any("full.depth1 is negative" in p for p in problems), problems
    if invalid.size:
        ch["M1.depth1"][tuple(invalid[0])] = 1.0
        assert any("M1.depth1 is nonzero off M1.valid" in p for p in check_sample(s))
