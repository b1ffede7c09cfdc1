"""render-sequence end to end: determinism, scene files, consistency figures, CLI errors."""
import json
from pathlib import Path

import numpy as np
import pytest

from asdflow_gt.capture import DirectoryCapture
from asdflow_gt.cli import main
from asdflow_gt.io import MARKER
from asdflow_gt.pipeline import run_capture
from asdflow_gt.render.consistency import DEPTH_REL_TOL, MAX_PHOTOMETRIC_RATIO, MIN_FRACTION_WITHIN

pytestmark = pytest.mark.slow          # renders towns or runs the docs: the slow part (docs/testing.md)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "scenes"

ARGS = ["--frames", "3", "--cameras", "front,left", "--resolution", "120x68"]


def _files(root: Path, skip=("report.json", MARKER)) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in skip}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("render")
    a = ["render-sequence", "--seed", "3", *ARGS, "--out", str(base / "a"), "--capture-dir", str(base / "cap_a"),
         "--save-scene", str(base / "scene.yaml")]
    assert main(a) == 0
    assert main(["render-sequence", "--scene", str(base / "scene.yaml"), "--out", str(base / "c"),
                 "--capture-dir", str(base / "cap_c")]) == 0
    return base


def test_same_seed_gives_byte_identical_capture_and_samples(runs):
    """The same seed draws the same scene (every record: its hash, its file), and the same scene
    renders to the same bytes (the saved scene's run below): so the same seed gives the same files."""
    from asdflow_gt.render.scene import save_scene, scene_hash
    from asdflow_gt.render.town import town_scene
    one, two = town_scene(3, n_frames=3, width=120, height=68), town_scene(3, n_frames=3, width=120, height=68)
    assert scene_hash(one) == scene_hash(two) != scene_hash(town_scene(4, n_frames=3, width=120, height=68))
    save_scene(one.with_overrides(cameras=["front", "left"]), runs / "again.yaml")
    assert (runs / "again.yaml").read_bytes() == (runs / "scene.yaml").read_bytes()   # the run's own scene
    a = _files(runs / "a")
    assert any(k.endswith(".flow.exr") for k in a) and any(k.endswith(".png") for k in a)
    assert any("/objects/" in k for k in _files(runs / "cap_a"))


def test_saved_scene_re_renders_byte_identically(runs):
    assert _files(runs / "a") == _files(runs / "c")
    assert _files(runs / "cap_a") == _files(runs / "cap_c")


def test_written_capture_gives_the_same_samples(runs, tmp_path):
    """The capture on disk (asdflow-capture/1) read back by the capture reader yields the same
    samples, byte for byte, as the in-process run."""
    run_capture(DirectoryCapture(runs / "cap_a"), tmp_path / "s")
    mine = {k: v for k, v in _files(tmp_path / "s").items()}
    theirs = {k: v for k, v in _files(runs / "a").items() if "/pictures/" not in k}
    assert mine == theirs


def test_report_and_consistency_thresholds(runs):
    rep = json.loads((runs / "a" / "town_0003" / "report.json").read_text())
    for stage in ("scene", "render", "flow_and_write_samples", "write_capture", "consistency", "total"):
        assert rep["seconds"][stage] >= 0
    for p in ("full", "rgb", "background", "objects"):
        assert rep["render_seconds"][p] > 0
    assert rep["samples"] == 4 and rep["objects"]["total"] > 40
    assert rep["levels"]["objects_per_level"]["M1"] > 0 and "M2" in rep["levels"]["objects_per_level"]
    c = rep["consistency"]["sequence"]
    assert c["compared_pixels"] > 0.6 * c["noc_pixels"] > 1000       # small images: many edge pixels
    assert c["fraction_within_1e-3"] >= MIN_FRACTION_WITHIN and DEPTH_REL_TOL == 1e-3
    assert c["p99_rel_error"] < 1e-4                         # ~depth-buffer steps, far below 1e-3
    assert c["instance_agreement"] >= 0.98
    assert c["photometric"]["warped_mae"] < MAX_PHOTOMETRIC_RATIO * c["photometric"]["unwarped_mae"]
    assert c["depth_ok"] and c["photometric_ok"]
    pics = sorted(p.name for p in (runs / "a" / "town_0003" / "pictures").glob("*.png"))
    assert pics == ["front_000000_flow.png", "front_000000_passes.png", "left_000000_flow.png",
                    "left_000000_passes.png"]


