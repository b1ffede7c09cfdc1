"""Blender as a capture source: blender-capture and render-sequence --renderer blender.

Needs Blender's environment (``make blender``; ``make test`` creates it). Without it these tests
skip, except under CI (``CI`` set), where a missing environment is a failure.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from asdflow_gt.blender.capture import interior_mask
from asdflow_gt.capture import DirectoryCapture
from asdflow_gt.cli import main
from asdflow_gt.geometry import invert_pose
from asdflow_gt.io.exr import read_channels
from asdflow_gt.sample import find_samples, read_sample

from environments import require_blender

pytestmark = [pytest.mark.blender, pytest.mark.slow]     # needs .venv-blender; Cycles renders

ROOT = Path(__file__).resolve().parents[1]

BLENDER = require_blender(module=True)


def build_many(paths: dict) -> dict:
    """{kind: path} of test scenes, built in one Blender process."""
    args = [str(a) for kind, path in paths.items() for a in (kind, path)]
    subprocess.run([str(BLENDER), str(ROOT / "tests" / "blender_scenes.py"), *args], check=True, capture_output=True)
    return dict(paths)


#: the test scenes the tests capture (read only: no test writes into a .blend)
KINDS = ("street", "nonrigid", "instances", "shifted", "markers-and-layers", "gn-instances", "rig", "compositor")


@pytest.fixture(scope="module")
def blends(tmp_path_factory):
    """{kind: .blend} of every test scene (:data:`KINDS` and the refused ones), built in one
    Blender process."""
    root = tmp_path_factory.mktemp("blends")
    return build_many({kind: root / f"{kind}.blend" for kind in (*KINDS, *(k for k, _ in REFUSED))})


@pytest.fixture(scope="module", autouse=True)
def one_blender_for_the_module():
    """Every capture of the module goes to one Blender process (:func:`serving`), except in the
    tests that ask for :func:`fresh_blender`."""
    from asdflow_gt.blender.runner import serving
    with serving():
        yield


@pytest.fixture
def fresh_blender(monkeypatch):
    """Captures of this test start Blender processes of their own, as outside :func:`serving`
    (a test that changes the Blender environment, or compares a fresh process with the served
    one)."""
    from asdflow_gt.blender import runner
    monkeypatch.setattr(runner, "_serve", None)


def captured(tmp_path_factory, blends, kind: str, rgb_samples: int):
    """(blend, capture, samples) of test scene ``kind``: blender-capture, then from-capture (both
    directions)."""
    root = tmp_path_factory.mktemp(f"blender-{kind}")
    blend = blends[kind]
    cap = root / "capture"
    assert main(["blender-capture", str(blend), "--out", str(cap), "--samples", str(rgb_samples)]) == 0
    samples = root / "samples"
    assert main(["from-capture", str(cap), "--out", str(samples), "--direction", "both"]) == 0
    return blend, cap, samples


def test_interior_mask_keeps_pixels_whose_3x3_neighbourhood_is_one_instance():
    inst = np.zeros((6, 7), np.uint32)
    inst[2:5, 3:6] = 4                       # a 3x3 object: of it only its centre is inside
    expected = np.array([[0, 0, 0, 0, 0, 0, 0],
                         [0, 1, 0, 0, 0, 0, 0],  # background: away from the border and the object
                         [0, 1, 0, 0, 0, 0, 0],
                         [0, 1, 0, 0, 1, 0, 0],
                         [0, 1, 0, 0, 0, 0, 0],
                         [0, 0, 0, 0, 0, 0, 0]], bool)
    assert np.array_equal(interior_mask(inst), expected)


@pytest.fixture(scope="module")
def street(tmp_path_factory, blends):
    return captured(tmp_path_factory, blends, "street", 2)


def _project(K, pts):
    return np.stack([K[0, 0] * pts[:, 0] / pts[:, 2] + K[0, 2], K[1, 1] * pts[:, 1] / pts[:, 2] + K[1, 2]], axis=1)


def _flow_of(depth, rows, cols, K, cam1_from_cam0_point):
    """Independent ground truth: unproject (rows, cols) at ``depth``, move, project; (n, 2)."""
    z = depth[rows, cols].astype(np.float64)
    x = (cols - K[0, 2]) / K[0, 0] * z
    y = (rows - K[1, 2]) / K[1, 1] * z
    p1 = cam1_from_cam0_point(np.stack([x, y, z], axis=1))
    return _project(K, p1) - np.stack([cols, rows], axis=1)


def _mover(wc0, wc1, wo0=None, wo1=None):
    M = invert_pose(wc1) @ (np.eye(4) if wo0 is None else wo1 @ invert_pose(wo0)) @ wc0
    return lambda p: p @ M[:3, :3].T + M[:3, 3]


def _object_flow(od, direction, shape, K, wc0, wc1, wo0, wo1):
    """(rows, cols, flow (n, 2)) over an object's whole amodal mask, from its own depth: rigid, or
    from its next/prev points (X_{t+1} = camera_{t+1}_from_world . world_from_object(t+1) . next)."""
    depth = np.zeros(shape, np.float32)
    x0, y0, x1, y1 = od.window
    depth[y0:y1, x0:x1] = od.depth
    rows, cols = np.nonzero(depth > 0)
    points = od.next_points if direction == "forward" else od.prev_points
    if points is None:
        return rows, cols, _flow_of(depth, rows, cols, K, _mover(wc0, wc1, wo0, wo1))
    full = np.zeros(shape + (3,), np.float32)
    full[y0:y1, x0:x1] = points
    M = invert_pose(wc1) @ wo1
    p1 = full[rows, cols].astype(np.float64) @ M[:3, :3].T + M[:3, 3]
    return rows, cols, _project(K, p1) - np.stack([cols, rows], axis=1)


def test_capture_layout_names_and_report(street):
    blend, cap, _ = street
    info = json.loads((cap / "capture.json").read_text())
    assert info["format"] == "asdflow-capture/1" and list(info["cameras"]) == ["Front"]
    assert info["frames"] == [f"{f:06d}" for f in range(1, 6)]
    names = info["blender"]["objects"]
    assert sorted(names.values()) == ["Car", "Person", "Van"]
    car = next(k for k, v in names.items() if v == "Car")
    assert sorted(info["blender"]["members"][car]) == ["Car"] + [f"Car.Wheel.{w}" for w in ("FL", "FR", "RL", "RR")]
    assert info["classes"] == {"24": "person", "26": "car", "27": "truck"}
    K = np.array(info["cameras"]["Front"]["K"])
    # the principal point moves by minus where Cycles takes each pixel's one sample (within the
    # box filter's half width, 0.005 px)
    du, dv = info["blender"]["sample_offset_px"]
    assert 0 < max(abs(du), abs(dv)) < 0.005
    np.testing.assert_allclose(K, [[24 / 36 * 320, 0, 159.5 - du], [0, 24 / 36 * 320, 119.5 - dv], [0, 0, 1]],
                               rtol=1e-6)
    report = json.loads((cap / "blender_report.json").read_text())
    rows = report["standard_flow_vs_vector_pass"]["rows"]
    assert len(rows) == 8 and all(r["pixels"] > 40000 for r in rows)
    assert report["standard_flow_vs_vector_pass"]["worst_within_1e-3"] >= 0.99
    assert report["depth_vs_depth_pass"]["worst_within_1e-4_relative"] >= 0.99
    assert (cap / "frames" / "000001" / "Front" / "rgb.png").is_file()
    assert main(["check-capture", str(cap)]) == 0


def test_standard_flow_equals_blenders_vector_pass(street):
    """Our samples against Blender's own Vector pass (kept as blender.exr), recomputed here."""
    _, cap, samples = street
    paths = find_samples(samples, "forward") + find_samples(samples, "backward")
    assert len(paths) == 8
    seen_occluded = False
    for p in paths:
        s = read_sample(p)
        chans, _, _ = read_channels(cap / "frames" / s.frame / "Front" / "blender.exr")
        theirs = np.dstack([chans[f"{s.direction}.u"], chans[f"{s.direction}.v"]])
        cf = DirectoryCapture(cap).camera_frame(s.frame, "Front")
        inst = cf.instance
        inside = interior_mask(inst) & (cf.depth > 0) & (s.channels["full.valid"] > 0)
        err = np.linalg.norm(s.flow("full") - theirs, axis=2)[inside]
        assert inside.sum() > 40000
        assert np.mean(err <= 1e-3) >= 0.99, (p, np.quantile(err, 0.99))
        # participants' own pixels too (not only the background)
        part = inside & (inst > 0)
        assert part.sum() > 500 and np.mean(np.linalg.norm(s.flow("full") - theirs, axis=2)[part] <= 1e-3) >= 0.99
        seen_occluded |= any(o["level"] is not None and o.get("occluded_pixels", 0) > 0 for o in s.meta["objects"])
        for o in s.meta["objects"]:
            seen_occluded |= o.get("visible_pixels", 1) < o.get("amodal_pixels", 0)
    assert seen_occluded, "the car should pass behind the van"


