"""asdflow_gt.stats and ``asdflow-gt stats``: hand-built flows with known histograms, real KITTI files,
merge = single pass, distances on hand-computed cases, CLI errors."""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.stats

from asdflow_gt import stats
from asdflow_gt.analytic import default_capture
from asdflow_gt.cli import main
from asdflow_gt.io import json_bytes
from asdflow_gt.dataset import iter_samples
from asdflow_gt.pipeline import run_capture

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
KITTI15 = SHARED / "external" / "kitti" / "KittiSceneFlow_kitti2015" / "training"
KITTI15_VALID = {"000002_10.png": 0.2157, "000003_10.png": 0.2031, "000007_10.png": 0.2348}


def kitti15():
    if not (KITTI15 / "flow_occ").is_dir():
        pytest.skip(f"{KITTI15 / 'flow_occ'} is absent (the shared folder beside the repository holds the KITTI files)")
    return KITTI15


@pytest.fixture(scope="module")
def samples_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("stats") / "samples"
    summary = run_capture(default_capture(96, 72, 3), out)
    return out, summary


@pytest.fixture(scope="module")
def samples(samples_dir):
    return list(iter_samples(samples_dir[0]))


def one(u, v, valid=None) -> stats.FlowStats:
    u = np.asarray(u, np.float32)
    f = stats.FlowStats()
    f.add(u, np.asarray(v, np.float32), np.ones(u.shape, bool) if valid is None else valid)
    return f


def only_bin(h: stats.Histogram) -> int:
    nz = np.nonzero(h.cells)[0]
    assert len(nz) == 1, f"expected one bin, got cells {nz.tolist()}"
    return int(nz[0]) - 1          # index into counts (cells[0] is 'below')


# ------------------------------------------------------------------------------------ bins

def test_bins_are_centred_where_the_docstring_says():
    d = stats.DIRECTION_BINS
    assert d.n == 72 and np.isclose(d.edges[-1] - d.edges[0], 2 * math.pi)
    assert np.isclose(d.centres[36], 0.0) and np.isclose(d.centres[0], -math.pi)
    x = stats.DUDX_BINS
    assert x.n == 513 and x.centres[256] == 0.0 and x.centres[256 + 19] == 19 / 64
    assert x.edges[0] == -256.5 / 64 and x.edges[-1] == 256.5 / 64
    m = stats.MAGNITUDE_BINS
    assert m.edges[0] == 0.0 and m.edges[-1] == 512.0 and m.n == 1024



def test_bins_count_values_per_cell():
    x = stats.DUDX_BINS
    c = x.count([-5.0, 0.0, 0.0, 19 / 64, 5.0, 5.0])
    assert c.shape == (x.n + 2,) and c.dtype == np.int64
    assert (c[0], c[1 + 256], c[1 + 256 + 19], c[-1], c.sum()) == (1, 2, 1, 2, 6)
    d = stats.DIRECTION_BINS                       # circular: wrapped, never below or above
    c = d.count([math.pi, -math.pi, 3 * math.pi])
    assert c[0] == c[-1] == 0 and c[1] == 3


def test_stats_json_bytes_are_pinned():
    """The stats.json document of a hand-built accumulator, byte for byte (distances rounded: they
    go through np.log, whose last bit may differ between CPUs). A change here changes every
    stats.json ever written: update the digest only for a deliberate format change."""
    i, j = np.mgrid[0:12, 0:16]
    acc = stats.StatsAccumulator()
    for k in range(2):
        u = (((i * 7 + j * 3 + k) % 23) - 11) / 8.0
        v = (((i * 5 + j * 11 + 3 * k) % 19) - 6) / 16.0
        acc.flow["full"].add(u, v, (i + j + k) % 5 != 0)
        acc.add_kitti(np.dstack([v * 40, u]), (i * j + k) % 3 != 0)
    doc = stats.report(acc, data="d", kitti="k", kitti_files=["a.png"], direction="forward")
    assert doc["distances_to_kitti"]["full"]["dudx"]["js"] == pytest.approx(math.log(2))
    doc["distances_to_kitti"] = {s: {h: d and {k: round(x, 9) for k, x in d.items()} for h, d in hs.items()}
                                 for s, hs in doc["distances_to_kitti"].items()}
    digest = hashlib.sha256(json_bytes(doc, inline_number_lists=True)).hexdigest()
    assert digest == "28f3fd75a3a1afb9773b40135846b5873e7647c6c3812cc166f2da9f3ac99850"