def test_consistency_catches_a_wrong_flow(runs):
    """The same check on a flow shifted by half a pixel fails: the figures can fail."""
    from asdflow_gt.render.consistency import sequence_consistency
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.render.scene import load_scene
    from asdflow_gt.flow import compute_sample
    import dataclasses
    # town 3 is foggy and its ego car creeps at 2.8 m/s: fog flattens the frames' differences, a
    # slow ego makes them small, and one camera's single small sample then misses the photometric
    # ratio (docs/rendering.md); the check runs in the same street in clear weather at 8 m/s
    from asdflow_gt.render.scene import Trajectory
    scene = load_scene(runs / "scene.yaml").with_overrides(n_frames=2, cameras=["front"])
    w0 = scene.rig.trajectory.waypoints[0]
    scene = dataclasses.replace(scene, lighting=dataclasses.replace(scene.lighting, fog_density=0.0, shadows=1),
                                rig=dataclasses.replace(scene.rig, trajectory=Trajectory.constant(
                                    w0.xyz, w0.yaw_deg, 8.0, 0.0, scene.time(1))))
    rendered = render_capture(scene)
    s = compute_sample(rendered.capture, "000000", "000001", "front")
    good = sequence_consistency(rendered, [s])["sequence"]
    ch = dict(s.channels)
    ch["full.u"] = ch["full.u"] + np.float32(0.5)
    bad = sequence_consistency(rendered, [dataclasses.replace(s, channels=ch)])["sequence"]
    assert good["depth_ok"] and good["photometric_ok"]
    assert not bad["depth_ok"]
    assert bad["photometric"]["warped_mae"] > 1.2 * good["photometric"]["warped_mae"]


def test_hand_written_scene_renders(tmp_path):
    assert main(["render-sequence", "--scene", str(EXAMPLES / "by_hand.yaml"), "--out", str(tmp_path / "o"),
                 "--no-pictures"]) == 0
    rep = json.loads((tmp_path / "o" / "by_hand" / "report.json").read_text())
    assert rep["samples"] == 2 and rep["resolution"] == [64, 48]
    assert rep["resolution_per_camera"] == {c: [64, 48] for c in rep["cameras"]}
    meta = json.loads((tmp_path / "o" / "by_hand" / "front" / "000000.meta.json").read_text())
    ids = {o["instance_id"]: o for o in meta["objects"]}
    assert ids[7]["class_id"] == 26 and ids[7]["class_name"] == "car"
    assert ids[9]["has_pose_t1"]
    meta1 = json.loads((tmp_path / "o" / "by_hand" / "front" / "000001.meta.json").read_text())
    assert {o["instance_id"]: o["has_pose_t1"] for o in meta1["objects"]}.get(9) is False


@pytest.mark.parametrize("args, needle", [
    (["--scene", "MISSING/nope.yaml"], "scene file is missing"),
    (["--scene", "BAD"], "not valid YAML"),
    (["--seed", "1", "--scene", "BAD"], "not both"),
    (["--resolution", "640by480"], "WIDTHxHEIGHT"),
    (["--cameras", "front,roof", "--frames", "2"], "--cameras names unknown camera 'roof'"),
    (["--cameras", ",", "--frames", "2"], "--cameras needs comma-separated camera names"),
    (["--seed", "-1", "--frames", "2"], "--seed"),
])
def test_cli_bad_input_exits_2(tmp_path, capsys, args, needle):
    bad = tmp_path / "bad.yaml"
    bad.write_text("rig: [unclosed\n")
    args = [str(bad) if a == "BAD" else str(tmp_path / "nope" / "nope.yaml") if a.startswith("MISSING") else a
            for a in args]
    rc = main(["render-sequence", *args, "--resolution" if "--resolution" not in args else "--frames",
               "32x24" if "--resolution" not in args else "2", "--out", str(tmp_path / "out")])
    assert rc == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_backward_only_run_checks_its_backward_samples(tmp_path):
    """--direction backward: levels, consistency figures and the flow picture come from the
    backward samples (they were empty, and the check reported a failure, before). Town 7: clear
    weather (town 3 is foggy, see test_consistency_catches_a_wrong_flow), 160x90."""
    assert main(["render-sequence", "--seed", "7", "--frames", "3", "--cameras", "front", "--resolution", "160x90",
                 "--direction", "backward", "--out", str(tmp_path)]) == 0
    rep = json.loads((tmp_path / "town_0007" / "report.json").read_text())
    assert rep["consistency"]["direction"] == "backward"
    assert [s["key"] for s in rep["consistency"]["samples"]] == ["town_0007/front/000001", "town_0007/front/000002"]
    c = rep["consistency"]["sequence"]
    assert c["compared_pixels"] > 0.6 * c["noc_pixels"] > 1000
    assert c["fraction_within_1e-3"] >= MIN_FRACTION_WITHIN and c["depth_ok"] and c["photometric_ok"]
    assert rep["levels"]["objects_per_level"]["M1"] > 0
    assert sum(rep["levels"]["backward_samples_by_deepest_level"].values()) == 2
    assert (tmp_path / "town_0007" / "pictures" / "front_000001_backward_flow.png").is_file()


