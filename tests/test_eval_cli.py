"""``asdflow-gt baseline`` and ``asdflow-gt evaluate`` end to end on real samples of the analytic scene."""
import json
import math
import shutil

import numpy as np
import OpenEXR
import pytest

from asdflow_gt.analytic import default_capture
from asdflow_gt.cli import main
from asdflow_gt.dataset import iter_samples
from asdflow_gt.errors import InputError
from asdflow_gt.eval.afq import level_weights
from asdflow_gt.eval.predictions import find_predictions, read_prediction, write_prediction
from asdflow_gt.io.exr import write_channels
from asdflow_gt.pipeline import run_capture


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    run_capture(default_capture(96, 72, 3), root / "samples")
    return root / "samples"


def evaluate(gt, pred, out, *extra):
    rc = main(["evaluate", "--gt", str(gt), "--pred", str(pred), "--out", str(out), *extra])
    return rc, (json.loads(out.read_text()) if rc == 0 else None)


def test_ground_truth_as_prediction_scores_100(data, tmp_path, capsys):
    for protocol in ("reference", "paper"):
        rc, rep = evaluate(data, data, tmp_path / f"{protocol}.json", "--protocol", protocol)
        assert rc == 0
        assert (rep["AFQ"], rep["mWAUC"], rep["mIoU"], rep["protocol"]) == (100.0, 100.0, 100.0, protocol)
        assert rep["full"]["EPE"] == 0.0 and rep["missing"] == [] and rep["extra"] == []
    out = capsys.readouterr().out
    assert "AFQ 100.00" in out and "not penalised" in out


@pytest.mark.parametrize("method", ["mean", "near-boundary"])
def test_baseline_then_evaluate(data, tmp_path, method, capsys):
    pred = tmp_path / method
    assert main(["baseline", method, "--data", str(data), "--out", str(pred)]) == 0
    keys = [s.key for s in iter_samples(data)]
    assert list(find_predictions(pred)) == keys
    assert json.loads((pred / "baseline.json").read_text())["method"] == method
    rc, rep = evaluate(data, pred, tmp_path / "r.json")
    assert rc == 0
    assert set(rep) >= {"AFQ", "mWAUC", "mIoU", "protocol", "levels", "full", "missing", "extra"}
    assert rep["mIoU"] == 100.0                       # ground-truth masks
    assert rep["full"]["WAUC"] == 100.0               # the standard flow is copied
    assert 50.0 < rep["AFQ"] < 100.0
    assert rep["AFQ"] == pytest.approx(math.sqrt(rep["mWAUC"] * rep["mIoU"]), abs=1e-5)
    levels = {int(k[1:]): v for k, v in rep["levels"].items()}
    w = level_weights()
    assert rep["mWAUC"] == pytest.approx(sum(w[n] * v["WAUC"] for n, v in levels.items())
                                         / sum(w[n] for n in levels), abs=1e-5)
    # visible pixels carry the standard flow, which is the amodal ground truth there
    for s in iter_samples(data):
        p = read_prediction(find_predictions(pred)[s.key])
        for n in s.levels[1:]:
            vis = s.channels[f"M{n}.visible"] > 0
            np.testing.assert_array_equal(p.flows[n][vis], s.flow(f"M{n}")[vis])
    # deterministic: a second run writes byte-identical files
    again = tmp_path / "again"
    assert main(["baseline", method, "--data", str(data), "--out", str(again)]) == 0
    for k, path in find_predictions(pred).items():
        assert path.read_bytes() == (again / f"{k}.flow.exr").read_bytes()
    rc, rep2 = evaluate(data, again, tmp_path / "r2.json")
    assert (tmp_path / "r.json").read_bytes() == (tmp_path / "r2.json").read_bytes()
    # prediction-format masks (here the ground truth's files) give the same masks
    via = tmp_path / "via-masks"
    assert main(["baseline", method, "--data", str(data), "--out", str(via), "--masks", str(data)]) == 0
    rc, rep3 = evaluate(data, via, tmp_path / "r3.json")
    assert rc == 0 and rep3["mIoU"] == 100.0