# ------------------------------------------------------------------------------------ hand-built flows

def test_constant_flow_falls_in_one_bin_of_each_histogram():
    h, w = 7, 9
    f = one(np.full((h, w), 3.0), np.full((h, w), -3.0))
    assert f.pixels == h * w and f.zero_flow == 0
    # atan2(-3, 3) = -45 deg: bin centred on -45 is (-45 + 180) / 5 = 27
    assert only_bin(f.hist["direction"]) == 27
    assert f.hist["direction"].n == h * w
    assert only_bin(f.hist["dudx"]) == 256 and f.hist["dudx"].n == h * (w - 1)
    assert only_bin(f.hist["dudy"]) == 256 and f.hist["dudy"].n == (h - 1) * w
    assert only_bin(f.hist["magnitude"]) == int(math.hypot(3, 3) / 0.5)


@pytest.mark.parametrize("v0", [0.0, -0.0])
def test_leftward_flow_lands_in_the_pi_bin_whatever_the_sign_of_zero(v0):
    f = one(np.full((3, 4), -2.0), np.full((3, 4), v0))
    assert only_bin(f.hist["direction"]) == 0


@pytest.mark.parametrize("deg, k", [(90, 54), (-90, 18), (0, 36), (177.6, 0), (177.4, 71),
                                    (-177.6, 0), (-177.4, 1), (2.4, 36), (2.6, 37)])
def test_direction_bin_of_a_known_angle(deg, k):
    a = math.radians(deg)
    f = one(np.full((2, 2), 5 * math.cos(a)), np.full((2, 2), 5 * math.sin(a)))
    assert only_bin(f.hist["direction"]) == k


def test_linear_ramp_puts_every_du_dx_in_the_bin_of_its_slope():
    a = 19 / 64
    h, w = 6, 40
    x = np.broadcast_to(np.arange(w, dtype=np.float64), (h, w))
    f = one(a * x, np.zeros((h, w)))
    assert only_bin(f.hist["dudx"]) == 256 + 19
    assert f.hist["dudx"].n == h * (w - 1)
    assert only_bin(f.hist["dudy"]) == 256
    # column x = 0 has zero flow: no direction; every other pixel points right (bin 36)
    assert f.zero_flow == h
    assert only_bin(f.hist["direction"]) == 36 and f.hist["direction"].n == h * (w - 1)
    np.testing.assert_array_equal(f.hist["magnitude"].counts,
                                  np.bincount(np.floor(a * np.arange(w) / 0.5).astype(int), minlength=1024) * h)


def test_derivatives_only_between_pixels_both_valid():
    rng = np.random.default_rng(3)
    h, w = 11, 13
    u = rng.normal(0, 1, (h, w)).astype(np.float32)
    v = rng.normal(0, 1, (h, w)).astype(np.float32)
    valid = rng.random((h, w)) < 0.6
    f = one(u, v, valid)
    pairs_x = [float(u[y, x + 1]) - float(u[y, x]) for y in range(h) for x in range(w - 1)
               if valid[y, x] and valid[y, x + 1]]
    pairs_y = [float(u[y + 1, x]) - float(u[y, x]) for y in range(h - 1) for x in range(w)
               if valid[y, x] and valid[y + 1, x]]
    assert f.pixels == int(valid.sum())
    assert f.hist["dudx"].n == len(pairs_x) and f.hist["dudy"].n == len(pairs_y)
    expect = np.bincount([int(np.clip(math.floor((d + 256.5 / 64) * 64), -1, 513)) + 1 for d in pairs_x],
                         minlength=515)
    np.testing.assert_array_equal(f.hist["dudx"].cells, expect)