def test_rerun_replaces_the_sequence_folder_and_a_failed_run_leaves_nothing(tmp_path, monkeypatch):
    """A shorter re-run into the same --out leaves no sample of the longer run; a run that fails
    half-way leaves no partial folder and the previous complete run untouched."""
    from asdflow_gt.render import sequence
    from asdflow_gt.render.scene import load_scene
    args = ["render-sequence", "--scene", str(EXAMPLES / "by_hand.yaml"), "--out", str(tmp_path), "--no-pictures"]
    assert main(args) == 0
    assert (tmp_path / "by_hand" / "front" / "000001.flow.exr").is_file()
    assert main([*args, "--frames", "2"]) == 0
    files = sorted(p.name for p in (tmp_path / "by_hand" / "front").iterdir())
    assert files == ["000000.flow.exr", "000000.meta.json", "000000.rgb.png", "000000.rgb1.png"]
    before = _files(tmp_path)

    def broken(*a, **k):
        raise RuntimeError("disk on fire")
    monkeypatch.setattr(sequence, "sequence_consistency", broken)
    with pytest.raises(RuntimeError, match="disk on fire"):
        sequence.render_sequence(load_scene(EXAMPLES / "by_hand.yaml"), tmp_path, pictures=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["by_hand"]
    assert _files(tmp_path) == before


def test_frame_picture_does_not_draw_on_the_capture():
    import numpy as np
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.viz import frame_picture
    from asdflow_gt.render.town import town_scene
    cap = render_capture(town_scene(1, n_frames=2, width=96, height=54).with_overrides(cameras=["front"])).capture
    cf = cap.frames_by_camera[("000000", "front")]
    before = cf.rgb.copy()
    pic = frame_picture(cf)
    assert pic.shape == (2 * 54, 3 * 96, 3)
    assert np.array_equal(cf.rgb, before)
    assert not np.array_equal(pic[:54, :96], before)      # the label is on the picture


def test_render_sequence_help_states_the_town_defaults():
    """The defaults live in town_scene's signature (the image size in the paper rig preset's); the
    option help that repeats them must agree."""
    import inspect

    from asdflow_gt.cli.render_sequence import render_sequence
    from asdflow_gt.render.scene.rigs import paper_cameras
    from asdflow_gt.render.town import town_scene
    sig = inspect.signature(town_scene).parameters
    size = inspect.signature(paper_cameras).parameters
    helps = {p.name: p.help for p in render_sequence.params}
    assert f"[default: {sig['n_frames'].default}," in helps["frames"]
    assert f"[default: {size['width'].default}x{size['height'].default}," in helps["resolution"]
    assert (town_scene(0, n_frames=2).rig.cameras[0].width, town_scene(0, n_frames=2).rig.cameras[0].height) == \
        (size["width"].default, size["height"].default)


def test_min_visible_pixels_0_keeps_hidden_objects_in_the_levels(tmp_path):
    """--min-visible-pixels 0 gives an object with no visible pixel a level; by default (1) it is
    excluded (the same capture's samples with the default options: one render)."""
    assert main(["render-sequence", "--seed", "3", "--frames", "2", "--resolution", "32x18", "--cameras", "front",
                 "--no-pictures", "--out", str(tmp_path / "keep"), "--capture-dir", str(tmp_path / "cap"),
                 "--min-visible-pixels", "0"]) == 0
    run_capture(DirectoryCapture(tmp_path / "cap"), tmp_path / "default")
    hidden = {}
    for meta_path in (tmp_path / "keep" / "town_0003", tmp_path / "default" / "town_0003"):
        meta = json.loads((meta_path / "front" / "000000.meta.json").read_text())
        hidden[meta_path.parent.name] = [o for o in meta["objects"] if o["visible_pixels"] == 0]
    assert hidden["default"] and all(o["level"] is None and "excluded" in o for o in hidden["default"])
    assert any(o["level"] is not None for o in hidden["keep"])
    assert all("excluded" not in o for o in hidden["keep"])


def test_capture_dir_and_save_scene_that_cannot_work_are_bad_input(tmp_path, capsys):
    """A --capture-dir inside the sequence folder (replaced as a whole when the run ends) or one
    that holds --out, and a --save-scene path under a file: one line each, exit 2, nothing written."""
    (tmp_path / "afile").write_text("x")
    out = tmp_path / "o"
    cases = [(["--capture-dir", str(out / "town_0003" / "cap")], "--capture-dir lies in the sequence folder"),
             (["--capture-dir", str(out)], "--capture-dir holds the sample folder"),
             (["--capture-dir", str(tmp_path)], "--capture-dir holds the sample folder"),
             (["--save-scene", str(tmp_path / "afile" / "s.yaml")],
              f"--save-scene cannot write the scene file ({tmp_path / 'afile'} is a file, not a folder)")]
    for extra, needle in cases:
        rc = main(["render-sequence", "--seed", "3", "--frames", "2", "--resolution", "32x18", "--cameras", "front",
                   "--no-pictures", "--out", str(out), *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and needle in err[0], err
        assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