@pytest.fixture(scope="module")
def nonrigid(tmp_path_factory, blends):
    return captured(tmp_path_factory, blends, "nonrigid", 0)


@pytest.fixture(scope="module")
def instances(tmp_path_factory, blends):
    return captured(tmp_path_factory, blends, "instances", 0)


def test_collection_instance_viewport_hidden_and_text_participants(instances):
    """A collection instance is a participant made of its (made real) objects; participants
    hidden in the viewport but rendered, and an extruded text, are captured like any other."""
    _, cap, samples = instances
    info = json.loads((cap / "capture.json").read_text())
    names = info["blender"]["objects"]
    assert sorted(names.values()) == ["Car", "Person", "Sign", "VanInstance"]
    van = next(k for k, v in names.items() if v == "VanInstance")
    assert [m.split(".")[0] for m in info["blender"]["members"][van]] == ["Van"]
    report = json.loads((cap / "blender_report.json").read_text())
    assert report["standard_flow_vs_vector_pass"]["worst_within_1e-3"] >= 0.99
    c = DirectoryCapture(cap)
    seen = {iid: 0 for iid in map(int, names)}
    for frame in c.info.frames:
        cf = c.camera_frame(frame, "Front")
        for iid in seen:
            seen[iid] += int((cf.instance == iid).sum())
    assert all(n > 200 for n in seen.values()), seen
    # Blender's own Vector pass on each participant's interior pixels
    close = {iid: [] for iid in map(int, names)}
    for p in find_samples(samples, "forward"):
        s = read_sample(p)
        chans, _, _ = read_channels(cap / "frames" / s.frame / "Front" / "blender.exr")
        theirs = np.dstack([chans["forward.u"], chans["forward.v"]])
        inst = c.camera_frame(s.frame, "Front").instance
        inside = interior_mask(inst) & (s.channels["full.valid"] > 0)
        err = np.linalg.norm(s.flow("full") - theirs, axis=2)
        for iid in close:
            close[iid].extend(err[inside & (inst == iid)] <= 1e-3)
    for iid, ok in close.items():
        assert len(ok) > 100 and np.mean(ok) >= 0.99, (names[str(iid)], len(ok), np.mean(ok))


