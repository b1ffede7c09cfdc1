"""The make targets that README.md and docs/ show but cannot run as blocks (``<!-- not run -->``):
``make split``, ``make splits``, ``make bench``, ``make realism`` and ``make blender-demo``, each
run through ``make`` as a user types it, at its smallest settings, in a folder that looks like a
clone (test_docs_blocks.page_folder: the code, the Makefile and both environments are links to this
repository), and checked for what it says it makes.

The environments are linked, so their stamps (``.venv/.installed``, ``.venv/.extra-plots``, ...) are
those of this checkout. A stamp make would remake (a checkout whose environment was made some other
way than ``make venv``, which stamps the extras the test extra holds) is held as it is (``make -o
STAMP``, also in recursive makes): no target here installs anything, and a dry run checks that
before each target runs.
"""
from __future__ import annotations

import ast
import json
import math
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from environments import require_blender, require_dir
from test_docs_blocks import ROOT, environment, page_folder

from asdflow_gt.sample import find_samples

pytestmark = pytest.mark.slow

#: the stamps of the Makefile's environments (what a target depends on)
STAMPS = (".venv/.installed", ".venv/.extra-plots", ".venv-blender/.installed")
#: what only an install runs
INSTALLS = ("pip install", "-m venv", "touch .venv")
#: the KITTI data `make realism` reads by default (EXTERNAL ?= ../shared/external)
EXTERNAL = ROOT.parent / "shared" / "external"
TIMEOUT = 300


def clone(tmp_path: Path) -> Path:
    """A folder like a clone, beside a ``shared`` folder that links this repository's (as here)."""
    folder = page_folder(tmp_path / "main")
    if EXTERNAL.is_dir():
        (tmp_path / "shared").mkdir()
        (tmp_path / "shared" / "external").symlink_to(EXTERNAL)
    return folder


def own_splits(folder: Path, splits: dict) -> None:
    """Give ``folder`` a real pipelines/splits (the repository's files linked) holding ``splits``
    ({name: config}), so that ``make split SPLIT=name`` finds them and nothing is written here."""
    (folder / "pipelines").unlink()
    for entry in (ROOT / "pipelines").iterdir():
        if entry.name != "splits":
            (folder / "pipelines" / entry.name).parent.mkdir(parents=True, exist_ok=True)
            (folder / "pipelines" / entry.name).symlink_to(entry)
    (folder / "pipelines" / "splits").mkdir(parents=True)
    for entry in (ROOT / "pipelines" / "splits").iterdir():
        (folder / "pipelines" / "splits" / entry.name).symlink_to(entry)
    for name, config in splits.items():
        (folder / "pipelines" / "splits" / f"{name}.yaml").write_text(yaml.safe_dump(config, sort_keys=False))


def one_sequence_split(name: str, **changes) -> dict:
    """mini.yaml with one short analytic sequence (exact ray casting, no GL: a fraction of a second)."""
    config = yaml.safe_load((ROOT / "pipelines" / "splits" / "mini.yaml").read_text())
    return {**config, "name": name, "sequences": 1, "frames": 2, "cameras": ["front"], "resolution": "64x48",
            "source": "analytic", **changes}


def make(folder: Path, *args: str) -> subprocess.CompletedProcess:
    """``make ARGS`` in ``folder``; fails the test if make would install anything or exits non-zero."""
    env = environment()
    held = [s for s in STAMPS if (folder / s).parent.exists()
            and subprocess.run(["make", "-q", s], cwd=folder, env=env, capture_output=True).returncode != 0]
    hold = [f"-o{s}" for s in held]
    # -o is not passed to recursive makes (make splits runs make split): MAKE carries it there
    cmd = ["make", *hold, *([f"MAKE={shutil.which('make')} {' '.join(hold)}"] if hold else []), *args]
    dry = subprocess.run([cmd[0], "-n", *cmd[1:]], cwd=folder, env=env, capture_output=True, text=True,
                         timeout=60)
    assert dry.returncode == 0, f"make -n {' '.join(args)}:\n{dry.stdout}\n{dry.stderr}"
    installs = [line for line in dry.stdout.splitlines() if any(word in line for word in INSTALLS)]
    assert not installs, f"make {' '.join(args)} would install (held {held}): {installs}"
    r = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode == 0, f"{' '.join(cmd)}: exit {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def expected_keys(config: dict) -> tuple[set, int]:
    """The sample keys and the number of samples a split file says its data set holds."""
    frames, both = config["frames"], config["direction"] == "both"
    keys = {f"{config['name']}_{i:04d}/{cam}/{f:06d}" for i in range(config["sequences"]) for cam in config["cameras"]
            for f in range(frames if both else frames - 1)}
    return keys, config["sequences"] * len(config["cameras"]) * (frames - 1) * (2 if both else 1)