def test_protocols_on_real_samples(data, tmp_path):
    pred = tmp_path / "nb"
    assert main(["baseline", "near-boundary", "--data", str(data), "--out", str(pred)]) == 0
    _, ref = evaluate(data, pred, tmp_path / "ref.json")
    _, paper = evaluate(data, pred, tmp_path / "paper.json", "--protocol", "paper")
    samples = list(iter_samples(data))
    # reference: M0 at every pixel; paper: where the background has a surface (M0.mask)
    assert ref["levels"]["M0"]["pixels"] == sum(s.shape[0] * s.shape[1] for s in samples)
    assert paper["levels"]["M0"]["pixels"] == sum(int(s.channels["M0.mask"].sum()) for s in samples)
    assert ref["levels"]["M1"]["TP"] == paper["levels"]["M1"]["TP"]
    # same errors, other WAUC weights and comparison
    assert paper["levels"]["M2"]["WAUC"] != ref["levels"]["M2"]["WAUC"]
    assert paper["levels"]["M2"]["EPE"] == ref["levels"]["M2"]["EPE"]


def test_missing_and_extra_predictions_are_listed(data, tmp_path, capsys):
    pred = tmp_path / "p"
    shutil.copytree(data, pred)
    keys = [s.key for s in iter_samples(data)]
    (pred / f"{keys[0]}.flow.exr").unlink()
    extra = pred / "other_seq" / "front" / "000009.flow.exr"
    extra.parent.mkdir(parents=True)
    shutil.copy(pred / f"{keys[1]}.flow.exr", extra)
    rc, rep = evaluate(data, pred, tmp_path / "r.json")
    assert rc == 0
    assert rep["missing"] == [keys[0]] and rep["extra"] == ["other_seq/front/000009"]
    assert rep["samples"] == {"ground_truth": len(keys), "evaluated": len(keys) - 1}
    out = capsys.readouterr().out
    assert f"missing predictions: {keys[0]}" in out and "extra predictions: other_seq/front/000009" in out
    # nothing matches at all: an error
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["evaluate", "--gt", str(data), "--pred", str(empty)]) == 2
    assert "no forward prediction matches" in capsys.readouterr().err


def test_float_probability_masks(data, tmp_path):
    pred = tmp_path / "prob"
    for s in iter_samples(data):
        flows = {n: s.flow(f"M{n}") for n in s.levels}
        masks = {n: np.where(s.channels[f"M{n}.mask"] > 0, 0.8, 0.2).astype(np.float32) for n in s.levels[1:]}
        write_prediction(pred, s.key, full=s.flow("full"), flows=flows, masks=masks)
    rc, rep = evaluate(data, pred, tmp_path / "r.json")
    assert rc == 0 and rep["AFQ"] == 100.0


def malformed_cases(s):
    base = {"full.u": s.channels["full.u"], "full.v": s.channels["full.v"],
            "M0.u": s.channels["M0.u"], "M0.v": s.channels["M0.v"],
            "M1.u": s.channels["M1.u"], "M1.v": s.channels["M1.v"], "M1.mask": s.channels["M1.mask"]}
    no_full = {k: v for k, v in base.items() if not k.startswith("full")}
    no_mask = {k: v for k, v in base.items() if k != "M1.mask"}
    nan = dict(base, **{"M1.u": np.full_like(base["M1.u"], np.nan)})
    small = {k: v[:10, :10].copy() for k, v in base.items()}
    m8 = dict(base, **{"M8.u": base["M1.u"], "M8.v": base["M1.v"], "M8.mask": base["M1.mask"]})
    two = dict(base, **{"M1.mask": (base["M1.mask"] * 2).astype(np.uint32)})          # 0/2, not 0/1
    logits = dict(base, **{"M1.mask": np.where(base["M1.mask"] > 0, 3.0, -3.0).astype(np.float32)})
    return [(no_full, "full.u"), (no_mask, "M1.mask"), (nan, "non-finite"), (small, "10x10"),
            (m8, "beyond M7"), (two, "an integer mask holds 0 and 1 only"), (logits, "logits? apply a sigmoid")]


