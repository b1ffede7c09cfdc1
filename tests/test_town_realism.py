"""The ego's drive (render/town/drive.py: paths, speed profiles, pitch and roll; analytic checks), the town's
manoeuvres and determinism, the flat id colours of the FLAT shaders, and the realism report."""
import json
from pathlib import Path

import numpy as np
import pytest

from asdflow_gt.render.town import drive as dr
from asdflow_gt.render.scene import Trajectory, Waypoint, placement, scene_hash
from asdflow_gt.render.town import town_scene
from asdflow_gt.render.town.generate import HALF_ROAD

pytestmark = pytest.mark.slow          # renders towns or runs the docs: the slow part (docs/testing.md)

REPO = Path(__file__).resolve().parents[1]
EXTERNAL = REPO.parent / "shared" / "external"


def test_path_arc_is_a_quarter_circle():
    p = dr.Path((0.0, 0.0), 0.0, 10.0, radius_m=8.0, turn_deg=90.0)
    assert p.arc_m == pytest.approx(4 * np.pi)
    x, y, yaw, k = p.pose(np.array([5.0, 10.0, 10.0 + 2 * np.pi, 10.0 + 4 * np.pi, 10.0 + 4 * np.pi + 3.0]))
    assert (x[0], y[0], yaw[0], k[0]) == pytest.approx((5.0, 0.0, 0.0, 0.0))
    # half way round: 45 degrees, on the circle about (10, 8)
    assert yaw[2] == pytest.approx(45.0) and k[2] == pytest.approx(1 / 8)
    assert np.hypot(x[2] - 10.0, y[2] - 8.0) == pytest.approx(8.0)
    assert (x[3], y[3], yaw[3]) == pytest.approx((18.0, 8.0, 90.0))
    assert (x[4], y[4], yaw[4], k[4]) == pytest.approx((18.0, 11.0, 90.0, 0.0))
    r = dr.Path((0.0, 0.0), 0.0, 0.0, radius_m=5.0, turn_deg=-90.0)
    x, y, yaw, k = r.pose(np.array([r.arc_m]))
    assert (x[0], y[0], yaw[0], k[0]) == pytest.approx((5.0, -5.0, -90.0, 0.0))


def test_lane_change_is_a_half_cosine():
    p = dr.Path((0.0, 0.0), 0.0, 100.0, shift_m=-3.5, shift_start_m=10.0, shift_length_m=40.0)
    x, y, yaw, k = p.pose(np.array([5.0, 30.0, 50.0, 60.0]))
    assert np.allclose(x, [5.0, 30.0, 50.0, 60.0]) and np.allclose(y, [0.0, -1.75, -3.5, -3.5])
    slope = -3.5 * np.pi / 80.0                     # the steepest point, half way
    assert yaw[1] == pytest.approx(np.degrees(np.arctan(slope))) and k[1] == pytest.approx(0.0, abs=1e-12)
    assert yaw[0] == yaw[3] == 0.0
    _, _, _, k = p.pose(np.array([10.0 + 1e-9]))
    assert k[0] == pytest.approx(-3.5 * (np.pi / 40.0) ** 2 / 2, rel=1e-6)   # turning right at first
    with pytest.raises(ValueError, match="lane change"):
        dr.Path((0.0, 0.0), 0.0, 20.0, shift_m=3.5, shift_start_m=10.0, shift_length_m=40.0)


def test_speed_profile_braking_to_a_stop_is_exact():
    v0, b = 10.0, 2.5
    sp = dr.SpeedProfile(v0, ((1.0, 0.0), (v0 / b, -b), (2.0, 0.0), (4.0, 2.0)))
    s, v, a = sp.state(np.array([0.5, 1.0 + 2.0, 1.0 + 4.0, 6.0, 7.0 + 1.0, 20.0]))
    assert s[0] == pytest.approx(5.0) and v[0] == 10.0 and a[0] == 0.0
    assert v[1] == pytest.approx(5.0) and a[1] == -b
    assert s[1] == pytest.approx(10.0 + 10.0 * 2.0 - 0.5 * b * 4.0)
    stop = 10.0 + v0 ** 2 / (2 * b)
    assert (s[2], v[2]) == pytest.approx((stop, 0.0))             # stands at the stop point
    assert (s[3], v[3]) == pytest.approx((stop, 0.0))
    assert (s[4], v[4], a[4]) == pytest.approx((stop + 1.0, 2.0, 2.0))
    assert v[5] == pytest.approx(8.0) and a[5] == 0.0
    with pytest.raises(ValueError, match="negative"):
        dr.SpeedProfile(1.0, ((1.0, -2.0),))


