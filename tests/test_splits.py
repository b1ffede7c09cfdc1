"""Split regeneration: seeds, resumability (kill -9 mid-run), identical bytes for any backend."""
from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from asdflow_gt.cli import main
from asdflow_gt.dataset import iter_samples
from asdflow_gt.errors import InputError
from asdflow_gt.io import MARKER
from asdflow_gt.splits import build_split, load_split, sequence_seed
from dataset_helpers import kins_agrees

REPO = Path(__file__).resolve().parents[1]


def write_split(path: Path, **over) -> Path:
    cfg = {"format": "asdflow-split/1", "name": "tiny", "seed": 5, "sequences": 3, "frames": 3,
           "cameras": ["front", "back"], "resolution": "64x48", "source": "analytic",
           "shard_size": "40KB", "scene": {"n_objects": 6}}
    cfg.update(over)
    import yaml
    path.write_text(yaml.safe_dump(cfg))
    return path


def data_digest(root: Path) -> dict:
    """sha256 of every file of a data set, run facts (run/) and the output marker excluded."""
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))
            if p.is_file() and p.relative_to(root).parts[0] != "run" and p.name != MARKER}


def _die(config, index, out):
    """A sequence task whose worker process dies at once (as when killed or out of memory)."""
    os.kill(os.getpid(), signal.SIGKILL)


def _fail_or_hang(config, index, out):
    """Sequence 0 is bad input; the others start writing and would run for a minute."""
    if index == 0:
        time.sleep(0.5)
        raise InputError("sequence 0: bad input")
    (Path(out) / "sequences" / f".tiny_{index:04d}.partial{os.getpid()}").mkdir(parents=True)
    time.sleep(60)


def test_seeds_depend_only_on_split_seed_and_index():
    assert sequence_seed(7, 3) == sequence_seed(7, 3)
    assert len({sequence_seed(7, i) for i in range(50)}) == 50
    assert sequence_seed(7, 0) != sequence_seed(8, 0)


def test_shipped_split_files_load():
    cfgs = {name: load_split(REPO / "pipelines" / "splits" / f"{name}.yaml") for name in ("train", "val", "test", "mini")}
    assert all(cfg.name == name for name, cfg in cfgs.items())
    assert (cfgs["train"].sequences, cfgs["val"].sequences, cfgs["test"].sequences) == (105, 15, 30)
    paper = [cfgs[n] for n in ("train", "val", "test")]
    for cfg in paper:                       # the paper's layout: 1080p, four cameras, 100 frames, the town
        assert (cfg.resolution, cfg.cameras, cfg.frames, cfg.source) == \
            ((1920, 1080), ("front", "back", "left", "right"), 100, "town"), cfg.name
    # no scene is in two splits: a test sequence drawn again for training would leak it
    seeds = [{sequence_seed(cfg.seed, i) for i in range(cfg.sequences)} for cfg in paper]
    assert sum(map(len, seeds)) == 150 and not (seeds[0] & seeds[1] or seeds[0] & seeds[2] or seeds[1] & seeds[2])