@pytest.mark.parametrize("which", ["street", "nonrigid", "instances"])
def test_every_layer_equals_an_independent_ground_truth(request, which):
    _, cap, samples = request.getfixturevalue(which)
    c = DirectoryCapture(cap)
    frames = c.info.frames
    K = c.info.cameras["Front"].K
    for p in find_samples(samples, "forward") + find_samples(samples, "backward"):
        s = read_sample(p)
        i = frames.index(s.frame)
        j = i + 1 if s.direction == "forward" else i - 1
        cf = c.camera_frame(s.frame, "Front")
        P0, P1 = c.poses(s.frame), c.poses(frames[j])
        wc0, wc1 = P0.world_from_camera["Front"], P1.world_from_camera["Front"]
        full = s.flow("full")
        rows, cols = np.nonzero((cf.instance == 0) & (cf.depth > 0))       # background: static
        np.testing.assert_allclose(full[rows, cols], _flow_of(cf.depth, rows, cols, K, _mover(wc0, wc1)), atol=2e-3)
        for iid, od in cf.objects.items():
            wo0, wo1 = P0.objects[iid].world_from_object, P1.objects[iid].world_from_object
            rows, cols, flow = _object_flow(od, s.direction, cf.depth.shape, K, wc0, wc1, wo0, wo1)
            # standard flow at the object's visible pixels
            vis = cf.instance[rows, cols] == iid
            np.testing.assert_allclose(full[rows, cols][vis], flow[vis], atol=2e-3)
            # its amodal level over the whole amodal mask
            o = next(o for o in s.meta["objects"] if o["instance_id"] == iid)
            if o["level"] is None:
                continue
            mask = s.channels[f"M{o['level']}.instance"][rows, cols] == iid
            assert mask.mean() > 0.95
            np.testing.assert_allclose(s.flow(f"M{o['level']}")[rows, cols][mask], flow[mask], atol=2e-3)


def test_camera_shift_vertical_fit_and_portrait(blends, tmp_path):
    blend = blends["shifted"]
    cap = tmp_path / "capture"
    assert main(["blender-capture", str(blend), "--out", str(cap), "--samples", "0", "--frames", "2:4"]) == 0
    info = json.loads((cap / "capture.json").read_text())
    assert info["frames"] == ["000002", "000003", "000004"]
    cam = info["cameras"]["Front"]
    assert (cam["width"], cam["height"]) == (180, 240)
    K = np.array(cam["K"])
    f = 24 / 20 * 240                       # vertical fit: the sensor height spans the image height
    np.testing.assert_allclose(K[:2, :2], [[f, 0], [0, f]], rtol=1e-6)
    np.testing.assert_allclose(K[:2, 2], [89.5 - 0.08 * 240, 119.5 - 0.05 * 240], atol=6e-3)
    report = json.loads((cap / "blender_report.json").read_text())
    assert report["standard_flow_vs_vector_pass"]["worst_within_1e-3"] >= 0.99
    assert not (cap / "frames" / "000002" / "Front" / "rgb.png").exists()