def test_manoeuvres_stop_at_the_line_and_turn_at_the_arc():
    rng = np.random.default_rng(3)
    stop = dr.manoeuvre(rng, "stop", start=(0.0, 0.0), event_s=30.0)
    t = np.linspace(0, stop.speed.duration, 2001)
    s, v, _ = stop.speed.state(t)
    assert s.max() >= 30.0 and np.isclose(s[v == 0].min(), 30.0)          # standing exactly at the line
    assert np.all(np.diff(s) >= -1e-12)
    turn = dr.manoeuvre(rng, "left", start=(0.0, 0.0), event_s=20.0, radius_m=11.0)
    t = np.linspace(0, turn.speed.duration, 4001)
    s, v, a = turn.speed.state(t)
    on_arc = (s > 20.0) & (s < 20.0 + turn.path.arc_m)
    assert on_arc.any() and np.allclose(a[on_arc], 0.0) and np.ptp(v[on_arc]) < 1e-9
    assert v[on_arc][0] ** 2 / 11.0 <= 3.0 + 1e-9                          # lateral acceleration bounded
    _, _, yaw, _ = turn.path.pose(s)
    assert yaw[0] == 0.0 and yaw[-1] == pytest.approx(90.0)
    with pytest.raises(ValueError, match="unknown"):
        dr.manoeuvre(rng, "reverse", event_s=1.0)


def test_body_pitches_when_braking_and_rolls_out_of_a_turn():
    rng = np.random.default_rng(0)
    brake = dr.Drive("stop", dr.Path((0, 0), 0.0, 1e4), dr.SpeedProfile(10.0, ((2.0, -3.0), (10.0, 0.0))), 0.0)
    pitch, roll = dr.body_angles(brake, np.array([1.9]), np.random.default_rng(1))
    steady = dr.PITCH_DEG_PER_MPS2 * -3.0 * (1 - np.exp(-1.9 / dr.SUSPENSION_S))
    assert pitch[0] == pytest.approx(steady, abs=3 * dr.VIBRATION_DEG + 0.01) and pitch[0] < -0.5
    turn = dr.Drive("left", dr.Path((0, 0), 0.0, 0.0, 10.0, 180.0), dr.SpeedProfile(5.0, ((20.0, 0.0),)), 0.0)
    _, roll = dr.body_angles(turn, np.array([3.0]), rng)
    assert roll[0] == pytest.approx(dr.ROLL_DEG_PER_MPS2 * 25.0 / 10.0, abs=3 * dr.VIBRATION_DEG + 0.01)
    standing = dr.Drive("stop", dr.Path((0, 0), 0.0, 1e4), dr.SpeedProfile(0.0, ((5.0, 0.0),)), 0.0)
    p, r = dr.body_angles(standing, np.array([1.0, 2.0]), rng)
    assert np.all(p == 0) and np.all(r == 0)                              # no vibration at rest


def test_waypoint_pitch_and_roll_reach_the_pose():
    traj = Trajectory((Waypoint(0.0, (0, 0, 0), 0.0, 2.0, -1.0), Waypoint(1.0, (1, 0, 0), 0.0, 4.0, 1.0)))
    assert np.allclose(traj.pose(0.5), placement((0.5, 0, 0), 0.0, 3.0, 0.0))
    nose = traj.pose(0.0)[:3, 0]
    assert np.degrees(np.arcsin(nose[2])) == pytest.approx(2.0)            # pitch > 0: nose up
    left = placement((0, 0, 0), 0.0, 0.0, 5.0)[:3, 1]
    assert np.degrees(np.arcsin(left[2])) == pytest.approx(5.0)            # roll > 0: left side up
    with pytest.raises(ValueError, match="within"):
        Waypoint(0.0, (0, 0, 0), 0.0, 95.0)