@pytest.mark.parametrize("text,needle", [("name: x\nseed: 1\nsequences: 1\nbogus: 2\n", "unknown key(s) ['bogus']"),
                                         ("name: x\nseed: 1\nsequences: 0\n", "key 'sequences': expected a positive integer, got 0"),
                                         ("name: [x\n", "not valid YAML"),
                                         ("name: x\nseed: 1\nsequences: 1\nresolution: big\n", "key 'resolution'"),
                                         ("name: x\nseed: 1\nsequences: 1\nsource: unreal\n", "key 'source': expected 'town' or 'analytic', got 'unreal'"),
                                         ("name: x\nseed: 1.5\nsequences: 1\n", "key 'seed': expected a non-negative integer, got 1.5"),
                                         ("name: x\nseed: 1\nsequences: 1\ncameras: front\n", "key 'cameras'"),
                                         ("name: x\nname: y\nseed: 1\nsequences: 1\n", "key 'name' is given twice"),
                                         ("seed: 1\nsequences: 1\n", "missing key(s) ['name']"),
                                         ("name: x\nseed: 1\nsequences: 1\nscene: {densty: 2}\n",
                                          "key 'scene': unknown key(s) ['densty']"),
                                         ("name: x\nseed: 1\nsequences: 1\nscene: {camera_model: {vignetting: 2}}\n",
                                          "key 'scene': camera front: vignetting must be 0..1"),
                                         ("name: x\nseed: 1\nsequences: 1\nsource: analytic\nscene: {density: 1}\n",
                                          "unknown key(s) ['density'] for source 'analytic'"),
                                         ("name: x\nseed: 1\nsequences: 1\nflow: {levels: many}\n",
                                          "key 'flow': levels must be an integer"),
                                         ("name: x\nseed: 1\nsequences: 1\nresolution: 64x0\n", "key 'resolution[1]'"),
                                         ("name: x\nseed: 1\nsequences: 1\nflow: {min_visible_pixels: -1}\n",
                                          "key 'flow': min_visible_pixels must be >= 0"),
                                         ("name: x\nseed: 1\nsequences: 1\nmin_visible_pixels: 0\n",
                                          "min_visible_pixels")])