def test_out_of_range_values_are_counted_below_and_above():
    u = np.zeros((2, 4))
    u[:, 2:] = 10.0                        # a 10 px step: du/dx = 10 once per row
    f = one(u, np.zeros((2, 4)))
    hx = f.hist["dudx"]
    assert hx.cells[-1] == 2 and hx.cells[0] == 0 and hx.n == 6
    assert hx.clipped()[-1] == 2 and hx.clipped().sum() == 6
    g = one(-u, np.zeros((2, 4)))
    assert g.hist["dudx"].cells[0] == 2
    big = one(np.full((1, 3), 600.0), np.zeros((1, 3)))
    assert big.hist["magnitude"].cells[-1] == 3


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="expected"):
        stats.FlowStats().add(np.zeros((3, 4)), np.zeros((3, 5)), np.ones((3, 4), bool))
    with pytest.raises(ValueError, match="cannot merge"):
        stats.Histogram(stats.DUDX_BINS).merge(stats.Histogram(stats.MAGNITUDE_BINS))


# ------------------------------------------------------------------------------------ our samples

def test_sample_counts_match_the_channels_and_meta(samples_dir, samples):
    _, summary = samples_dir
    acc = stats.accumulate_samples(samples)
    full_valid = sum(int(s.channels["full.valid"].sum()) for s in samples)
    assert acc.flow["full"].pixels == full_valid
    per_level = {n: sum(int(s.channels[f"M{n}.valid"].sum()) for s in samples if n in s.levels) for n in range(8)}
    assert acc.flow["M0"].pixels == per_level[0]
    assert acc.flow["objects"].pixels == sum(per_level[n] for n in range(1, 8))
    assert acc.flow["amodal"].pixels == sum(per_level.values())
    for n in range(8):
        assert acc.flow[f"M{n}"].pixels == per_level[n]
    # each layer's histograms are the sums of the per-level ones, count by count
    for h in stats.FLOW_BINS:
        levels = sum(acc.flow[f"M{n}"].hist[h].cells for n in range(1, 8))
        np.testing.assert_array_equal(acc.flow["objects"].hist[h].cells, levels)
        np.testing.assert_array_equal(acc.flow["amodal"].hist[h].cells, levels + acc.flow["M0"].hist[h].cells)
    occ = acc.occlusion
    assert {n: int(c) for n, c in enumerate(occ.objects_per_level) if c} == dict(summary.objects_per_level)
    assert occ.samples == len(samples) == 4
    assert occ.deepest_level.tolist() == np.bincount([max(s.levels) for s in samples], minlength=8).tolist()
    meta_occluded = np.zeros(8, np.int64)
    for s in samples:
        for o in s.meta["objects"]:
            meta_occluded[o["level"]] += o["occluded_pixels"]
    np.testing.assert_array_equal(occ.occluded_pixels, meta_occluded)
    assert occ.occluded_fraction.n == sum(summary.objects_per_level.values())


def test_merge_of_split_partials_equals_a_single_pass(samples):
    single = stats.accumulate_samples(samples)
    a = stats.accumulate_samples(samples[:1])
    b = stats.accumulate_samples(samples[1:3])
    c = stats.accumulate_samples(samples[3:])
    for merged in (a.merge(b).merge(c), c.merge(a.merge(b)), b.merge(c).merge(a)):
        assert merged.to_dict() == single.to_dict()
    assert json_bytes(a.merge(b).merge(c).to_dict(), inline_number_lists=True) == \
        json_bytes(single.to_dict(), inline_number_lists=True)


def test_parallel_accumulation_equals_a_single_pass(samples):
    single = stats.accumulate_samples(samples)
    par = stats.accumulate_samples(iter(samples), n_jobs=2, chunk=1)
    assert par.to_dict() == single.to_dict()


