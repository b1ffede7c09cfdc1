"""RAFT's ``KITTI`` and ``MpiSintel`` data sets read our ``kitti`` and ``sintel`` exports: every
item's images are frames t and t+1, its flow is the sample's standard flow (KITTI: within 1/128 px,
half its 1/64 px step, clamped at +-512 px; .flo: exact) and its valid mask is the one RAFT computes
(KITTI: the B channel = ``full.valid``; Sintel: |flow| < 1000).

The readers are ``tests/raft_mirror.py``, RAFT's reading logic written out (no third-party code in
the repository). With ``ASDFLOW_RAFT_CORE`` set to a checkout of princeton-vl/RAFT's ``core/``
folder, the same tests also run RAFT's own, unchanged classes (``import datasets`` from there, with
a stand-in for ``utils.augmentor``, which needs torchvision but is never used with
``aug_params=None``). One accommodation for RAFT's own code, in the test: its ``.flo`` reader takes
``int()`` of a 1-element array, which the NumPy of this project refuses; see :class:`_NumpyOf2020`."""
from __future__ import annotations

import dataclasses
import importlib
import json
import os
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from asdflow_gt.dataset import iter_samples
from asdflow_gt.dataset.export import INDEX, export
from asdflow_gt.dataset.kitti import MAX_FLOW, MIN_FLOW
from asdflow_gt.sample import write_sample

from dataset_helpers import add_rgb, make_samples


@pytest.fixture(scope="module")
def torch():
    """torch, imported when a test needs it (not at collection: it takes a second)."""
    return pytest.importorskip("torch", reason="make test installs torch (CPU)")

BIG_KEY = "analytic_0000/back/000000"


def _int_of_1d_array_works() -> bool:
    try:
        int(np.zeros(1, np.int32))
        return True
    except TypeError:
        return False


class _NumpyOf2020:
    """numpy as RAFT's ``frame_utils.readFlow`` (2020) expects it. readFlow reads the .flo header
    with ``w = np.fromfile(f, np.int32, count=1)`` and takes ``int(w)``: int() of a 1-element 1-D
    array, deprecated since NumPy 1.25 and a TypeError in the NumPy we run (2.4). This gives
    ``fromfile(..., count=1)`` as a 0-d array (same value, same dtype); everything else is numpy."""

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def fromfile(file, dtype=float, count=-1, **kwargs):
        a = np.fromfile(file, dtype, count, **kwargs)
        return a.reshape(()) if count == 1 and a.size == 1 else a


def _raft_own():
    """RAFT's ``datasets`` module from ``$ASDFLOW_RAFT_CORE``, imported as RAFT's train.py does."""
    core = Path(os.environ["ASDFLOW_RAFT_CORE"]).resolve()
    augmentor = types.ModuleType("utils.augmentor")

    class _Unused:
        def __init__(self, *a, **k):
            raise RuntimeError("augmentation is not used with aug_params=None")
    augmentor.FlowAugmentor = augmentor.SparseFlowAugmentor = _Unused
    sys.path.insert(0, str(core))
    utils = importlib.import_module("utils")
    sys.modules["utils.augmentor"] = augmentor
    utils.augmentor = augmentor
    module = importlib.import_module("datasets")
    assert Path(module.__file__).resolve().parent == core
    if not _int_of_1d_array_works():
        sys.modules["utils.frame_utils"].np = _NumpyOf2020()
    return module, core


@pytest.fixture(scope="module", params=["mirror", "raft"])
def raft(request):
    """The readers: our mirror always; RAFT's own code where ``ASDFLOW_RAFT_CORE`` names it. For
    RAFT's, sys.path and sys.modules are restored afterwards."""
    if request.param == "mirror":
        import raft_mirror
        yield raft_mirror
        return
    if not os.environ.get("ASDFLOW_RAFT_CORE"):
        pytest.skip("RAFT's own classes: set ASDFLOW_RAFT_CORE to a princeton-vl/RAFT checkout's core/ folder")
    ours = lambda name: name.split(".")[0] in ("datasets", "utils")      # noqa: E731
    saved = {k: sys.modules.pop(k) for k in list(sys.modules) if ours(k)}
    module, core = _raft_own()
    try:
        yield module
    finally:
        sys.path.remove(str(core))
        for k in [k for k in sys.modules if ours(k)]:
            del sys.modules[k]
        sys.modules.update(saved)


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """Samples with RGB (one sequence, two cameras, two forward pairs each: one frame t+1 from the
    next sample, one from rgb1), flow beyond KITTI's range and beyond RAFT's |flow| < 1000 in one;
    exported as kitti and sintel."""
    root = tmp_path_factory.mktemp("raft")
    samples = add_rgb(make_samples(root / "samples", "forward"))
    s = next(x for x in iter_samples(samples) if x.key == BIG_KEY)
    ch = dict(s.channels)
    valid = np.flatnonzero(ch["full.valid"].ravel())
    u = ch["full.u"].copy().ravel()
    u[valid[:6]] = 600.0               # KITTI clamps to 511.98
    u[valid[6:9]] = -1200.0            # KITTI clamps to -512; RAFT's dense loaders call it invalid
    ch["full.u"] = u.reshape(s.shape)
    write_sample(dataclasses.replace(s, channels=ch), samples)
    kitti, sintel = root / "kitti", root / "sintel"
    rk = export(samples, kitti, "kitti")
    rs = export(samples, sintel, "sintel")
    assert rk.counts["occ_clamped"] == 9 and rs.counts["loader_invalid"] == 3
    by_key = {x.key: x for x in iter_samples(samples)}
    return {"samples": by_key, "kitti": kitti, "sintel": sintel}