def test_bad_split_files_name_the_file(tmp_path, text, needle, capsys):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(InputError, match=None) as e:
        load_split(p)
    assert str(p) in str(e.value) and needle in str(e.value)
    assert main(["build-split", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and str(p) in err[0], err
    assert not (tmp_path / "o").exists()


def test_min_visible_pixels_0_keeps_hidden_objects(tmp_path):
    """``flow: {min_visible_pixels: 0}`` reaches every sample's flow options: an object with no
    visible pixel gets a level; by default it is excluded as before."""
    small = {"sequences": 1, "frames": 2, "cameras": ["front"], "scene": {"n_objects": 12}}
    plain = load_split(write_split(tmp_path / "plain.yaml", **small))
    keep = load_split(write_split(tmp_path / "keep.yaml", flow={"min_visible_pixels": 0}, **small))
    assert keep.flow_options().min_visible_pixels == 0 and plain.flow_options().min_visible_pixels == 1
    hidden = {}
    for name, cfg in (("plain", plain), ("keep", keep)):
        build_split(cfg, tmp_path / name)
        objs = [o for s in iter_samples(tmp_path / name) for o in s.meta["objects"] if o["visible_pixels"] == 0]
        hidden[name] = objs
    assert hidden["plain"] and all(o["level"] is None and "excluded" in o for o in hidden["plain"])
    assert hidden["keep"] and all(o["level"] is not None and "excluded" not in o for o in hidden["keep"])


def test_a_finished_split_survives_another_definition_and_bad_files(tmp_path, capsys):
    """A rerun into a finished split's folder with a changed definition, another split's file or a
    file that fails late is refused in one line, and every byte of the data set stays."""
    out = tmp_path / "data"
    assert main(["build-split", str(write_split(tmp_path / "s.yaml")), "--out", str(out)]) == 0
    before = data_digest(out)
    cases = [(write_split(tmp_path / "seed.yaml", seed=6), "holds split 'tiny' built from another definition "
                                                             "(it differs in seed)"),
             (write_split(tmp_path / "n.yaml", sequences=2), "(it differs in sequences)"),
             (write_split(tmp_path / "other.yaml", name="other"), "holds split 'tiny', not 'other'"),
             (write_split(tmp_path / "bad.yaml", scene={"n_objects": 6, "colour": 1}), "key 'scene': unknown key(s)")]
    capsys.readouterr()
    for split, needle in cases:
        assert main(["build-split", str(split), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err
        assert data_digest(out) == before
    assert main(["build-split", str(tmp_path / "s.yaml"), "--out", str(out), "--sequences", "0"]) == 0
    assert data_digest(out) == before                              # nothing to do: the manifest stays


def test_runs_of_some_sequences_end_with_the_manifest_of_the_whole(tmp_path):
    cfg = load_split(write_split(tmp_path / "s.yaml"))
    build_split(cfg, tmp_path / "all")
    for i in (2, 0):
        build_split(cfg, tmp_path / "parts", only=[i])
        assert not (tmp_path / "parts" / "manifest.json").exists()
    build_split(cfg, tmp_path / "parts", only=[1])                  # the last one: now the data set is whole
    assert data_digest(tmp_path / "parts") == data_digest(tmp_path / "all")


def test_split_builds_a_data_set_that_every_reader_accepts(tmp_path):
    split = write_split(tmp_path / "s.yaml")
    out = tmp_path / "data"
    assert main(["build-split", str(split), "--out", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["counts"]["sequences"] == 3 and manifest["counts"]["forward"] == 3 * 2 * 2
    assert manifest["seed"] == 5 and [s["seed"] for s in manifest["sequences"]] == [sequence_seed(5, i) for i in range(3)]
    assert manifest["counts"]["shards"] > 3                      # 40 KB shards: several per sequence
    keys = [s.key for s in iter_samples(out)]
    assert keys == sorted(keys) and len(keys) == 12
    assert main(["verify", str(out)]) == 0
    text = (out / "manifest.json").read_text() + "".join(p.read_text() for p in out.glob("sequences/*/manifest.json"))
    assert os.uname().nodename not in text and "finished" not in text
    assert list((out / "run").glob("report-*.json"))


@pytest.mark.slow
def test_jobs_1_jobs_2_and_dask_give_identical_bytes(tmp_path):
    """The analytic split with --jobs 1, a local dask cluster and a running scheduler (--scheduler),
    and a town split (rendered in the dask workers) with --jobs 1 and on that scheduler: the same
    bytes (--jobs 2 on local processes: test_cli_forks_its_workers_and_every_start_method...)."""
    from dask.distributed import LocalCluster
    cfg = load_split(write_split(tmp_path / "s.yaml", sequences=4))
    town = load_split(write_split(tmp_path / "town.yaml", source="town", sequences=2, frames=2, cameras=["front"],
                                  resolution="64x36", scene={"detail": False}))    # the detail costs time, not bytes checked
    build_split(cfg, tmp_path / "j1", jobs=1)
    build_split(cfg, tmp_path / "dask", jobs=2, cluster="local")
    build_split(town, tmp_path / "town_j1", jobs=1)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        # an existing scheduler on loopback, reached by address (--scheduler)
        assert main(["build-split", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "sched"),
                     "--scheduler", cluster.scheduler_address]) == 0
        build_split(town, tmp_path / "town_sched", scheduler=cluster.scheduler_address)
    a, c, d = (data_digest(tmp_path / n) for n in ("j1", "dask", "sched"))
    assert len(a) > 8 and a == c == d
    report = json.loads(next((tmp_path / "sched" / "run").glob("report-*.json")).read_text())
    assert report["scheduler"].startswith("tcp://127.0.0.1")
    t1, t2 = data_digest(tmp_path / "town_j1"), data_digest(tmp_path / "town_sched")
    assert len(t1) >= 4 and t1 == t2


def test_one_sequence_can_be_regenerated_alone(tmp_path):
    cfg = load_split(write_split(tmp_path / "s.yaml"))
    build_split(cfg, tmp_path / "all")
    build_split(cfg, tmp_path / "one", only=[1])
    one = data_digest(tmp_path / "one")
    assert one and all(k.startswith("sequences/tiny_0001/") for k in one)
    assert {k: v for k, v in data_digest(tmp_path / "all").items() if k.startswith("sequences/tiny_0001/")} == one


def test_rerun_skips_done_sequences_and_repairs_damage(tmp_path):
    cfg = load_split(write_split(tmp_path / "s.yaml"))
    out = tmp_path / "data"
    build_split(cfg, out)
    before = data_digest(out)
    again = build_split(cfg, out)
    assert again.built == 0 and again.skipped == 3 and data_digest(out) == before
    shard = sorted(out.glob("sequences/tiny_0002/shard-*.tar"))[0]
    shard.write_bytes(shard.read_bytes()[:-100])                 # a damaged shard is rebuilt
    (out / "sequences" / ".tiny_0000.partial999").mkdir()         # left by a killed worker
    fixed = build_split(cfg, out)
    assert fixed.built == 1 and data_digest(out) == before


@pytest.mark.slow
def test_kill_9_mid_run_then_rerun_gives_identical_output(tmp_path):
    split = write_split(tmp_path / "s.yaml", sequences=6, resolution="128x96", frames=4)
    ref = tmp_path / "ref"
    assert main(["build-split", str(split), "--out", str(ref)]) == 0
    def finished(out):                  # a sequence moved into place (not one still in its staging folder)
        return [p for p in out.glob("sequences/*/manifest.json") if not p.parent.name.startswith(".")]
    for attempt in range(3):            # on a loaded machine the poll below may wake after the run ended
        out = tmp_path / f"killed{attempt}"
        cmd = [sys.executable, "-m", "asdflow_gt.cli", "build-split", str(split), "--out", str(out)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t0 = time.time()
        while not finished(out) and time.time() - t0 < 60:
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        if not (out / "manifest.json").exists():
            break
    assert not (out / "manifest.json").exists(), "the run finished before it could be killed, three times"
    done = len(finished(out))
    assert 1 <= done < 6
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert f"{6 - done} built, {done} already done" in r.stdout
    assert data_digest(out) == data_digest(ref)


@pytest.mark.slow
def test_mini_split_end_to_end(tmp_path):
    """The shipped mini split, rendered by the procedural town, verified and read back: its first
    two sequences, three frames each (the whole split is the README's half minute; tests/
    test_docs_make.py builds a split through make)."""
    import dataclasses
    shipped = load_split(REPO / "pipelines" / "splits" / "mini.yaml")
    assert (shipped.sequences, shipped.frames, shipped.source) == (4, 6, "town")
    cfg = dataclasses.replace(shipped, sequences=2, frames=3)
    out = tmp_path / "mini"
    summary = build_split(cfg, out, jobs=2)
    n = cfg.sequences * (cfg.frames - 1) * len(cfg.cameras)
    assert summary.samples == n and summary.built == cfg.sequences
    assert set(summary.stages) == {"render", "flow", "encode"} and summary.peak_rss_mb
    assert main(["verify", str(out)]) == 0
    samples = list(iter_samples(out))
    assert len(samples) == n
    assert {s.sequence for s in samples} == {f"mini_{i:04d}" for i in range(cfg.sequences)}
    assert max(max(s.levels) for s in samples) >= 3          # occlusions several levels deep
    assert all(s.rgb is not None for s in samples)
    # its amodal instance segmentation: every object's masks and every kept edge, read by pycocotools
    assert main(["export", str(out), "--format", "kins", "--out", str(tmp_path / "kins")]) == 0
    annotations, edges = kins_agrees(tmp_path / "kins", out, "mini")
    assert annotations > 5 * n and edges > 0


@pytest.mark.slow
def test_split_sequences_end_with_frame_t1_rgb(tmp_path):
    """Like a sample directory, each sequence's last pair per camera carries frame t+1 (rgb1)."""
    cfg = load_split(write_split(tmp_path / "s.yaml", source="town", sequences=1, frames=3,
                                 resolution="64x36", cameras=["front"], scene={}))
    build_split(cfg, tmp_path / "d")
    samples = list(iter_samples(tmp_path / "d"))
    assert [s.frame for s in samples] == ["000000", "000001"]
    assert samples[0].rgb1 is None and samples[1].rgb1 is not None and samples[1].rgb is not None


@pytest.mark.slow
def test_cli_forks_its_workers_and_every_start_method_gives_identical_bytes(tmp_path):
    """The CLI's parent process qualifies for fork (the fast start); fork, forkserver and spawn
    workers, and --jobs 1, write the same bytes."""
    split = write_split(tmp_path / "s.yaml", sequences=3)
    cfg = load_split(split)
    r = subprocess.run([sys.executable, "-m", "asdflow_gt.cli", "build-split", str(split), "--out",
                        str(tmp_path / "cli"), "--jobs", "2", "-q"], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    report = json.loads(next((tmp_path / "cli" / "run").glob("report-*.json")).read_text())
    assert report["start_method"] == "fork" and {f["start_method"] for f in report["sequences"]} == {"fork"}
    build_split(cfg, tmp_path / "j1", jobs=1)
    for method in ("forkserver", "spawn"):
        build_split(cfg, tmp_path / method, jobs=2, start_method=method)
    ref = data_digest(tmp_path / "j1")
    assert len(ref) > 6
    for name in ("cli", "forkserver", "spawn"):
        assert data_digest(tmp_path / name) == ref, name


def test_fork_is_refused_where_a_child_would_inherit_broken_state():
    import cv2  # noqa: F401  (OpenCV's threads)
    from asdflow_gt.splits import worker_start_method
    assert worker_start_method() != "fork"
    assert worker_start_method("spawn") == "spawn"


def test_a_worker_that_dies_stops_the_run_with_a_clear_error(tmp_path, monkeypatch, capsys):
    from asdflow_gt.errors import WorkerError
    from asdflow_gt.splits import schedule                     # where the scheduler looks the task up
    split = write_split(tmp_path / "s.yaml", sequences=2)
    monkeypatch.setattr(schedule, "build_sequence", _die)      # forked workers inherit the patch
    with pytest.raises(WorkerError, match="worker process died while building sequence"):
        build_split(load_split(split), tmp_path / "lib", jobs=2, start_method="fork")
    assert not (tmp_path / "lib" / "manifest.json").exists()
    monkeypatch.setattr(schedule, "worker_start_method", lambda requested=None: "fork")
    capsys.readouterr()
    assert main(["build-split", str(split), "--out", str(tmp_path / "cli"), "--jobs", "2", "-q"]) == 1
    err = capsys.readouterr().err
    assert "worker process died" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_an_error_in_one_worker_stops_the_others_and_leaves_no_partial_output(tmp_path, monkeypatch):
    from asdflow_gt.splits import schedule
    split = write_split(tmp_path / "s.yaml", sequences=3)
    monkeypatch.setattr(schedule, "build_sequence", _fail_or_hang)
    out = tmp_path / "data"
    t = time.time()
    with pytest.raises(InputError, match="sequence 0: bad input"):
        build_split(load_split(split), out, jobs=2, start_method="fork")
    assert time.time() - t < 30, "the other worker was waited for, not stopped"
    assert not out.exists()                  # no sequence was done: the folder the run made is gone too


def test_workers_get_one_thread_each_unless_the_user_chose(monkeypatch):
    from asdflow_gt.splits import worker_environment
    monkeypatch.delenv("ASDFLOW_EXR_THREADS", raising=False)
    monkeypatch.setenv("LP_NUM_THREADS", "3")
    with worker_environment():
        assert os.environ["ASDFLOW_EXR_THREADS"] == "1" and os.environ["LP_NUM_THREADS"] == "3"
    assert "ASDFLOW_EXR_THREADS" not in os.environ and os.environ["LP_NUM_THREADS"] == "3"
    with pytest.raises(RuntimeError), worker_environment():
        raise RuntimeError("a failing run restores the environment too")
    assert "ASDFLOW_EXR_THREADS" not in os.environ