REFUSED = [
    ("topology", "object 'Person' (participant 'Person') changes its number of vertices"),
    ("subsurf", "its modifiers change the vertex count"),
    ("background-moves", "background object 'House.L' moves"),
    ("ortho", "camera 'Front' is orthographic"),
    ("pano", "camera 'Front' is panoramic"),
    ("no-camera", "no camera"),
    ("no-participant", "no traffic participant"),
    ("bad-class", "asdflow_class 'lorry'"),
    ("hidden-background-moves", "background object 'House.L' moves"),
    ("instance-background-moves", "of the collection instance 'VanInstance') moves"),
    ("animated-visibility", "object 'Person': its render visibility"),
    ("pixel-aspect", "pixel aspect 1.25:1"),
    ("vertex-instances", "instances its children on its verts"),
    ("instance-animated", "object 'Van' of its collection 'VanAsset' is animated"),
    ("unbaked-rigid-body", "object 'Person' (participant 'Person') is in a rigid-body simulation that is not baked"),
    ("displacement", "material 'bumpy' displaces the surface"),
]


@pytest.fixture(scope="class")
def refused_blends(blends):
    return {kind: blends[kind] for kind, _ in REFUSED}


@pytest.fixture(scope="class")
def one_blender():
    """Every capture of the class in one Blender process."""
    from asdflow_gt.blender.runner import serving
    with serving():
        yield


@pytest.mark.usefixtures("one_blender")
class TestRefusedScenes:
    @pytest.mark.parametrize("kind,needle", REFUSED)
    def test_refused_scenes_exit_2_with_one_line_and_no_capture(self, refused_blends, tmp_path, capfd, kind, needle):
        blend = refused_blends[kind]
        out = tmp_path / "capture"
        capfd.readouterr()
        assert main(["blender-capture", str(blend), "--out", str(out), "--samples", "0", "--frames", "1:3"]) == 2
        err = capfd.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and str(blend) in err[0], err
        assert not out.exists()

    def test_one_process_served_every_refusal_and_still_captures(self, refused_blends, blends, tmp_path):
        """A refusal and then a good scene in the same Blender process: the refusal leaves nothing
        behind in it (and the refusals above, where they ran first, went to that process too)."""
        import psutil
        from asdflow_gt.blender import runner
        assert main(["blender-capture", str(refused_blends["ortho"]), "--out", str(tmp_path / "no"), "--samples", "0",
                     "--frames", "1:2"]) == 2
        served = runner._serve.current.proc
        blend = blends["street"]
        assert main(["blender-capture", str(blend), "--out", str(tmp_path / "cap"), "--samples", "0",
                     "--frames", "1:2"]) == 0
        assert runner._serve.current.proc is served and served.poll() is None      # the same process, still up
        assert len(runner._serve.procs) == 1
        assert psutil.Process(served.pid).cmdline()[-1] == "--serve"
        assert list(DirectoryCapture(tmp_path / "cap").info.frames) == ["000001", "000002"]