def test_memory_is_flat_in_the_number_of_samples(samples):
    def nbytes(acc):
        arrays = [h.cells for f in acc.flow.values() for h in f.hist.values()]
        arrays += [v.cells if isinstance(v, stats.Histogram) else v for v in vars(acc.occlusion).values()
                   if isinstance(v, (np.ndarray, stats.Histogram))]
        return sum(a.nbytes for a in arrays), len(arrays)
    assert nbytes(stats.accumulate_samples(samples[:1])) == nbytes(stats.accumulate_samples(samples * 3))


# ------------------------------------------------------------------------------------ distances

def test_js_divergence_of_identical_and_disjoint_histograms():
    p = np.array([3, 0, 5, 2])
    assert stats.js_divergence(p, 2 * p) == pytest.approx(0.0, abs=1e-15)
    assert stats.js_divergence([1, 2, 0, 0], [0, 0, 4, 1]) == pytest.approx(math.log(2), abs=1e-12)
    # p = (1, 0), q = (1/2, 1/2): m = (3/4, 1/4)
    expect = 0.5 * math.log(4 / 3) + 0.5 * (0.5 * math.log(2 / 3) + 0.5 * math.log(2))
    assert stats.js_divergence([2, 0], [1, 1]) == pytest.approx(expect, rel=1e-12)


def test_wasserstein_of_a_shifted_delta_is_the_shift():
    w = 0.25
    p = np.zeros(20)
    q = np.zeros(20)
    p[3], q[10] = 5, 1
    assert stats.wasserstein(p, q, w) == pytest.approx(7 * w)
    assert stats.wasserstein(q, p, w) == pytest.approx(7 * w)
    # circular: 72 bins of 5 degrees, bins 1 and 70 are 3 bins apart the short way round
    b = stats.DIRECTION_BINS
    p, q = np.zeros(72), np.zeros(72)
    p[1], q[70] = 1, 1
    assert stats.wasserstein(p, q, b.width, circular=True) == pytest.approx(3 * b.width)
    assert stats.wasserstein(p, q, b.width) == pytest.approx(69 * b.width)
    p, q = np.zeros(72), np.zeros(72)
    p[0], q[36] = 1, 1
    assert stats.wasserstein(p, q, b.width, circular=True) == pytest.approx(math.pi)


def test_wasserstein_agrees_with_scipy_on_random_histograms():
    rng = np.random.default_rng(0)
    c = np.arange(30) * 0.5
    for _ in range(5):
        p, q = rng.integers(0, 9, 30), rng.integers(0, 9, 30)
        assert stats.wasserstein(p, q, 0.5) == pytest.approx(scipy.stats.wasserstein_distance(c, c, p, q), rel=1e-9)


def test_distances_refuse_empty_histograms():
    with pytest.raises(ValueError, match="empty"):
        stats.js_divergence([0, 0], [1, 0])
    assert stats.distances(stats.Histogram(stats.DUDX_BINS), stats.Histogram(stats.DUDX_BINS)) is None


# ------------------------------------------------------------------------------------ real KITTI files