def test_malformed_prediction_is_an_error_naming_the_file(data, tmp_path, capsys):
    s = next(iter(iter_samples(data)))
    for i, (chans, why) in enumerate(malformed_cases(s)):
        pred = tmp_path / f"bad{i}"
        path = pred / f"{s.key}.flow.exr"
        path.parent.mkdir(parents=True)
        write_channels(path, chans)
        out = tmp_path / f"bad{i}.json"
        assert main(["evaluate", "--gt", str(data), "--pred", str(pred), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert str(path) in err and why in err and "Traceback" not in err, err
        assert not out.exists()
    pred = tmp_path / "half"                   # float16 flow (write_channels refuses to write it)
    path = pred / f"{s.key}.flow.exr"
    path.parent.mkdir(parents=True)
    chans = dict(malformed_cases(s)[0][0], **{"full.u": s.channels["full.u"].astype(np.float16),
                                                "full.v": s.channels["full.v"]})
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, chans).write(str(path))
    assert main(["evaluate", "--gt", str(data), "--pred", str(pred)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "float32" in err
    pred = tmp_path / "garbage"
    path = pred / f"{s.key}.flow.exr"
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not an exr")
    assert main(["evaluate", "--gt", str(data), "--pred", str(pred)]) == 2
    assert str(path) in capsys.readouterr().err
    # a --masks file without any mask channel
    path = tmp_path / "nomask.flow.exr"
    write_channels(path, {"full.u": s.channels["full.u"], "full.v": s.channels["full.v"]})
    with pytest.raises(InputError, match="no M"):
        read_prediction(path, masks_only=True)


def test_bad_arguments(data, tmp_path, capsys):
    assert main(["evaluate", "--gt", str(tmp_path / "nope"), "--pred", str(data)]) == 2
    assert "missing" in capsys.readouterr().err
    assert main(["evaluate", "--gt", str(data), "--pred", str(data), "--protocol", "kitti"]) == 2
    assert main(["baseline", "median", "--data", str(data), "--out", str(tmp_path / "x")]) == 2
    assert main(["baseline", "mean", "--data", str(data), "--out", str(tmp_path / "x"),
                 "--masks", str(tmp_path / "nomasks")]) == 2
    assert "mask directory is missing" in capsys.readouterr().err
    a_file = tmp_path / "pred.flow.exr"
    a_file.write_bytes(b"")
    assert main(["evaluate", "--gt", str(data), "--pred", str(a_file)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(f"{a_file}: is a file, not a prediction directory")


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval-both")
    run_capture(default_capture(96, 72, 3), root / "samples", direction="both")
    return root / "samples"


def test_backward_samples_are_evaluated_with_direction_backward(both, tmp_path, capsys):
    back = list(iter_samples(both, "backward"))
    assert back and all(s.direction == "backward" for s in back)
    rc, rep = evaluate(both, both, tmp_path / "b.json", "--direction", "backward")
    assert rc == 0 and (rep["AFQ"], rep["direction"]) == (100.0, "backward")
    assert rep["samples"] == {"ground_truth": len(back), "evaluated": len(back)} and rep["extra"] == []
    # the backward baseline: .backward.flow.exr files, scored against the backward ground truth
    pred = tmp_path / "nb"
    assert main(["baseline", "near-boundary", "--data", str(both), "--out", str(pred), "--direction", "backward"]) == 0
    assert sorted(find_predictions(pred, "backward")) == sorted(s.key for s in back)
    assert find_predictions(pred) == {}
    assert json.loads((pred / "baseline.json").read_text())["direction"] == "backward"
    rc, rep = evaluate(both, pred, tmp_path / "nb.json", "--direction", "backward")
    assert rc == 0 and rep["mIoU"] == 100.0 and rep["AFQ"] < 100.0
    # the backward baseline is the backward ground truth's, not the forward one's
    for s in back:
        p = read_prediction(find_predictions(pred, "backward")[s.key])
        np.testing.assert_array_equal(p.full, s.flow("full"))
    # forward evaluation of backward-only predictions says what to do
    capsys.readouterr()
    assert main(["evaluate", "--gt", str(both), "--pred", str(pred)]) == 2
    err = capsys.readouterr().err
    assert "no forward prediction matches" in err and "--direction backward" in err, err


def test_the_other_direction_is_suggested_only_for_predictions_of_the_same_frame_pairs(both, tmp_path, capsys):
    from asdflow_gt.eval.report import evaluate_predictions
    pred = tmp_path / "nb"
    assert main(["baseline", "mean", "--data", str(both), "--out", str(pred), "--direction", "backward"]) == 0
    # the library names its own parameter, the command its flag
    with pytest.raises(InputError, match="direction='backward' reads them") as exc:
        evaluate_predictions(iter_samples(both), pred)
    assert exc.value.suggestion.value == "backward" and "--direction" not in str(exc.value)
    # backward predictions of another sequence are no reason to evaluate backward
    other = tmp_path / "other"
    shutil.copytree(pred / "analytic_0000", other / "elsewhere_0000")
    assert find_predictions(other, "backward") and not find_predictions(other)
    with pytest.raises(InputError, match="no forward prediction matches") as exc:
        evaluate_predictions(iter_samples(both), other)
    assert exc.value.suggestion is None and "reads them" not in str(exc.value)
    capsys.readouterr()
    assert main(["evaluate", "--gt", str(both), "--pred", str(other)]) == 2
    err = capsys.readouterr().err
    assert "no forward prediction matches" in err and "--direction" not in err, err


def test_no_ground_truth_of_the_direction_is_an_error_naming_the_data(data, capsys):
    assert main(["evaluate", "--gt", str(data), "--pred", str(data), "--direction", "backward"]) == 2
    err = capsys.readouterr().err
    assert f"{data}: no backward ground-truth samples found" in err and "Traceback" not in err, err
    assert "it holds 4 forward sample(s) (--direction forward reads them)" in err, err
    assert main(["baseline", "mean", "--data", str(data), "--out", str(data.parent / "nb"),
                 "--direction", "backward"]) == 2
    assert "no backward ground-truth samples" in capsys.readouterr().err
    assert not (data.parent / "nb").exists()


def test_baseline_output_is_complete_or_absent(data, tmp_path, capsys):
    keys = [s.key for s in iter_samples(data)]
    # an error half-way (no mask file for the second sample) leaves nothing behind
    masks = tmp_path / "masks"
    shutil.copytree(data, masks)
    (masks / f"{keys[1]}.flow.exr").unlink()
    out = tmp_path / "out"
    assert main(["baseline", "mean", "--data", str(data), "--out", str(out), "--masks", str(masks)]) == 2
    assert keys[1] in capsys.readouterr().err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["masks"]
    # a folder that is not an earlier baseline output is refused and left alone
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(["baseline", "mean", "--data", str(data), "--out", str(other)]) == 2
    assert "earlier baseline output" in capsys.readouterr().err
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    # an earlier baseline output is replaced as a whole: no stale prediction survives
    assert main(["baseline", "mean", "--data", str(data), "--out", str(out)]) == 0
    stale = out / "old_seq" / "front" / "000000.flow.exr"
    stale.parent.mkdir(parents=True)
    shutil.copy(out / f"{keys[0]}.flow.exr", stale)
    assert main(["baseline", "near-boundary", "--data", str(data), "--out", str(out)]) == 0
    assert list(find_predictions(out)) == keys
    assert json.loads((out / "baseline.json").read_text())["method"] == "near-boundary"


def test_commands_on_backward_only_data_say_so_in_one_line(both, tmp_path, capsys):
    """Every command that reads forward samples, given backward ones only: one stderr line that
    says what the data holds (and the option that reads it, where the command has one); the
    reader's own warning of it is not a second line."""
    import shutil
    data = tmp_path / "bw"
    shutil.copytree(both, data)
    for p in list(data.rglob("*")):
        if p.is_file() and (p.name.endswith(".flow.exr") or p.name.endswith(".meta.json")) and "backward" not in p.name:
            p.unlink()
    n = sum(1 for _ in data.rglob("*.backward.flow.exr"))
    cases = [(["export", str(data), "--format", "flo", "--out", str(tmp_path / "e")], "export reads forward samples only"),
             (["stats", str(data), "--out", str(tmp_path / "s")], "(--direction backward reads them)"),
             (["baseline", "mean", "--data", str(data), "--out", str(tmp_path / "b")], "(--direction backward reads them)"),
             (["track", str(data), "--out", str(tmp_path / "t")], "track reads forward samples only"),
             (["evaluate", "--gt", str(data), "--pred", str(data)], "(--direction backward reads them)")]
    for argv, hint in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert f"{data}: no forward" in err[0] and f"it holds {n} backward sample(s)" in err[0] and hint in err[0], err
    assert not any((tmp_path / d).exists() for d in "esbt")