@pytest.mark.parametrize("kind", dr.MANOEUVRES)
def test_town_manoeuvres(kind):
    scene = town_scene(5, n_frames=12, rig="kitti", manoeuvre_kind=kind)
    wps = scene.rig.trajectory.waypoints
    xy = np.array([w.xyz[:2] for w in wps])
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1) * scene.frame_rate_hz
    assert step.max() < 17.0                                             # m/s, town speeds
    assert any(abs(w.pitch_deg) > 0 or abs(w.roll_deg) > 0 for w in wps)
    if kind == "cruise":                 # straight on, or a lane change of a few degrees
        assert all(abs(w.yaw_deg) < 10 for w in wps)
    # nobody stands in the ego car's way
    for o in scene.objects:
        pos = np.array([o.trajectory.pose(scene.time(i))[:2, 3] for i in range(scene.n_frames)])
        assert np.min(np.linalg.norm(pos - xy, axis=1)) > 2.5, o
    # the ego never leaves the road of the main or the cross street
    x_int = {round(b.xyz[0], 2) for b in scene.background if b.class_name == "road" and b.yaw_deg == 90.0}
    assert len(x_int) == 1
    xi = x_int.pop()
    assert np.all((np.abs(xy[:, 1]) < HALF_ROAD) | (np.abs(xy[:, 0] - xi) < HALF_ROAD))


def test_town_turns_somewhere_and_is_deterministic():
    a, b = town_scene(37, n_frames=3, rig="kitti"), town_scene(37, n_frames=3, rig="kitti")
    assert a == b and scene_hash(a) == scene_hash(b)
    assert scene_hash(town_scene(38, n_frames=3, rig="kitti")) != scene_hash(a)
    yaws = [town_scene(s, n_frames=3).rig.trajectory.waypoints for s in range(25)]
    assert any(abs(w[-1].yaw_deg - w[0].yaw_deg) > 1.0 for w in yaws)        # some sequences turn
    for rate in (30.0, 12.5):           # the ego's waypoints sit exactly on the frame times
        scene = town_scene(1, n_frames=31, frame_rate_hz=rate)
        assert [w.t for w in scene.rig.trajectory.waypoints] == [scene.time(i) for i in range(31)]


def test_flat_shader_edit_is_guarded():
    from asdflow_gt.render.gl.patches import FLAT_SHADER_EDITS, _flat_source
    text = "in vec4 color_0;\nout vec4 color_multiplier;\n"
    assert "flat out vec4 color_multiplier;" in _flat_source("flat.vert", text)
    with pytest.raises(RuntimeError, match="flat.frag"):
        _flat_source("flat.frag", "in vec4 something_else;")
    assert set(FLAT_SHADER_EDITS) == {"flat.vert", "flat.frag"}


def test_flat_id_colours_are_installed():
    from asdflow_gt.render.gl.backend import offscreen_renderer
    pc = offscreen_renderer()._renderer._program_cache
    assert pc.get_program._asdflow_flat
    prog = pc.get_program("flat.vert", "flat.frag", defines={"COLOR_0_LOC": 2, "NORMAL_LOC": 1})
    assert "flat out vec4 color_multiplier;" in prog._load(str(Path(pc.shader_dir) / "flat.vert"))