def test_kitti_counts_match_the_files():
    d = kitti15()
    files = stats.kitti_flow_files(d)
    assert [p.name for p in files] == sorted(KITTI15_VALID)
    for p in files:
        acc = stats.accumulate_kitti([p])
        k = acc.flow["kitti"]
        bgr = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)            # independent of the reader: B = valid
        valid = bgr[..., 0] > 0
        size = valid.size
        assert size == 1242 * 375
        assert round(k.pixels / size, 4) == KITTI15_VALID[p.name]
        assert k.pixels == int(valid.sum())
        assert k.hist["magnitude"].n == k.pixels
        assert k.hist["direction"].n + k.zero_flow == k.pixels
        assert k.hist["dudx"].n == int(np.count_nonzero(valid[:, 1:] & valid[:, :-1]))
        assert k.hist["dudy"].n == int(np.count_nonzero(valid[1:, :] & valid[:-1, :]))
        # KITTI flow is in steps of 1/64 px: every in-range du/dx sits on a bin centre, so the
        # histogram's sum reproduces the direct sum
        u = (bgr[..., 2].astype(np.float64) - 2 ** 15) / 64
        du = (u[:, 1:] - u[:, :-1])[valid[:, 1:] & valid[:, :-1]]
        inside = np.abs(du) < 256.5 / 64
        assert k.hist["dudx"].cells[0] + k.hist["dudx"].cells[-1] == int((~inside).sum())
        assert float(k.hist["dudx"].counts @ stats.DUDX_BINS.centres) == pytest.approx(du[inside].sum(), abs=1e-9)


@pytest.mark.slow
def test_cli_writes_stats_json_and_plots(samples_dir, tmp_path):
    d = kitti15()
    data = samples_dir[0]
    out = tmp_path / "report"
    assert main(["stats", str(data), "--kitti", str(d), "--out", str(out)]) == 0
    doc = json.loads((out / "stats.json").read_text())
    assert doc["format"] == "asdflow-stats/1" and doc["kitti_files"] == sorted(KITTI15_VALID)
    k = doc["sources"]["kitti"]
    size = 1242 * 375
    assert abs(k["pixels"] - sum(KITTI15_VALID.values()) * size) <= 3 * 0.00005 * size
    assert k["images"] == 3
    valid = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED)[..., 0] > 0 for p in stats.kitti_flow_files(d)]
    assert k["histograms"]["dudx"]["n"] == sum(int((m[:, 1:] & m[:, :-1]).sum()) for m in valid)
    for src in doc["sources"].values():
        for name, h in src["histograms"].items():
            assert h["n"] == h["below"] + sum(h["counts"]) + h["above"]
            assert len(h["counts"]) == len(doc["bins"][name]["edges"]) - 1
    for name in stats.FLOW_BINS:
        dist = doc["distances_to_kitti"]["full"][name]
        assert 0 < dist["js"] < math.log(2) and dist["wasserstein"] > 0
    assert doc["distances_to_kitti"]["M5"]["dudx"] is None            # no level-5 object in the demo scene
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["direction.png", "dudx.png", "dudy.png", "fig4.png", "magnitude.png", "occlusion.png"]
    assert all(cv2.imread(str(out / p)) is not None for p in pngs)
    # deterministic: a rerun writes byte-identical files
    again = tmp_path / "again"
    assert main(["stats", str(data), "--kitti", str(d / "flow_occ"), "--out", str(again)]) == 0
    doc2 = json.loads((again / "stats.json").read_text())
    assert doc2["sources"] == doc["sources"] and doc2["distances_to_kitti"] == doc["distances_to_kitti"]
    for p in pngs:
        assert (out / p).read_bytes() == (again / p).read_bytes(), p


# ------------------------------------------------------------------------------------ CLI errors

def test_cli_without_kitti_both_directions(tmp_path, capsys):
    data = tmp_path / "samples"
    run_capture(default_capture(96, 72, 3), data, direction="both")
    out = tmp_path / "r"
    assert main(["stats", str(data), "--out", str(out), "--direction", "both"]) == 0
    doc = json.loads((out / "stats.json").read_text())
    assert doc["distances_to_kitti"] is None and doc["sources"]["kitti"]["pixels"] == 0
    assert doc["occlusion"]["samples"] == 8          # 4 forward + 4 backward
    assert "8 samples" in capsys.readouterr().out


