"""The optional camera model (exposure, vignetting, noise): its formulas, its determinism, and
that it changes the RGB frames only (every ground-truth pass and the photometric check as before)."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from asdflow_gt.render.finish import READ_FLOOR, apply_camera_model, has_camera_model
from asdflow_gt.render.scene import CameraSpec, scene_from_dict, scene_hash, scene_to_dict

pytestmark = pytest.mark.slow          # renders towns or runs the docs: the slow part (docs/testing.md)


def cam(**model):
    return SimpleNamespace(name="front", **{"exposure_ev": 0.0, "vignetting": 0.0, "noise": 0.0, **model})


K = np.array([[100.0, 0, 39.5], [0, 100.0, 29.5], [0, 0, 1]])
GREY = np.full((60, 80, 3), 128, np.uint8)


def linear(rgb):
    return (rgb.astype(np.float64) / 255.0) ** 2.2


def test_no_model_returns_the_frame_itself():
    assert not has_camera_model(cam()) and apply_camera_model(GREY, K, cam(), 0, 0) is GREY


def test_exposure_scales_linear_light_by_two_to_the_ev():
    out = apply_camera_model(GREY, K, cam(exposure_ev=1.0), 0, 0)
    assert np.all(out == np.rint((2 * (128 / 255) ** 2.2) ** (1 / 2.2) * 255))
    dark = apply_camera_model(GREY, K, cam(exposure_ev=-2.0), 0, 0)
    assert np.all(dark == np.rint((0.25 * (128 / 255) ** 2.2) ** (1 / 2.2) * 255))
    assert np.all(apply_camera_model(np.full_like(GREY, 250), K, cam(exposure_ev=3.0), 0, 0) == 255)   # clipped


def test_vignetting_is_the_cos4_fall_off_about_the_principal_point():
    white = np.full((60, 80, 3), 255, np.uint8)
    out = linear(apply_camera_model(white, K, cam(vignetting=1.0), 0, 0))[..., 0]
    for (r, c) in ((0, 0), (59, 79), (29, 0), (10, 70)):
        x, y = (c - K[0, 2]) / K[0, 0], (r - K[1, 2]) / K[1, 1]
        cos4 = 1.0 / (1.0 + x * x + y * y) ** 2
        assert out[r, c] == pytest.approx(cos4, abs=0.01)
    half = linear(apply_camera_model(white, K, cam(vignetting=0.5), 0, 0))[..., 0]
    assert half[0, 0] == pytest.approx(1 - 0.5 * (1 - out[0, 0]), abs=0.01)
    # darkest in the corners, symmetric about the principal point (the image centre here)
    assert out[0, 0] < out[0, 40] < 1.0 and np.allclose(out, out[::-1, ::-1], atol=0.005)


def test_noise_has_the_documented_variance_and_is_seeded():
    big = np.full((400, 400, 3), 128, np.uint8)
    K2 = np.array([[300.0, 0, 199.5], [0, 300.0, 199.5], [0, 0, 1]])
    a = apply_camera_model(big, K2, cam(noise=0.03), 7, 2)
    assert np.array_equal(a, apply_camera_model(big, K2, cam(noise=0.03), 7, 2))          # same seed, same image
    assert not np.array_equal(a, apply_camera_model(big, K2, cam(noise=0.03), 7, 3))      # another frame
    assert not np.array_equal(a, apply_camera_model(big, K2, cam(noise=0.03), 8, 2))      # another scene
    other = SimpleNamespace(**{**vars(cam(noise=0.03)), "name": "back"})
    assert not np.array_equal(a, apply_camera_model(big, K2, other, 7, 2))                # another camera
    i = (128 / 255) ** 2.2
    assert linear(a).std() == pytest.approx(0.03 * np.sqrt(i + READ_FLOOR), rel=0.03)
    assert abs(linear(a).mean() - i) < 1e-3


@pytest.mark.parametrize("key,value", [("vignetting", 1.5), ("noise", -0.1), ("exposure_ev", 9.0),
                                       ("noise", float("nan"))])
def test_camera_spec_refuses_out_of_range_values(key, value):
    with pytest.raises(ValueError, match=key):
        CameraSpec("front", **{key: value})


def test_scene_files_keep_the_model_and_leave_it_out_at_its_defaults():
    from asdflow_gt.render.town import town_scene
    scene = town_scene(2, n_frames=2, width=64, height=40)
    d = scene_to_dict(scene)
    assert not any(k in c for c in d["rig"]["cameras"] for k in ("exposure_ev", "vignetting", "noise"))
    model = scene.with_overrides(camera_model={"noise": 0.02, "vignetting": 0.4})
    back = scene_from_dict(json.loads(json.dumps(scene_to_dict(model))))
    assert back == model and scene_hash(back) != scene_hash(scene)
    assert all(c.noise == 0.02 and c.vignetting == 0.4 and c.exposure_ev == 0 for c in back.rig.cameras)
    with pytest.raises(ValueError, match="unknown keys"):
        scene.with_overrides(camera_model={"gain": 2})


def test_the_model_changes_rgb_only_and_the_photometric_check_warps_the_rendered_frames():
    from asdflow_gt.pipeline import compute_samples, sample_pairs
    from asdflow_gt.render.gl.capture import render_capture
    from asdflow_gt.render.consistency import sequence_consistency
    from asdflow_gt.render.town import town_scene
    plain = town_scene(7, n_frames=2, width=120, height=72).with_overrides(cameras=["front"])
    model = plain.with_overrides(camera_model={"exposure_ev": 0.5, "vignetting": 0.6, "noise": 0.04})
    a, b = render_capture(plain), render_capture(model)
    assert a.scene_rgb == {} and sorted(b.scene_rgb) == [("000000", "front"), ("000001", "front")]
    for frame in ("000000", "000001"):
        fa, fb = a.capture.camera_frame(frame, "front"), b.capture.camera_frame(frame, "front")
        for name in ("depth", "instance", "semantic", "background"):
            assert np.array_equal(getattr(fa, name), getattr(fb, name)), name
        assert np.array_equal(b.scene_rgb[(frame, "front")], fa.rgb)
        assert np.array_equal(fb.rgb, apply_camera_model(fa.rgb, fa.intrinsics.K, model.rig.camera("front"),
                                                         model.seed, int(frame)))
        assert not np.array_equal(fb.rgb, fa.rgb)
    assert np.array_equal(render_capture(model).capture.camera_frame("000001", "front").rgb,
                          b.capture.camera_frame("000001", "front").rgb)              # deterministic
    samples = list(compute_samples(b.capture, sample_pairs(b.capture, ["front"], None, "forward")))
    checked = sequence_consistency(b, samples)["sequence"]
    assert checked == sequence_consistency(a, samples)["sequence"]
    assert checked["photometric_ok"]
    # warping the noisy frames themselves would measure the noise: it belongs to no surface
    b.scene_rgb.clear()
    noisy = sequence_consistency(b, samples)["sequence"]["photometric"]
    assert noisy["warped_mae"] > 1.5 * checked["photometric"]["warped_mae"]


def test_render_sequence_options_set_every_camera(tmp_path):
    from asdflow_gt.cli import main
    out = tmp_path / "out"
    assert main(["render-sequence", "--seed", "7", "--frames", "2", "--resolution", "96x54", "--noise", "0.02",
                 "--vignetting", "0.3", "--no-pictures", "--out", str(out), "--save-scene", str(tmp_path / "s.json")]) == 0
    report = json.loads((out / "town_0007" / "report.json").read_text())
    assert sorted(report["camera_model"]) == ["back", "front", "left", "right"]
    assert report["camera_model"]["left"] == {"exposure_ev": 0.0, "vignetting": 0.3, "noise": 0.02}
    assert report["consistency"]["sequence"]["photometric_ok"]
    saved = json.loads((tmp_path / "s.json").read_text())
    assert all(c["noise"] == 0.02 for c in saved["rig"]["cameras"])
    assert main(["render-sequence", "--seed", "7", "--vignetting", "2", "--out", str(tmp_path / "x")]) == 2
    saved["rig"]["cameras"][1]["noise"] = 0.9
    (tmp_path / "bad.json").write_text(json.dumps(saved))
    assert main(["render-sequence", "--scene", str(tmp_path / "bad.json"), "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_a_split_file_sets_the_camera_model_of_its_town(tmp_path):
    """``scene: {camera_model: ...}`` of a split file reaches every camera: the samples' RGB
    changes, their flow does not; the config hash says which."""
    import yaml
    from asdflow_gt.dataset import iter_samples
    from asdflow_gt.splits import build_split, load_split
    from asdflow_gt.splits.config import config_digest

    def split(name, scene):
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump({"format": "asdflow-split/1", "name": name, "seed": 3, "sequences": 1,
                                        "frames": 2, "cameras": ["front"], "resolution": "64x40", "source": "town",
                                        "scene": scene}))
        cfg = load_split(path)
        build_split(cfg, tmp_path / name)
        return cfg, {s.key: s for s in iter_samples(tmp_path / name)}
    cfg_a, a = split("plain", {"density": 0.3})
    cfg_b, b = split("noisy", {"density": 0.3, "camera_model": {"noise": 0.05, "vignetting": 0.5}})
    assert config_digest(cfg_a) != config_digest(cfg_b) and len(a) == len(b) == 1
    (sa,), (sb,) = a.values(), b.values()
    assert sa.rgb is not None and sa.rgb.shape == sb.rgb.shape and not np.array_equal(sa.rgb, sb.rgb)
    for k in sa.channels:
        assert np.array_equal(sa.channels[k], sb.channels[k]), k