@pytest.mark.skipif(not (EXTERNAL / "kitti").is_dir(), reason="../shared/external is not beside the repository")
def test_realism_report(tmp_path):
    from asdflow_gt.dataset.kitti import read_kitti_flow
    from asdflow_gt.stats.realism import kitti_ground_truth, realism_report
    gt = kitti_ground_truth(EXTERNAL)
    assert len(gt["2012"]) == 5 and len(gt["2015"]) == 5
    doc = realism_report(tmp_path / "r", external=EXTERNAL, seeds=range(4, 5), frames=2)
    assert (tmp_path / "r" / "fig4.png").is_file() and (tmp_path / "r" / "histograms.png").is_file()
    first = json.loads((tmp_path / "r" / "realism.json").read_text())
    # deterministic, any --jobs (the second run without the image statistics, to save a render of RGB)
    realism_report(tmp_path / "r2", external=EXTERNAL, sequences=1, frames=2, seed0=4, n_jobs=2, images=False)
    again = json.loads((tmp_path / "r2" / "realism.json").read_text())
    assert again.pop("images") is None and again["settings"].pop("images") is False
    first.pop("images"), first["settings"].pop("images")
    assert again == first
    assert "real against real" in (tmp_path / "r" / "realism.md").read_text()
    assert doc["samples"] == 1 and doc["settings"]["seeds"] == [4, 5]
    px = doc["valid_pixels"]
    assert 100_000 < px["town_sensor_matched"] <= px["town_vehicles_whole"] <= px["town_dense"]
    assert px["town_sensor_matched"] < px["town_dense"]                    # the lidar misses the facades up there
    # the sensor-matched counts are the dense ones less what the lidar cannot see: never more in any bin
    counts = doc["counts"]
    assert all(np.all(np.array(counts["town_sensor_matched"][h]) <= np.array(counts["town_dense"][h]))
               for h in counts["town_dense"])
    # image statistics: one first frame of ours against KITTI's 6 pictures, and KITTI's halves
    im = doc["images"]
    assert im["town_images"] == 1 and im["kitti_images"] == 6 and set(im["rows"]) == {"kitti_even_vs_odd", "town_vs_kitti"}
    assert im["rows"]["town_vs_kitti"]["spectrum_slope"] == pytest.approx(
        im["mean_spectrum_slope"]["town"] - im["mean_spectrum_slope"]["kitti"], abs=2e-6)
    assert -4 < im["mean_spectrum_slope"]["kitti"] < -1.5 and "Image statistics" in (tmp_path / "r" / "realism.md").read_text()
    # the real-against-real direction JS, recomputed here with numpy alone on the documented bins
    def direction_hist(paths):
        h = np.zeros(72)
        for p in paths:
            f, valid = read_kitti_flow(p)
            u, v = f[..., 0][valid].astype(np.float64), f[..., 1][valid].astype(np.float64)
            moving = np.hypot(u, v) > 0
            ang = np.degrees(np.arctan2(v[moving], u[moving]))
            k = np.floor((ang + 182.5) / 5.0).astype(int) % 72
            h += np.bincount(k, minlength=72)
        return h / h.sum()
    p, q = direction_hist(gt["2015"]), direction_hist(gt["2012"])
    m = (p + q) / 2
    kl = lambda a: np.sum(a[a > 0] * np.log(a[a > 0] / m[a > 0]))
    assert doc["js_nats"]["real_2015_vs_2012"]["direction"] == pytest.approx(0.5 * kl(p) + 0.5 * kl(q), abs=1e-4)
    assert 0 < doc["js_nats"]["town_vs_kitti"]["direction"] < np.log(2)
    # above the lidar's view: KITTI's share of valid pixels there, recomputed from the files
    ab = doc["above_view"]
    assert ab["rows"] == 136 and len(ab["kitti_images"]) == 6
    for year in ("2012", "2015"):
        valid = [read_kitti_flow(p)[1] for p in gt[year]]
        share = sum(int(v[:136].sum()) for v in valid) / sum(int(v.sum()) for v in valid)
        assert ab["valid_share"][f"kitti_{year}"] == pytest.approx(share, abs=1e-4) and share < 0.02
    assert 0 < ab["valid_share"]["town"] < 1 and 0 < ab["surface_share"]["town"] < 1
    assert ab["surface_share"]["kitti_images_at_least"] > 0.5      # KITTI's pictures: mostly facades and trees there
    assert "Above the lidar's view" in (tmp_path / "r" / "realism.md").read_text()


def test_above_view_rows_are_those_more_than_3_degrees_up():
    from asdflow_gt.stats.realism import KITTI_K, above_view_rows
    elevation = np.degrees(np.arctan((KITTI_K[1, 2] - np.arange(375)) / KITTI_K[1, 1]))
    assert above_view_rows(KITTI_K) == int(np.count_nonzero(elevation > 3.0)) == 136
    assert above_view_rows(KITTI_K, 0.0) == 173 and above_view_rows(KITTI_K, 89.0) == 0