def _frame_t1(samples: dict, s):
    nxt = samples.get(f"{s.sequence}/{s.camera}/{s.meta['frame_target']}")
    return s.rgb1 if nxt is None else nxt.rgb


def _image(t) -> np.ndarray:
    """RAFT's (3, H, W) float image tensor as (H, W, 3) uint8."""
    a = t.permute(1, 2, 0).numpy()
    assert (a == np.round(a)).all() and a.min() >= 0 and a.max() <= 255
    return a.astype(np.uint8)


def test_raft_kitti_reads_the_kitti_export(raft, exports, torch):
    ds = raft.KITTI(aug_params=None, split="training", root=str(exports["kitti"]))
    samples = exports["samples"]
    index = json.loads((exports["kitti"] / INDEX).read_text())
    assert len(ds) == len(ds.flow_list) == len(index) == len(samples) == 4
    clamped = 0
    for i in range(len(ds)):
        name = ds.extra_info[i][0]
        assert name == f"{i:06d}_10.png" and Path(ds.flow_list[i]).name == name
        s = samples[index[f"{i:06d}"]]
        img1, img2, flow, valid = ds[i]
        assert np.array_equal(_image(img1), s.rgb)
        assert np.array_equal(_image(img2), _frame_t1(samples, s))
        ok = s.channels["full.valid"] > 0
        assert valid.dtype == torch.float32 and np.array_equal(valid.numpy() > 0, ok)
        assert set(np.unique(valid.numpy()).tolist()) <= {0.0, 1.0}
        got = flow.permute(1, 2, 0).numpy()[ok]
        ref = s.flow("full").astype(np.float64)[ok]
        assert np.abs(got - np.clip(ref, MIN_FLOW, MAX_FLOW)).max() <= 1 / 128 + 1e-6
        assert np.array_equal(got * 64, np.round(got * 64))              # on KITTI's 1/64 px grid
        clamped += int(((ref < MIN_FLOW) | (ref > MAX_FLOW)).any(-1).sum())
    assert clamped == 9


def test_raft_mpisintel_reads_the_sintel_export(raft, exports):
    ds = raft.MpiSintel(aug_params=None, split="training", root=str(exports["sintel"]), dstype="clean")
    samples = exports["samples"]
    index = json.loads((exports["sintel"] / INDEX).read_text())
    assert len(ds) == len(ds.flow_list) == len(index) == len(samples) == 4
    assert sorted(scene for scene, _ in ds.extra_info) == ["analytic_0000_back"] * 2 + ["analytic_0000_front"] * 2
    loader_invalid = 0
    for i in range(len(ds)):
        scene, j = ds.extra_info[i]
        frame = f"frame_{j + 1:04d}"
        assert Path(ds.flow_list[i]).parts[-2:] == (scene, f"{frame}.flo")
        assert [Path(p).parts[-2:] for p in ds.image_list[i]] == [(scene, f"{frame}.png"),
                                                                  (scene, f"frame_{j + 2:04d}.png")]
        s = samples[index[f"{scene}/{frame}"]]
        img1, img2, flow, valid = ds[i]
        assert np.array_equal(_image(img1), s.rgb)
        assert np.array_equal(_image(img2), _frame_t1(samples, s))
        ok = s.channels["full.valid"] > 0
        ref = s.flow("full")
        raft_ok = ok & (np.abs(ref) < 1000).all(-1)                      # RAFT: |u| < 1000 and |v| < 1000
        assert np.array_equal(valid.numpy() > 0, raft_ok)
        got = flow.permute(1, 2, 0).numpy()
        assert np.array_equal(got[ok], ref[ok])                          # float32 .flo: exact
        assert (np.abs(got[~ok]) >= 1e9).all()                           # invalid stored as 1e10
        loader_invalid += int((ok & ~raft_ok).sum())
    assert loader_invalid == 3
