"""FlowPairs: every sample of one direction, with frames t and t+1, equal to the samples; picklable;
torch's DataLoader with worker processes iterates it."""
from __future__ import annotations

import pickle
import subprocess
import sys

import numpy as np
import pytest

from asdflow_gt.dataset import DataSet, FlowPairs, pack
from asdflow_gt.errors import InputError
from asdflow_gt.sample import find_samples, read_sample


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    root = tmp_path_factory.mktemp("pairs")
    r = subprocess.run([sys.executable, "-m", "asdflow_gt.cli", "render-sequence", "--seed", "1", "--frames", "3",
                        "--resolution", "64x48", "--cameras", "front,back", "--direction", "both", "--out",
                        str(root / "samples"), "--no-pictures"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    pack(root / "samples", root / "data")
    return root


def frames_of(samples_dir):
    """(sequence, camera, frame) -> RGB, from the forward samples' rgb and rgb1."""
    out = {}
    for p in find_samples(samples_dir, "forward"):
        s = read_sample(p)
        out[(s.sequence, s.camera, s.frame)] = s.rgb
        if s.rgb1 is not None:
            out[(s.sequence, s.camera, s.meta["frame_target"])] = s.rgb1
    return out


@pytest.mark.parametrize("layout", ["samples", "data"])
@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_every_item_equals_its_sample(rendered, layout, direction):
    ds = FlowPairs(rendered / layout, direction)
    want = find_samples(rendered / "samples", direction)
    assert len(ds) == len(want) == 4                   # 2 pairs x 2 cameras, every index works
    frames = frames_of(rendered / "samples")
    for i, p in enumerate(want):
        s, item = read_sample(p, direction), ds[i]
        assert item["key"] == s.key and item["direction"] == direction
        assert np.array_equal(item["flow"], s.flow("full")) and item["flow"].dtype == np.float32
        assert np.array_equal(item["valid"], s.channels["full.valid"] > 0) and item["valid"].dtype == bool
        assert np.array_equal(item["noc"], s.channels["full.noc"] > 0)
        assert np.array_equal(item["img1"], frames[(s.sequence, s.camera, s.frame)])
        assert np.array_equal(item["img2"], frames[(s.sequence, s.camera, s.meta["frame_target"])])
        assert item["img1"].shape == s.shape + (3,) and item["img1"].dtype == np.uint8
        assert [lay["level"] for lay in item["layers"]] == s.levels
        for lay in item["layers"][1:]:
            n = lay["level"]
            assert np.array_equal(lay["flow"], s.flow(f"M{n}"))
            for f in ("mask", "valid", "visible"):
                assert np.array_equal(lay[f], s.channels[f"M{n}.{f}"] > 0), f
            assert np.array_equal(lay["instance"], s.channels[f"M{n}.instance"].astype(np.int64))
            assert np.array_equal(lay["class"], s.channels[f"M{n}.class"].astype(np.int64))
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_fixed_layers_and_pickling(rendered):
    ds = FlowPairs(rendered / "data", levels="fixed")
    item, s = ds[0], DataSet(rendered / "data").get(ds.keys[0], "forward")[0]
    assert item["layer_flow"].shape == (8,) + s.shape + (2,)
    for n in range(8):
        if n in s.levels:
            assert np.array_equal(item["layer_mask"][n], s.channels[f"M{n}.mask"] > 0)
        else:
            assert not item["layer_mask"][n].any() and not item["layer_flow"][n].any()
    again = pickle.loads(pickle.dumps(ds))
    assert all(np.array_equal(again[1][k], ds[1][k]) for k in ("flow", "img1", "img2", "layer_flow"))


def test_no_samples_of_that_direction_says_what_there_is(tmp_path, rendered):
    from asdflow_gt.pipeline import run_capture
    from asdflow_gt.analytic import default_capture
    run_capture(default_capture(48, 36, 3), tmp_path / "fw")
    with pytest.raises(InputError, match="no backward samples; it holds 4 forward sample"):
        FlowPairs(tmp_path / "fw", "backward")
    with pytest.raises(InputError, match="no RGB image of frame 000000"):
        FlowPairs(tmp_path / "fw")[0]
    assert "img1" not in FlowPairs(tmp_path / "fw", images=False)[0]


def test_torch_dataloader_with_two_workers(rendered):
    torch = pytest.importorskip("torch", reason="make test installs torch (CPU)")
    ds = FlowPairs(rendered / "data")
    loader = torch.utils.data.DataLoader(ds, batch_size=1, num_workers=2, shuffle=False)
    seen = []
    for i, batch in enumerate(loader):
        assert tuple(batch["flow"].shape) == (1,) + ds[i]["flow"].shape
        assert torch.equal(batch["img2"][0], torch.from_numpy(ds[i]["img2"]))
        assert batch["layers"][1]["mask"].dtype == torch.bool
        seen.append(batch["key"][0])
    assert seen == ds.keys


def test_torch_dataloader_batches_four_with_collate_pairs(rendered):
    """levels="list" (the default) at batch_size=4: torch's default collate cannot stack layer lists
    of different lengths; collate_pairs stacks every other field and keeps layers per item."""
    torch = pytest.importorskip("torch", reason="make test installs torch (CPU)")
    from asdflow_gt.dataset import collate_pairs
    ds = FlowPairs(rendered / "data")
    assert FlowPairs.collate is collate_pairs or FlowPairs.collate([ds[0]])["key"] == [ds.keys[0]]
    loader = torch.utils.data.DataLoader(ds, batch_size=4, num_workers=0, shuffle=False, collate_fn=collate_pairs)
    batches = list(loader)
    assert len(batches) == 1
    batch = batches[0]
    h, w = ds[0]["flow"].shape[:2]
    assert batch["key"] == ds.keys and batch["direction"] == ["forward"] * 4
    assert tuple(batch["flow"].shape) == (4, h, w, 2) and batch["flow"].dtype == torch.float32
    assert tuple(batch["img1"].shape) == (4, h, w, 3) and batch["img1"].dtype == torch.uint8
    assert batch["valid"].dtype == torch.bool and tuple(batch["noc"].shape) == (4, h, w)
    assert len(batch["layers"]) == 4
    for i in range(4):
        item = ds[i]
        assert torch.equal(batch["flow"][i], torch.from_numpy(item["flow"]))
        assert torch.equal(batch["img2"][i], torch.from_numpy(item["img2"]))
        assert [lay["level"] for lay in batch["layers"][i]] == [lay["level"] for lay in item["layers"]]
        for got, want in zip(batch["layers"][i], item["layers"]):
            assert torch.equal(got["mask"], torch.from_numpy(want["mask"])) and got["mask"].dtype == torch.bool
            assert torch.equal(got["flow"], torch.from_numpy(want["flow"]))
    fixed = FlowPairs(rendered / "data", levels="fixed")
    b = next(iter(torch.utils.data.DataLoader(fixed, batch_size=4, collate_fn=FlowPairs.collate)))
    assert tuple(b["layer_flow"].shape) == (4, 8, h, w, 2) and "layers" not in b


def test_collate_pairs_refuses_samples_of_two_sizes(rendered):
    pytest.importorskip("torch", reason="make test installs torch (CPU)")
    from asdflow_gt.dataset import collate_pairs
    ds = FlowPairs(rendered / "data", images=False)
    small = dict(ds[1], key="other/front/000000", flow=ds[1]["flow"][:10])
    with pytest.raises(InputError, match=r"different sizes in one batch: .* is 64x48, other/front/000000 is 64x10"):
        collate_pairs([ds[0], small])


def test_iter_samples_says_when_only_the_other_direction_is_there(tmp_path, caplog):
    from asdflow_gt.analytic import default_capture
    from asdflow_gt.dataset import iter_samples
    from asdflow_gt.pipeline import run_capture
    run_capture(default_capture(48, 36, 3), tmp_path / "fw")
    with caplog.at_level("WARNING"):
        assert list(iter_samples(tmp_path / "fw", "backward")) == []
    assert "no backward samples; it holds 4 forward sample(s)" in caplog.text


def test_show_draws_a_backward_sample_with_its_frames_and_writes_jpeg(rendered, tmp_path, capsys):
    import cv2

    from asdflow_gt.cli import main
    from asdflow_gt.viz import sample_panels
    key = FlowPairs(rendered / "data", "backward").keys[-1]            # the last frame: its image is an rgb1
    assert main(["show", str(rendered / "data"), key, "--direction", "backward", "--out", str(tmp_path / "b.jpg")]) == 0
    data = (tmp_path / "b.jpg").read_bytes()
    assert data[:2] == b"\xff\xd8"                                     # JPEG, as the name says
    item = FlowPairs(rendered / "data", "backward")[-1]
    s = DataSet(rendered / "data").get(key, "backward")[0]
    import dataclasses
    names = [n for n, _ in sample_panels(dataclasses.replace(s, rgb=item["img1"], rgb1=item["img2"]))]
    assert names[:2] == ["frame t+1", "frame t"]
    assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) is not None


@pytest.mark.slow
def test_render_sequence_max_flow_reaches_its_pictures(tmp_path):
    r = subprocess.run([sys.executable, "-m", "asdflow_gt.cli", "render-sequence", "--seed", "1", "--frames", "2",
                        "--resolution", "64x48", "--cameras", "front", "--out", str(tmp_path), "--max-flow", "2.5"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    pictures = list((tmp_path / "town_0001" / "pictures").glob("front_*_flow.png"))
    assert len(pictures) == 1
    # the picture is the sample drawn on the shared scale 2.5 px, not on its own
    from asdflow_gt.io.files import read_png
    from asdflow_gt.viz import sample_picture
    sample = read_sample(tmp_path / "town_0001" / "front" / "000000.flow.exr")
    drawn = read_png(pictures[0])
    assert np.array_equal(drawn, sample_picture(sample, max_flow=2.5))
    assert not np.array_equal(drawn, sample_picture(sample))
    r = subprocess.run([sys.executable, "-m", "asdflow_gt.cli", "render-sequence", "--seed", "1", "--frames", "2",
                        "--resolution", "64x48", "--out", str(tmp_path / "x"), "--max-flow", "-3"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--max-flow" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_show_draws_a_forward_sample_mid_sequence_with_frame_t_plus_1(rendered, tmp_path, monkeypatch):
    """Frame t+1 of a forward sample that is not the last is the next key's rgb.png, as FlowPairs
    and the exports pair them."""
    import asdflow_gt.cli.show as show_cli
    from asdflow_gt.cli import main
    from asdflow_gt.viz import write_picture
    pairs = FlowPairs(rendered / "data", "forward")
    key = pairs.keys[0]
    assert DataSet(rendered / "data").get(key, "forward")[0].rgb1 is None      # not stored with the sample
    drawn = []
    monkeypatch.setattr(show_cli, "write_picture", lambda s, out, **kw: (drawn.append(s), write_picture(s, out, **kw))[1])
    assert main(["show", str(rendered / "data"), key, "--out", str(tmp_path / "f.png")]) == 0
    item = pairs[0]
    assert np.array_equal(drawn[0].rgb, item["img1"]) and np.array_equal(drawn[0].rgb1, item["img2"])