def test_not_a_blend_file_missing_file_and_missing_environment(blends, fresh_blender, tmp_path, capfd, monkeypatch):
    fake = tmp_path / "scene.blend"
    fake.write_text("not blender")
    for args, needle in [([str(fake)], "not a .blend file"), ([str(tmp_path / "none.blend")], "file is missing"),
                         ([str(tmp_path)], "not a file")]:
        capfd.readouterr()
        assert main(["blender-capture", *args, "--out", str(tmp_path / "out")]) == 2
        err = capfd.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err
    monkeypatch.setenv("ASDFLOW_BLENDER_PYTHON", str(tmp_path / "no-python"))
    blend = blends["street"]
    assert main(["blender-capture", str(blend), "--out", str(tmp_path / "out")]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "make blender" in err[0], err
    assert not (tmp_path / "out").exists()


def test_an_earlier_capture_survives_a_refused_run(street, blends):
    _, cap, _ = street
    before = sorted(p.relative_to(cap) for p in cap.rglob("*"))
    blend = blends["ortho"]
    assert main(["blender-capture", str(blend), "--out", str(cap), "--samples", "0"]) == 2
    assert sorted(p.relative_to(cap) for p in cap.rglob("*")) == before


def test_a_participant_made_of_geometry_nodes_instances(blends, tmp_path):
    """Its mesh is empty: its box comes from the instances it makes, and its render alone holds
    them all (the capture refused it before, 'visible but has no objects/N.exr')."""
    blend = blends["gn-instances"]
    cap = tmp_path / "capture"
    assert main(["blender-capture", str(blend), "--out", str(cap), "--samples", "0", "--frames", "1:3"]) == 0
    info = json.loads((cap / "capture.json").read_text())
    boxes = int(next(k for k, v in info["blender"]["objects"].items() if v == "Boxes"))
    report = json.loads((cap / "blender_report.json").read_text())
    assert report["standard_flow_vs_vector_pass"]["worst_within_1e-3"] >= 0.99
    c = DirectoryCapture(cap)
    for frame in c.info.frames:
        cf = c.camera_frame(frame, "Front")
        visible = cf.instance == boxes
        assert visible.sum() > 100, frame
        od = cf.objects[boxes]
        amodal = np.zeros_like(visible)
        amodal[od.y0:od.y0 + od.depth.shape[0], od.x0:od.x0 + od.depth.shape[1]] = od.mask
        assert not (visible & ~amodal).any(), frame          # every visible pixel inside its amodal mask


def test_a_marker_camera_and_a_second_view_layer_change_nothing(street, blends, tmp_path):
    """A camera bound to a timeline marker would take over the renders, and a view layer other
    than the first crashed the calibration: the capture is the street's, pixel for pixel."""
    _, street_cap, _ = street
    blend = blends["markers-and-layers"]
    cap = tmp_path / "capture"
    assert main(["blender-capture", str(blend), "--out", str(cap), "--samples", "0", "--frames", "1:3",
                 "--cameras", "Front"]) == 0
    a, b = DirectoryCapture(cap), DirectoryCapture(street_cap)
    for frame in a.info.frames:
        x, y = a.camera_frame(frame, "Front"), b.camera_frame(frame, "Front")
        assert np.array_equal(x.depth, y.depth) and np.array_equal(x.instance, y.instance), frame


def test_frames_beyond_the_scenes_range_are_rendered_with_a_warning(street, tmp_path, caplog):
    blend, _, _ = street
    out = tmp_path / "capture"
    assert main(["blender-capture", str(blend), "--out", str(out), "--samples", "0", "--frames", "5:6",
                 "--resolution", "80x60"]) == 0
    warned = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("frames 5:6 reach beyond the scene's frame range 1:5" in m and str(blend) in m for m in warned), warned
    assert json.loads((out / "capture.json").read_text())["frames"] == ["000005", "000006"]


def test_capture_is_deterministic(blends, tmp_path, monkeypatch):
    """The street captured in the module's served Blender process and again in a fresh one (two
    frames at 160x120, RGB included): byte for byte the same files."""
    from asdflow_gt.blender import runner
    blend = blends["street"]
    args = ["--samples", "2", "--frames", "2:3", "--resolution", "160x120"]
    assert main(["blender-capture", str(blend), "--out", str(tmp_path / "served"), *args]) == 0
    monkeypatch.setattr(runner, "_serve", None)
    assert main(["blender-capture", str(blend), "--out", str(tmp_path / "fresh"), *args]) == 0
    files = sorted(p.relative_to(tmp_path / "served") for p in (tmp_path / "served").rglob("*") if p.is_file())
    assert any(p.name == "rgb.png" for p in files) and any(p.parent.name == "objects" for p in files)
    for p in files:
        if p.name != "blender_report.json":
            assert (tmp_path / "fresh" / p).read_bytes() == (tmp_path / "served" / p).read_bytes(), p


#: render-sequence --renderer blender of town 7 (clear weather and a moving ego: town 0 creeps, so
#: frame differences are small and Cycles' denoised noise weighs on the photometric ratio, 0.46 at 8
#: samples), with a camera model on its RGB frames
TOWN_SEQUENCE = ["render-sequence", "--renderer", "blender", "--seed", "7", "--frames", "2", "--resolution",
                 "200x120", "--cameras", "front", "--samples", "4", "--noise", "0.02", "--vignetting", "0.4"]


@pytest.fixture(scope="module")
def town_sequence(tmp_path_factory):
    """(exit code, its folder: out/ and cap/, {frame index: Cycles frame after the camera model})
    of :data:`TOWN_SEQUENCE`; every frame the camera model is applied to must change."""
    import asdflow_gt.blender.town as blender_town
    tmp = tmp_path_factory.mktemp("town-sequence")
    modelled = {}
    apply_camera_model = blender_town.apply_camera_model

    def spy(rgb, K, cam, seed, frame_index):
        modelled[frame_index] = out = apply_camera_model(rgb, K, cam, seed, frame_index)
        assert not np.array_equal(out, rgb)
        return out
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(blender_town, "apply_camera_model", spy)
        code = main([*TOWN_SEQUENCE, "--out", str(tmp / "out"), "--capture-dir", str(tmp / "cap")])
    return code, tmp, modelled


@pytest.fixture(scope="module")
def town_both(town_sequence):
    """(scene, its Cycles capture, its pyrender rendering): the scene of :data:`TOWN_SEQUENCE` (the
    same content: its hash is the report's), its capture as render-sequence wrote it, and the
    same scene rendered by the GL backend in this process."""
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.render.scene import scene_hash
    from asdflow_gt.render.town import town_scene
    code, tmp, _ = town_sequence
    assert code == 0
    scene = town_scene(7, n_frames=2, width=200, height=120).with_overrides(
        n_frames=2, cameras=["front"], resolution=(200, 120), camera_model={"vignetting": 0.4, "noise": 0.02})
    report = json.loads((tmp / "out" / "town_0007" / "report.json").read_text())
    assert scene_hash(scene) == report["scene_hash"]
    return scene, DirectoryCapture(tmp / "cap"), render_capture(scene)


def _at_silhouette(instance: np.ndarray, pixels) -> np.ndarray:
    """Whether each (row, col) has a 4-neighbour of another instance."""
    H, W = instance.shape
    rows, cols = pixels
    out = np.zeros(rows.shape, bool)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        r, c = np.clip(rows + dy, 0, H - 1), np.clip(cols + dx, 0, W - 1)
        out |= instance[r, c] != instance[rows, cols]
    return out


def test_town_through_cycles_agrees_with_pyrender_except_at_silhouettes(town_both):
    scene, blender, gl = town_both
    assert blender.info.frames == gl.capture.info.frames
    keys = [(f, c) for f in blender.info.frames for c in blender.info.cameras]
    assert sorted(keys) == sorted(gl.capture.frames_by_camera)
    for key in keys:
        cb, cg = blender.camera_frame(*key), gl.capture.frames_by_camera[key]
        differ = np.nonzero(cb.instance != cg.instance)
        assert differ[0].size <= 0.002 * cb.instance.size, key
        assert np.all(_at_silhouette(cb.instance, differ) | _at_silhouette(cg.instance, differ)), key
        both = (cb.depth > 0) & (cg.depth > 0) & (cb.instance == cg.instance)
        rel = np.abs(cb.depth - cg.depth)[both] / cg.depth[both]
        # the GL backend's depth comes from a 24-bit buffer (step z^2 / znear * 2^-24): p99 ~1e-4 on the town
        assert np.mean(rel <= 1e-3) >= 0.999 and np.quantile(rel, 0.99) < 5e-4, (key, np.quantile(rel, 0.99))
        assert ((cb.depth > 0) != (cg.depth > 0)).sum() <= 0.001 * cb.depth.size
        assert sorted(cb.objects) == sorted(cg.objects), key
        for oid, ob in cb.objects.items():
            og = cg.objects[oid]
            mb, mg = np.zeros(cb.depth.shape, bool), np.zeros(cb.depth.shape, bool)
            for m, od in ((mb, ob), (mg, og)):
                x0, y0, x1, y1 = od.window
                m[y0:y1, x0:x1] = od.mask
            assert (mb != mg).sum() <= max(3, 0.05 * mg.sum()), (key, oid)
        np.testing.assert_array_equal(np.sort(np.unique(cb.instance)), np.sort(np.unique(cg.instance)))
    # the same objects exist at the same frames, with the same poses (float32 keyframes)
    for f in blender.info.frames:
        pb, pg = blender.poses(f), gl.capture.poses(f)
        assert sorted(pb.objects) == sorted(o for o in pg.objects if o in pb.objects)
        for oid, o in pb.objects.items():
            np.testing.assert_allclose(o.world_from_object, pg.objects[oid].world_from_object, atol=2e-5)


def test_render_sequence_with_blender_is_consistent(town_sequence):
    from asdflow_gt.io import read_png
    code, tmp, modelled = town_sequence
    assert code == 0
    report = json.loads((tmp / "out" / "town_0007" / "report.json").read_text())
    c = report["consistency"]["sequence"]
    assert report["renderer"] == "blender" and c["depth_ok"] and c["photometric_ok"]
    # the camera model is on the Cycles frames too; the photometric check warps them before it
    assert report["camera_model"] == {"front": {"exposure_ev": 0.0, "vignetting": 0.4, "noise": 0.02}}
    assert sorted(modelled) == [0, 1]
    assert np.array_equal(read_png(tmp / "cap" / "frames" / "000001" / "front" / "rgb.png"), modelled[1])
    assert c["fraction_within_1e-3"] >= 0.99
    assert len(report["levels"]["objects_per_level"]) >= 3
    agreement = report["render"]["blender_passes_agreement"]
    assert agreement["standard_flow_vs_vector_pass"] >= 0.99 and agreement["depth_vs_depth_pass"] >= 0.99
    assert (tmp / "cap" / "frames" / "000000" / "front" / "rgb.png").is_file()
    assert main(["check-capture", str(tmp / "cap")]) == 0


def test_bending_person_and_spinning_wheels_carry_next_and_prev(nonrigid):
    """The person bends at an armature joint, the car's child wheels spin: both get next.*/prev.*,
    and their flow equals Blender's Vector pass; moved rigidly instead, much of it would not."""
    _, cap, samples = nonrigid
    info = json.loads((cap / "capture.json").read_text())
    objects = {v: int(k) for k, v in info["blender"]["objects"].items()}
    assert sorted(info["blender"]["nonrigid"]) == sorted(str(objects[n]) for n in ("Car", "Person"))
    c = DirectoryCapture(cap)
    frames = c.info.frames
    within, within_rigid, nonrigid_px = [], [], 0
    for p in find_samples(samples, "forward") + find_samples(samples, "backward"):
        s = read_sample(p)
        cf = c.camera_frame(s.frame, "Front")
        for name in ("Car", "Person"):
            od = cf.objects[objects[name]]
            assert (od.next_points is not None) == (s.frame != frames[-1])
            assert (od.prev_points is not None) == (s.frame != frames[0])
        chans, _, _ = read_channels(cap / "frames" / s.frame / "Front" / "blender.exr")
        theirs = np.dstack([chans[f"{s.direction}.u"], chans[f"{s.direction}.v"]])
        inside = interior_mask(cf.instance) & (cf.instance > 0) & (s.channels["full.valid"] > 0)
        err = np.linalg.norm(s.flow("full") - theirs, axis=2)
        within.append(err[inside])
        # the rigid motion of the pose alone, at the same pixels
        i = frames.index(s.frame)
        j = i + 1 if s.direction == "forward" else i - 1
        P0, P1 = c.poses(s.frame), c.poses(frames[j])
        K = c.info.cameras["Front"].K
        for iid in (objects["Car"], objects["Person"]):
            rows, cols = np.nonzero(inside & (cf.instance == iid))
            rigid = _flow_of(cf.depth, rows, cols, K, _mover(P0.world_from_camera["Front"], P1.world_from_camera["Front"],
                                                             P0.objects[iid].world_from_object,
                                                             P1.objects[iid].world_from_object))
            within_rigid.append(np.linalg.norm(rigid - theirs[rows, cols], axis=1) <= 1e-3)
            nonrigid_px += rows.size
    assert nonrigid_px > 1000
    errors = np.concatenate(within)
    assert np.mean(errors <= 1e-3) >= 0.99
    # with the sample offset folded into K, the per-pixel points land within 1e-4 px (without it,
    # ~7e-4 px everywhere)
    assert np.quantile(errors, 0.99) < 2e-4, np.quantile(errors, 0.99)
    assert np.concatenate(within_rigid).mean() < 0.95


def test_a_forked_child_reads_exr_after_blender_and_gl(town_both, tmp_path):
    """A process that rendered with both backends can still fork workers that decode EXRs (the
    OpenEXR pool is stopped before a fork; dropping it in the child crashed here)."""
    from asdflow_gt.io.exr import read_parts, write_channels
    path = tmp_path / "x.exr"
    write_channels(path, {"Z": np.ones((4, 4), np.float32)})
    read_parts(path)
    pid = os.fork()
    if pid == 0:
        try:
            chans, _, _ = read_parts(path)
            os._exit(0 if float(chans["Z"].sum()) == 16.0 else 3)
        except BaseException:
            os._exit(4)
    _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0, status


def test_class_on_an_animated_empty_with_a_mirrored_child_mesh(blends, tmp_path):
    blend = blends["rig"]
    cap = tmp_path / "capture"
    assert main(["blender-capture", str(blend), "--out", str(cap), "--samples", "0", "--frames", "1:3"]) == 0
    info = json.loads((cap / "capture.json").read_text())
    names = info["blender"]["objects"]
    rig = next(k for k, v in names.items() if v == "VanRig")
    assert info["blender"]["members"][rig] == ["Van"] and info["blender"]["nonrigid"] == {}
    report = json.loads((cap / "blender_report.json").read_text())
    assert report["standard_flow_vs_vector_pass"]["worst_within_1e-3"] >= 0.99
    c = DirectoryCapture(cap)
    assert np.linalg.det(c.poses("000001").objects[int(rig)].world_from_object[:3, :3]) > 0
    assert c.camera_frame("000002", "Front").objects[int(rig)].mask.sum() > 1000


def test_the_example_script_writes_its_blend_into_a_new_folder(tmp_path):
    out = tmp_path / "new" / "street.blend"
    subprocess.run([str(BLENDER), str(ROOT / "examples" / "blender_scene.py"), str(out)], check=True,
                   capture_output=True)
    from asdflow_gt.blender import check_blend_file
    assert check_blend_file(out) == out           # Blender 5 writes zstd-compressed .blend files


@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM"])
def test_the_blender_worker_dies_with_its_parent(blends, fresh_blender, tmp_path, sig):
    """kill -9 of a process running blender-capture takes its Blender worker with it at once, and
    leaves no capture; ``kill`` (SIGTERM) also removes the temporary folders and exits 143."""
    import psutil
    import signal
    import time
    blend = blends["street"]
    out = tmp_path / "capture"
    tmp = tmp_path / "tmp"                     # its temporary folders (kill -9 leaves them)
    tmp.mkdir()
    parent = subprocess.Popen([sys.executable, "-m", "asdflow_gt.cli", "blender-capture", str(blend), "--out", str(out),
                               "--samples", "4096"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env=dict(os.environ, TMPDIR=str(tmp)))
    try:
        worker, t0 = None, time.monotonic()
        while worker is None and time.monotonic() - t0 < 60:
            time.sleep(0.2)
            worker = next((c for c in psutil.Process(parent.pid).children()
                           if any(a.endswith("inside/main.py") for a in c.cmdline())), None)
        assert worker is not None, "the worker did not start"
        # into the first RGB render (4096 samples: minutes), far from its next progress line (sent
        # after it): the first object-alone render of frame 1 is written (its raw folder is in
        # TMPDIR), the RGB render follows the last one (tens of ms each)
        objects = None
        while not objects and worker.is_running() and time.monotonic() - t0 < 60:
            time.sleep(0.1)
            objects = list(tmp.glob("asdflow-blender-raw-*/000001/Front/objects/*.exr"))
        assert objects, "the worker did not reach frame 1's renders"
        time.sleep(0.5)
        assert not list(tmp.glob("asdflow-blender-raw-*/000001/Front/rgb.png"))
        os.kill(parent.pid, getattr(signal, sig))
        code = parent.wait(timeout=30)
        # at once, by the kernel (a write to the closed progress pipe would take minutes)
        gone, alive = psutil.wait_procs([worker], timeout=3)
        for p in alive:
            p.kill()
        assert gone, "the Blender worker outlived its parent"
    finally:
        if parent.poll() is None:
            parent.kill()
    assert not out.exists()
    if sig == "SIGTERM":
        assert code == 128 + signal.SIGTERM
        assert list(tmp.iterdir()) == []


def test_the_scenes_compositor_writes_nothing(blends, tmp_path):
    """Our renders switch the compositor off: its File Output node would write files of its own
    (into ``{blend}.compositor/``)."""
    blend = blends["compositor"]
    assert main(["blender-capture", str(blend), "--out", str(tmp_path / "capture"), "--samples", "1",
                 "--frames", "1:2", "--resolution", "64x48"]) == 0
    assert not Path(f"{blend}.compositor").exists()
    assert (tmp_path / "capture" / "frames" / "000001" / "Front" / "rgb.png").is_file()


def test_fog_over_a_cycles_frame_follows_pyrenders_model():
    from asdflow_gt.blender.town import foggy
    from asdflow_gt.render.scene import Lighting
    rgb = np.full((2, 3, 3), 200, np.uint8)
    depth = np.array([[0.0, 1.0, 50.0], [10.0, 10.0, 1e4]], np.float32)
    light = Lighting(fog_density=0.02, fog_color=(0.5, 0.5, 0.5))
    out = foggy(rgb, depth, light).astype(np.float64)
    fog = np.rint(0.5 * 255)
    assert np.all(out[0, 0] == fog) and np.all(out[1, 2] == fog)          # sky and far away: all fog
    t = np.exp(-0.02 * 10.0)
    lin = (200 / 255) ** 2.2 * t + 0.5 ** 2.2 * (1 - t)
    assert np.all(out[1, 0] == np.rint(lin ** (1 / 2.2) * 255))
    assert out[0, 1, 0] > out[1, 0, 0] > out[0, 2, 0] > fog               # fades with depth