def test_sky_mask_finds_smooth_bright_sky_from_the_top_only():
    from asdflow_gt.stats.realism import sky_mask
    rng = np.random.default_rng(3)
    img = np.zeros((120, 160, 3), np.uint8)
    img[:50] = (110, 150, 225)                                   # blue sky
    img[:50, :, 2] -= np.linspace(0, 20, 50).astype(np.uint8)[:, None]     # a smooth gradient
    img[50:] = rng.integers(40, 200, (70, 160, 3))               # texture: a facade, trees
    img[70:110, 40:100] = 240                                    # smooth and white, not touching the top
    sky = sky_mask(img)
    assert sky[:50].all()                                        # to its edge (the window's fringe grown back)
    assert not sky[58:].any() and sky[50:58].mean() < 0.2        # at most 8 px into bright texture pixels
    img[:50, :, 2] = 100                                         # grey, not blue, under 200: not sky
    assert not sky_mask(img).any()
    with pytest.raises(ValueError, match="RGB"):
        sky_mask(img[..., 0])


def test_rgb_looks_leave_every_ground_truth_pass_alone():
    """Shadows, fog and 2x2 supersampling change the RGB only: depth, instance, semantic, the
    empty-scene depth and every object pass are bit-identical to those of the plain look, and to
    those of a render with RGB of the first frame only (``RenderOptions(rgb_frames=1)``, what the
    realism report uses; its second frame is drawn as with ``RenderOptions(rgb=False)``)."""
    import dataclasses
    from asdflow_gt.render.gl.capture import RenderOptions, render_capture
    from asdflow_gt.render.scene import Lighting
    base = town_scene(1, n_frames=2, width=96, height=54).with_overrides(cameras=["front"])
    plain = dataclasses.replace(base, lighting=Lighting(), rig=dataclasses.replace(
        base.rig, cameras=tuple(dataclasses.replace(c, rgb_supersampling=1) for c in base.rig.cameras)))
    looks = dataclasses.replace(plain, lighting=Lighting(shadows=1, fog_density=0.02, sun_color=(1.0, 0.7, 0.4)),
                                rig=base.rig)
    a, b = render_capture(plain).capture, render_capture(looks).capture
    # RGB of the first frame only (the realism report's image statistics): frame 1 is drawn without RGB
    c = render_capture(looks, options=RenderOptions(rgb_frames=1)).capture
    assert np.array_equal(c.camera_frame("000000", "front").rgb, b.camera_frame("000000", "front").rgb)
    with pytest.raises(ValueError, match="rgb_frames"):
        RenderOptions(rgb_frames=0)
    for frame in ("000000", "000001"):
        fa, fb, fc = (x.camera_frame(frame, "front") for x in (a, b, c))
        assert (fc.rgb is None) == (frame == "000001")
        for name in ("depth", "instance", "semantic", "background"):
            assert np.array_equal(getattr(fa, name), getattr(fb, name)), name
            assert np.array_equal(getattr(fa, name), getattr(fc, name)), name
        assert fa.objects.keys() == fb.objects.keys() == fc.objects.keys()
        for oid in fa.objects:
            assert np.array_equal(fa.objects[oid].depth, fb.objects[oid].depth)
            assert np.array_equal(fa.objects[oid].depth, fc.objects[oid].depth)
            assert (fa.objects[oid].x0, fa.objects[oid].y0) == (fc.objects[oid].x0, fc.objects[oid].y0)
        assert fa.rgb.shape == fb.rgb.shape and not np.array_equal(fa.rgb, fb.rgb)
        # the sky is all fog: its colour is the fog colour's (but where a pixel's other samples see
        # an edge: the picture is anti-aliased, the depth is not)
        sky = fb.depth == 0
        fog = np.all(np.abs(fb.rgb[sky].astype(int) - np.round(np.array((0.75, 0.78, 0.8)) * 255)) <= 1, axis=1)
        assert sky.sum() > 100 and 0.8 < fog.mean() < 1.0


def test_realism_without_kitti_is_one_line_and_exit_2(tmp_path, capsys):
    from asdflow_gt.cli import main
    assert main(["realism", "--external", str(tmp_path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path) in err[0] and "KITTI 2012" in err[0]
    assert not (tmp_path / "r").exists()
