"""The realism report's measuring tools without rendering: the sensor-matched lidar mask (analytic
geometry), --seeds, and the image statistics on synthetic images."""
import numpy as np
import pytest

from asdflow_gt.errors import InputError
from asdflow_gt.stats import images as ims
from asdflow_gt.stats.realism import (LIDAR_ELEVATION_DEG, LIDAR_RANGE_M, lidar_mask, lidar_position, lidar_sees,
                                      parse_seeds)


def camera_pose(position, yaw_deg=0.0, pitch_deg=0.0) -> np.ndarray:
    """world_from_camera (OpenCV axes: x right, y down, z ahead) of a camera at ``position`` (world z up)
    looking at yaw ``yaw_deg`` (0: +x, 90: +y), pitched up by ``pitch_deg``."""
    y, p = np.radians(yaw_deg), np.radians(pitch_deg)
    ahead = np.array([np.cos(p) * np.cos(y), np.cos(p) * np.sin(y), np.sin(p)])
    right = np.cross(ahead, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(ahead, right)
    wc = np.eye(4)
    wc[:3, :3] = np.column_stack([right, down, ahead])
    wc[:3, 3] = position
    return wc


def test_lidar_sits_above_and_behind_the_camera_whatever_its_pitch():
    assert lidar_position(camera_pose((5.0, 2.0, 1.65))) == pytest.approx([4.73, 2.0, 1.73])
    assert lidar_position(camera_pose((5.0, 2.0, 1.65), pitch_deg=10.0)) == pytest.approx([4.73, 2.0, 1.73])
    assert lidar_position(camera_pose((0.0, 0.0, 1.0), yaw_deg=90.0)) == pytest.approx([0.0, -0.27, 1.08])
    assert lidar_position(camera_pose((1.0, 1.0, 0.0), yaw_deg=225.0)) == pytest.approx(
        [1.0 + 0.27 / np.sqrt(2), 1.0 + 0.27 / np.sqrt(2), 0.08])


def test_lidar_sees_its_elevation_band_out_to_120_m():
    lidar = np.array([3.0, -1.0, 1.73])
    up = lambda deg, dist=10.0: lidar + [dist, 0.0, dist * np.tan(np.radians(deg))]
    lo, hi = LIDAR_ELEVATION_DEG
    pts = np.array([up(lo + 0.1), up(lo - 0.1), up(hi - 0.1), up(hi + 0.1), up(0.0),
                    lidar + [0.0, LIDAR_RANGE_M - 0.1, 0.0], lidar + [0.0, LIDAR_RANGE_M + 0.1, 0.0],
                    # the range is the 3D distance: 10 degrees down, 118 m ahead is 119.8 m away, 119.9 m ahead 121.7 m
                    up(-10.0, 118.0), up(-10.0, 119.9)])
    assert lidar_sees(pts, lidar).tolist() == [True, False, True, False, True, True, False, True, False]


def test_lidar_mask_keeps_the_depth_points_the_lidar_sees():
    h, w = 24, 32
    K = np.array([[14.0, 0.0, 15.5], [0.0, 14.0, 11.5], [0.0, 0.0, 1.0]])
    wc = camera_pose((0.0, 0.0, 1.65))
    depth = np.full((h, w), 10.0, np.float32)
    depth[5, 7] = 0.0                             # no surface
    depth[12, :4] = 130.0                         # beyond 120 m
    mask = lidar_mask(depth, K, wc)
    # independently: the ray of row v rises (cy - v) / fy per metre ahead; the lidar is 0.08 m up, 0.27 m back
    v = np.arange(h)[:, None].repeat(w, 1).astype(float)
    rise = depth * (K[1, 2] - v) / K[1, 1] - 0.08
    ahead = depth + 0.27
    side = depth * (np.arange(w)[None, :] - K[0, 2]) / K[0, 0]
    elev = np.degrees(np.arctan2(rise, np.hypot(ahead, side)))
    dist = np.sqrt(rise ** 2 + ahead ** 2 + side ** 2)
    want = (elev >= -24.9) & (elev <= 2.0) & (dist <= 120.0) & (depth > 0)
    assert np.array_equal(mask, want)
    assert 0 < mask.mean() < 1 and not mask[0].any() and not mask[5, 7] and not mask[12, :4].any()


@pytest.mark.parametrize("text, seeds", [("0:20", range(0, 20)), ("20:40", range(20, 40)), ("7:8", range(7, 8))])
def test_seeds_are_a_half_open_range(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["5:5", "9:3", "a:b", "12", "-1:4", "1:2:3", ""])
def test_bad_seeds_are_refused(text):
    with pytest.raises(InputError, match="--seeds"):
        parse_seeds(text)


def test_realism_report_refuses_seeds_that_are_not_a_range(tmp_path):
    from asdflow_gt.stats.realism import realism_report
    for seeds in ([1, 2], range(3, 3), range(0, 6, 2)):
        with pytest.raises(InputError, match="seeds"):
            realism_report(tmp_path / "r", external=tmp_path, seeds=seeds)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("args", [["--seeds", "9:3"], ["--seeds", "0:2", "--sequences", "3"]])
def test_realism_refuses_bad_seeds_in_one_line(tmp_path, capsys, args):
    from asdflow_gt.cli import main
    assert main(["realism", "--external", str(tmp_path), "--out", str(tmp_path / "r"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--seeds" in err[0]
    assert not (tmp_path / "r").exists()


def power_law_noise(shape, a, seed):
    """A grey image whose power spectrum falls as f^-a (white noise shaped in the Fourier domain)."""
    h, w = shape
    f = np.hypot(np.fft.fftfreq(h)[:, None], np.fft.fftfreq(w)[None, :])
    f[0, 0] = 1.0
    noise = np.random.default_rng(seed).standard_normal(shape)
    return np.real(np.fft.ifft2(np.fft.fft2(noise) * f ** (-a / 2)))


@pytest.mark.parametrize("a", [1.0, 2.0, 3.0])
def test_spectrum_slope_recovers_the_power_law(a):
    slopes = [ims.spectrum_slope(power_law_noise((128, 192), a, s)) for s in range(2)]
    assert np.mean(slopes) == pytest.approx(-a, abs=0.15)
    with pytest.raises(ValueError, match="constant"):
        ims.spectrum_slope(np.ones((32, 32)))


def test_image_histograms_on_hand_built_images():
    ramp = np.repeat(np.repeat((np.arange(40) * 3).astype(np.uint8)[None, :, None], 30, 0), 3, 2)   # 3 grey/px
    g = ims.gradient_histogram(ramp)
    assert g.sum() == 28 * 38 and g[1] == g.sum()               # gradient 3 lies in [2, 4)
    red = np.zeros((4, 5, 3), np.uint8)
    red[..., 0] = 255
    red[0] = 102                                                 # one grey row: saturation 0, grey 102
    s, b = ims.saturation_histogram(red), ims.brightness_histogram(red)
    assert s[0] == 5 and s[-1] == 15 and s.sum() == 20
    assert b[25] == 5 and b[int(0.299 * 255 // 4)] == 15        # red's luma 76.2 -> bin 19
    with pytest.raises(ValueError, match="uint8"):
        ims.gradient_histogram(ramp.astype(np.float32))


def test_image_distances_are_zero_for_the_same_images_and_merge_exactly():
    rng = np.random.default_rng(1)
    pictures = [(np.clip(power_law_noise((48, 64), 2.0, k) * 20 + 120, 0, 255)[..., None] * [1.0, 0.9, 0.7])
                .astype(np.uint8) for k in range(3)]
    a = ims.ImageStats()
    for p in pictures:
        a.add(p)
    same = ims.ImageStats().add(pictures[0]).merge(ims.ImageStats().add(pictures[1]).add(pictures[2]))
    assert all(np.array_equal(a.counts[h], same.counts[h]) for h in ims.IMAGE_HISTOGRAMS) and a.slopes == same.slopes
    d = ims.image_distances(a, same)
    assert list(d) == list(ims.IMAGE_STATISTICS) and all(v == pytest.approx(0.0, abs=1e-12) for v in d.values())
    flat = ims.ImageStats().add(rng.integers(0, 256, (48, 64, 3)).astype(np.uint8))
    far = ims.image_distances(flat, a)
    assert all(far[h] > 0.01 for h in ims.IMAGE_HISTOGRAMS) and far["spectrum_slope"] > 1.0   # white noise: slope ~ 0
    with pytest.raises(ValueError, match="both"):
        ims.image_distances(ims.ImageStats(), a)