def test_cli_bad_input_exits_2_and_writes_nothing(samples_dir, tmp_path, capsys):
    data = str(samples_dir[0])
    empty = tmp_path / "empty"
    empty.mkdir()
    eight_bit = tmp_path / "k8"
    eight_bit.mkdir()
    cv2.imwrite(str(eight_bit / "000000_10.png"), np.zeros((4, 5, 3), np.uint8))
    cases = [
        ([str(tmp_path / "nope"), "--out"], "missing"),
        ([str(empty), "--out"], "no forward samples found"),
        ([data, "--direction", "backward", "--out"], "no backward samples found"),
        ([data, "--kitti", str(tmp_path / "nokitti"), "--out"], "KITTI folder is missing"),
        ([data, "--kitti", str(empty), "--out"], "no KITTI flow PNGs"),
        ([data, "--kitti", str(eight_bit), "--out"], "16-bit"),
    ]
    for i, (args, msg) in enumerate(cases):
        out = tmp_path / f"out{i}"
        assert main(["stats", *args, str(out)]) == 2, args
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err, err
        assert not (out / "stats.json").exists()
    assert main(["stats", data, "--out", str(tmp_path / "x"), "--jobs", "0"]) == 2


def test_shard_data_set_gives_the_counts_of_its_sample_directory(samples_dir, samples, tmp_path):
    """The same samples packed as tar shards (several, with a manifest) count exactly the same."""
    from asdflow_gt.dataset import pack
    shards = tmp_path / "shards"
    manifest = pack(samples_dir[0], shards, shard_size=1)
    assert len(list(shards.rglob("*.tar"))) > 1
    doc = stats.run_stats(shards, tmp_path / "r")
    assert doc["sources"] == stats.accumulate_samples(samples).to_dict()["sources"]
    assert doc["occlusion"]["samples"] == len(samples) == manifest["counts"]["forward"]


def test_non_finite_flow_an_unwritable_out_and_kitti_without_valid_pixels_are_bad_input(samples_dir, tmp_path,
                                                                                         capsys):
    import dataclasses
    import shutil
    from asdflow_gt.sample import read_sample, write_sample
    data = tmp_path / "nan"
    shutil.copytree(samples_dir[0], data)
    first = sorted(data.rglob("*.flow.exr"))[0]
    s = read_sample(first)
    u = s.channels["full.u"].copy()
    u[np.argwhere(s.channels["full.valid"] > 0)[0][0], np.argwhere(s.channels["full.valid"] > 0)[0][1]] = np.nan
    write_sample(dataclasses.replace(s, channels={**s.channels, "full.u": u}), data)
    (tmp_path / "afile").write_text("x")
    no_valid = tmp_path / "kv"
    no_valid.mkdir()
    # B, G, R as OpenCV writes them: the valid channel (KITTI's third, B) 0 everywhere
    cv2.imwrite(str(no_valid / "000000_10.png"), np.full((4, 5, 3), 2 ** 15, np.uint16) * np.array([0, 1, 1], np.uint16))
    cases = [([str(data), "--out", str(tmp_path / "o1")], f"{s.key}: full.u / full.v hold 1 non-finite value(s)"),
             ([str(samples_dir[0]), "--out", str(tmp_path / "afile" / "o")],
              f"cannot create the report folder ({tmp_path / 'afile'} is a file, not a folder)"),
             ([str(samples_dir[0]), "--kitti", str(no_valid), "--out", str(tmp_path / "o3")], "hold no valid pixel")]
    for args, needle in cases:
        assert main(["stats", *args]) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "kv", "nan"]


def test_a_source_all_above_the_magnitude_range_still_plots(samples_dir, tmp_path):
    """KITTI flow of 512 px everywhere lies above the magnitude bins: the plot's range comes from
    the sources that fill a bin (a crash before)."""
    k = tmp_path / "k"
    k.mkdir()
    cv2.imwrite(str(k / "000000_10.png"), np.full((4, 5, 3), 2 ** 15, np.uint16) * np.array([1, 1, 0], np.uint16))
    doc = stats.run_stats(samples_dir[0], tmp_path / "r", kitti=k)
    assert (tmp_path / "r" / "stats.json").is_file() and doc["sources"]["kitti"]["pixels"] == 20