def check_data_set(folder: Path, data: Path, config: dict) -> None:
    """``data`` verifies (asdflow-gt verify) and holds exactly the samples ``config`` says."""
    r = subprocess.run([str(ROOT / ".venv" / "bin" / "asdflow-gt"), "verify", "--json", str(data)], cwd=folder,
                       env=environment(), capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode == 0, f"verify {data}: {r.stdout}\n{r.stderr}"
    report = json.loads(r.stdout)
    keys, samples = expected_keys(config)
    assert report["ok"] and not report["problems"] and report["layout"] == "shards"
    assert (report["samples"], report["keys"]) == (samples, len(keys)), report
    manifest = json.loads((data / "manifest.json").read_text())
    assert {k for shard in manifest["shards"] for k in shard["keys"]} == keys
    assert manifest["config"]["name"] == config["name"] and manifest["config"]["source"] == config["source"]
    assert manifest["counts"]["sequences"] == config["sequences"]


def test_make_split_builds_a_one_sequence_split_that_verifies(tmp_path):
    folder = clone(tmp_path)
    config = one_sequence_split("docs_make_one", frames=3, cameras=["front", "back"], direction="both")
    own_splits(folder, {"docs_make_one": config})
    r = make(folder, "split", "SPLIT=docs_make_one")
    assert "docs_make_one: 1 sequences (1 built" in r.stderr + r.stdout
    check_data_set(folder, folder / "data" / "docs_make_one", config)
    assert not (ROOT / "data" / "docs_make_one").exists()


def test_make_splits_builds_each_split_it_names(tmp_path):
    folder = clone(tmp_path)
    configs = {"docs_make_a": one_sequence_split("docs_make_a"),
               "docs_make_b": one_sequence_split("docs_make_b", seed=8, direction="both")}
    own_splits(folder, configs)
    make(folder, "splits", "SPLITS=docs_make_a docs_make_b")
    for name, config in configs.items():
        check_data_set(folder, folder / "data" / name, config)
    assert sorted(p.name for p in (folder / "data").iterdir()) == sorted(configs)


def test_make_bench_smallest_writes_every_stage(tmp_path):
    folder = clone(tmp_path)
    # bench.py's default --out is beside the script (resolved: this repository), so name the clone's
    make(folder, "bench", "BENCH_ARGS=--smallest --out out/bench/results.json")
    tree = ast.parse((ROOT / "benchmarks" / "bench.py").read_text())
    stages = next([k.value for k in node.value.keys] for node in tree.body if isinstance(node, ast.Assign)
                  and any(getattr(t, "id", None) == "STAGES" for t in node.targets))
    assert len(stages) >= 6
    results = json.loads((folder / "out" / "bench" / "results.json").read_text())
    missing = [s for s in stages if not (isinstance(results.get(s), dict) and results[s])]
    assert not missing, f"stages without results: {missing}"
    assert results["flow"]["resolution"] == [160, 90] and results["end_to_end"]["split"] == "bench_smallest"
    assert results["end_to_end"]["jobs_1"]["samples"] == results["end_to_end"]["jobs_2"]["samples"] >= 1
    assert {"machine", "versions", "date"} <= set(results)
    table = (folder / "out" / "bench" / "BENCHMARKS.md").read_text()
    assert "<!-- results -->" in table and "<!-- /results -->" in table and results["date"] in table


def test_make_realism_with_one_sequence_writes_the_table(tmp_path):
    require_dir(EXTERNAL, "make realism (the external KITTI data, ../shared/external)")
    folder = clone(tmp_path)
    # the image statistics are on for make realism (its command line), and measured in
    # test_town_realism; here they are left out, which saves a render of RGB
    dry = subprocess.run(["make", "-n", "realism"], cwd=folder, env=environment(), capture_output=True, text=True)
    assert " --images " in dry.stdout + " " and "--no-images" not in dry.stdout, dry.stdout
    make(folder, "realism", "REALISM_SEEDS=4:5", "REALISM_FRAMES=2", "REALISM_IMAGES=--no-images")
    out = folder / "out" / "realism"
    doc = json.loads((out / "realism.json").read_text())
    assert doc["format"] == "asdflow-realism/2"
    assert doc["settings"]["seeds"] == [4, 5] and doc["settings"]["frames"] == 2 and doc["samples"] == 1
    assert doc["settings"]["images"] is False
    assert doc["kitti_files"]["2012"] and doc["kitti_files"]["2015"]
    for row in ("real_2015_vs_2012", "town_vs_kitti", "town_vs_kitti_2015", "town_vs_kitti_2012",
                "town_vehicles_whole_vs_kitti", "dense_town_vs_kitti"):
        values = doc["js_nats"][row]
        assert set(values) == {"direction", "dudx", "dudy", "magnitude"}, row
        assert all(math.isfinite(v) and 0 <= v <= math.log(2) for v in values.values()), (row, values)
    assert doc["valid_pixels"]["town_sensor_matched"] > 0 and set(doc["meets_targets"]) == set(doc["targets"])
    table = (out / "realism.md").read_text()
    assert "| source | direction | du/dx | du/dy | magnitude |" in table
    assert "1 sequence (seeds 4 .. 4; 1 sample)" in table and "dense ground truth, not what KITTI measures" in table
    assert f"{doc['js_nats']['town_vs_kitti']['dudx']:.3f}" in table
    for png in ("fig4.png", "histograms.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    assert json.loads((out / "timings.json").read_text())["per_sequence"][0]["samples"] == 1


@pytest.mark.blender
def test_make_blender_demo_at_a_tiny_size_writes_samples(tmp_path):
    require_blender()
    folder = clone(tmp_path)
    make(folder, "blender-demo", "BLENDER_DEMO_ARGS=--resolution 64x48 --samples 1 --frames 1:2")
    out = folder / "out" / "blender"
    assert (out / "street.blend").is_file()
    report = json.loads((out / "capture" / "blender_report.json").read_text())
    assert [row["frame"] for row in report["standard_flow_vs_vector_pass"]["rows"]] == ["000001", "000002"]
    samples = out / "samples"
    forward, backward = find_samples(samples), find_samples(samples, "backward")
    assert [p.name for p in forward] == ["000001.flow.exr"], forward
    assert [p.name for p in backward] == ["000002.backward.flow.exr"], backward
    r = subprocess.run([str(ROOT / ".venv" / "bin" / "asdflow-gt"), "verify", str(samples)], cwd=folder,
                       env=environment(), capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode == 0 and "2 samples checked: OK" in r.stdout, r.stdout + r.stderr
