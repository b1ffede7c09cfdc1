"""``export --format kitti-sceneflow``: KITTI 2015's scene-flow training layout from a data set
with a stereo pair (a camera ``{c}`` and its ``{c}_right``, rectified: same K and rotation, the
right one ``B`` metres along the left one's +x axis), one numbered pair per forward sample of
each left camera (n from 0, in key order)::

    training/image_2/{n:06d}_10.png, _11.png    left frames t and t+1 (8-bit RGB)
    training/image_3/{n:06d}_10.png, _11.png    right frames t and t+1
    training/disp_occ_0/{n:06d}_10.png          disparity at t: f B / full.depth (16-bit, d * 256, 0 = none)
    training/disp_noc_0/{n:06d}_10.png          the same without the pixels hidden in the right image or
                                                whose match falls outside it
    training/disp_occ_1/{n:06d}_10.png          disparity at t+1 of the point seen at the pixel at t:
                                                f B / full.depth1, where full.valid
    training/disp_noc_1/{n:06d}_10.png          the same where full.noc and the match at t+1 in the right
                                                image is seen and inside it
    training/flow_occ/{n:06d}_10.png            full flow where full.valid (KITTI flow PNG, :mod:`.kitti`)
    training/flow_noc/{n:06d}_10.png            full flow where full.noc
    training/obj_map/{n:06d}_10.png             8-bit: 0 background, k > 0 the k-th visible participant
    training/disp_dense/{n:06d}_10.png, _11.png dense disparity of frames t and t+1 (left camera's depth)
    training/calib_cam_to_cam/{n:06d}.txt       K_02, P_rect_02, P_rect_03 (and S/R/T of both cameras)
    training/ego_motion/{n:06d}.txt             ``T_11_10:`` the left camera at t+1 from it at t (3 x 4, row-major;
                                                not KITTI's: for the static-world baseline)
    training/disp_occ_0_M{k}/, disp_occ_1_M{k}/, flow_occ_M{k}/   the same for level M{k} (k = 0..7)
    index.json                                  {"{n:06d}": "{sequence}/{camera}/{frame}"}

The pixel convention is ours (the centre of the top-left pixel at (0, 0)), which is KITTI's: the
calibration's principal point is ours. A point hidden in the right image is one whose depth is
beyond the right camera's full-scene depth at its match by the flow's occlusion tolerance
(the largest of the four depths around the match, as ``full.noc``). Frames t+1 of both cameras
(their depth and RGB) come from the samples keyed at t+1 (forward, else backward) or, for RGB, the
sample's own ``rgb1``: a pair without a right sample at t, or without the depth of both cameras at
t+1, is left out and counted (build with ``--direction both`` to keep a sequence's last pair).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..flow.kernels import max_depth_2x2
from ..geometry import invert_pose
from ..io import read_png, write_png
from ..io.files import write_file
from ..io.jsonio import read_text
from .kitti import write_kitti_flow

#: KITTI's disparity PNG: uint16 ``round(d * 256)``, 0 = invalid
DISP_SCALE = 256.0
MAX_DISP = 65535 / DISP_SCALE
#: the key of ``ego_motion/{n:06d}.txt``: camera t+1 from camera t
EGO_KEY = "T_11_10:"
#: the amodal levels written (M0 .. M7)
LEVELS = 8
#: the right camera of camera ``c``
RIGHT_SUFFIX = "_right"
#: KITTI's outlier rule: wrong by more than 3 px and by more than 5 %
ABS_THRESH, REL_THRESH = 3.0, 0.05
KITTI_MAX_PAIRS = 1_000_000


def encode_disparity(disp: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, int]:
    """(H, W) uint16 KITTI disparity of ``disp`` where ``valid`` (at least 1, at most 65535), 0
    elsewhere; also the number of valid pixels clamped (beyond 255.996 px)."""
    valid = np.asarray(valid, bool) & np.isfinite(disp)
    d = np.where(valid, disp, 0).astype(np.float64)
    clamped = int(np.count_nonzero(valid & (d * DISP_SCALE > 65535.5)))
    raw = np.clip(np.rint(d * DISP_SCALE), 1, 65535).astype(np.uint16)
    return np.where(valid, raw, 0).astype(np.uint16), clamped


def decode_disparity(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(disparity float32 px, valid bool) of a KITTI disparity image."""
    valid = raw > 0
    return np.where(valid, raw.astype(np.float32) / np.float32(DISP_SCALE), np.float32(0)), valid


def read_disparity(path, shape=None) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI disparity PNG (16-bit, one channel); :class:`InputError` naming the file when it
    is anything else, or not of ``shape`` (height, width)."""
    path = Path(path)
    img = read_png(path, flags="unchanged", shape=shape)
    if img.dtype != np.uint16 or img.ndim != 2:
        raise InputError(f"expected a 16-bit one-channel KITTI disparity PNG, got {img.shape} {img.dtype}", path)
    return decode_disparity(img)


def write_disparity(path, disp: np.ndarray, valid: np.ndarray) -> int:
    raw, clamped = encode_disparity(disp, valid)
    write_png(path, raw)
    return clamped


def stereo_pair(left_meta: dict, right_meta: dict, where: str) -> tuple[np.ndarray, float]:
    """``(K, B)`` of a rectified pair from the two samples' meta.json: the same K, the same rotation,
    the right camera ``B > 0`` metres along the left one's +x axis (1e-6 relative); otherwise an
    :class:`InputError` naming ``where``."""
    K = np.asarray(left_meta["intrinsics"]["K"], np.float64)
    K_r = np.asarray(right_meta["intrinsics"]["K"], np.float64)
    if not np.allclose(K, K_r, rtol=1e-9, atol=1e-9) or abs(K[0, 1]) > 1e-12:
        raise InputError("the stereo pair's cameras have different K (or a skew): not a rectified pair", where)
    left = np.asarray(left_meta["world_from_camera"]["t"], np.float64)
    right = np.asarray(right_meta["world_from_camera"]["t"], np.float64)
    left_from_right = invert_pose(left) @ right
    B = float(left_from_right[0, 3])
    off = max(float(np.abs(left_from_right[:3, :3] - np.eye(3)).max()), float(np.abs(left_from_right[1:3, 3]).max()))
    if B <= 0 or off > 1e-6 * max(B, 1.0):
        raise InputError(f"camera {right_meta['camera']!r} is not {left_meta['camera']!r} moved along its +x axis "
                         f"(rotation or y/z offset {off:.3g}, x {B:.3g} m): not a rectified pair", where)
    return K, B


def hidden_in(depth_point: np.ndarray, u: np.ndarray, v: np.ndarray, scene_depth: np.ndarray, rel: float,
              abs_tol: float) -> tuple[np.ndarray, np.ndarray]:
    """``(inside, hidden)`` of points at pixel positions (u, v) with depth ``depth_point`` in a view
    whose full-scene depth is ``scene_depth``: inside the image (-0.5 .. W - 0.5), and hidden behind
    its surface (the flow's occlusion rule, :func:`~asdflow_gt.flow.kernels.max_depth_2x2`)."""
    h, w = scene_depth.shape
    inside = np.isfinite(u) & np.isfinite(v) & (u >= -0.5) & (u < w - 0.5) & (v >= -0.5) & (v < h - 0.5)
    dmax = max_depth_2x2(scene_depth)
    xi = np.clip(np.floor(np.where(inside, u, 0)).astype(np.int64), 0, w - 1)
    yi = np.clip(np.floor(np.where(inside, v, 0)).astype(np.int64), 0, h - 1)
    hidden = inside & (depth_point > dmax[yi, xi].astype(np.float64) * (1.0 + rel) + abs_tol)
    return inside, hidden


def obj_map(instance: np.ndarray) -> np.ndarray:
    """KITTI's object map: 0 background, the k-th visible participant (ascending id) k (255 at most)."""
    ids = np.unique(instance[instance > 0])
    out = np.zeros(instance.shape, np.uint8)
    if ids.size:
        out[instance > 0] = np.minimum(np.searchsorted(ids, instance[instance > 0]) + 1, 255).astype(np.uint8)
    return out


def calib_text(K: np.ndarray, B: float, size: tuple[int, int]) -> str:
    """``calib_cam_to_cam`` of the pair, in KITTI's key order and number format: camera 02 the
    left one at the origin, 03 ``B`` metres to its right; ``P_rect_03 = K [I | (-B, 0, 0)]``."""
    w, h = size

    def row(values) -> str:
        return " ".join(f"{float(x):.6e}" for x in np.asarray(values, np.float64).ravel())
    lines = ["calib_time: asdflow-gt", "corner_dist: 0.000000e+00"]
    for cam, tx in (("02", 0.0), ("03", -B)):
        P = np.concatenate([K, K @ np.array([[tx], [0.0], [0.0]])], axis=1)
        lines += [f"S_{cam}: {row([w, h])}", f"K_{cam}: {row(K)}", f"D_{cam}: {row(np.zeros(5))}",
                  f"R_{cam}: {row(np.eye(3))}", f"T_{cam}: {row([-tx, 0.0, 0.0])}",
                  f"S_rect_{cam}: {row([w, h])}", f"R_rect_{cam}: {row(np.eye(3))}", f"P_rect_{cam}: {row(P)}"]
    return "\n".join(lines) + "\n"


class _Samples:
    """The forward (else the backward) sample with depth channels of a key of a data set, the
    last few kept: a pair's frame t+1 is the next pair's frame t, so each is decoded once."""

    def __init__(self, data, keep: int = 4):
        self.data, self.keep, self.held = data, keep, {}

    def get(self, key: str):
        """The key's forward sample with depth channels, else its backward one, else None."""
        if key not in self.held:
            found = None
            for direction in ("forward", "backward"):
                if found is None and key in self.data:
                    found = next((s for s in self.data.get(key, direction) if "full.depth" in s.channels), None)
            if len(self.held) >= self.keep:
                self.held.pop(next(iter(self.held)))
            self.held[key] = found
        return self.held[key]


def _disparity(fB: float, z: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(z > 0, fB / np.where(z > 0, z, 1.0), 0.0)


def export_kitti_sceneflow(data, out: Path, progress, images, counts: dict) -> dict:
    """Write the layout of the module doc from ``data`` (a :class:`~.reader.DataSet`) into ``out``;
    ``images``: the exporter's frame writer (placeholders), which counts into ``counts`` as this
    does. Returns ``counts``."""
    counts.update({"samples": 0, "pairs_left_out": 0, "disp_clamped": 0, "flow_clamped": 0,
                   "disp_occ_0_pixels": 0, "disp_noc_0_pixels": 0, "disp_occ_1_pixels": 0, "disp_noc_1_pixels": 0})
    train = out / "training"
    folders = ["image_2", "image_3", "disp_occ_0", "disp_noc_0", "disp_occ_1", "disp_noc_1", "flow_occ",
               "flow_noc", "obj_map", "disp_dense", "calib_cam_to_cam", "ego_motion"]
    folders += [f"{f}_M{k}" for k in range(LEVELS) for f in ("disp_occ_0", "disp_occ_1", "flow_occ")]
    for d in folders:
        (train / d).mkdir(parents=True)
    index = {}
    samples = _Samples(data)
    if data.keys:
        data.get(data.keys[0])           # a data set that does not read says so before its cameras are looked at
    cams = {k.split("/")[1] for k in data.keys if k.count("/") == 2}
    lefts = sorted(c for c in cams if c + RIGHT_SUFFIX in cams)
    if not lefts:
        raise InputError(f"no stereo pair: the kitti-sceneflow layout needs a camera {{c}} and {{c}}{RIGHT_SUFFIX} "
                         f"(cameras: {', '.join(sorted(cams))}); render with --rig kitti-stereo or a baseline",
                         data.data)
    for key in data.keys:
        seq, cam, frame = key.split("/")
        if cam not in lefts or "meta.json" not in data.extensions(key):
            continue
        s = samples.get(key)
        if s is None or s.direction != "forward":
            raise InputError("the sample has no depth channels (written by an older release): the scene-flow "
                             "layout needs full.depth and full.depth1; rebuild the data set", key)
        t1 = str(s.meta.get("frame_target"))
        right_key, right1_key = f"{seq}/{cam}{RIGHT_SUFFIX}/{frame}", f"{seq}/{cam}{RIGHT_SUFFIX}/{t1}"
        right, left1, right1 = samples.get(right_key), samples.get(f"{seq}/{cam}/{t1}"), samples.get(right1_key)
        if right is None or right.direction != "forward" or left1 is None or right1 is None:
            counts["pairs_left_out"] += 1
            continue
        left_d1, left_rgb1, right_d1, right_rgb1 = (left1.channels["full.depth"], left1.rgb,
                                                    right1.channels["full.depth"], right1.rgb)
        n = counts["samples"]
        if n >= KITTI_MAX_PAIRS:
            raise InputError(f"more than {KITTI_MAX_PAIRS} pairs: KITTI's 6-digit names would not sort in order", key)
        name = f"{n:06d}"
        index[name] = key
        K, B = stereo_pair(s.meta, right.meta, key)
        fB = float(K[0, 0]) * B
        ch = s.channels
        H, W = s.shape
        vs, us = np.mgrid[0:H, 0:W].astype(np.float64)
        rel, abs_tol = s.meta["noc_tolerance"]["relative"], s.meta["noc_tolerance"]["absolute_m"]
        # frames
        images.write(train / "image_2" / f"{name}_10.png", s.rgb, s.shape, key)
        images.write(train / "image_2" / f"{name}_11.png", left_rgb1 if left_rgb1 is not None else s.rgb1, s.shape,
                     f"{key} (frame t+1)")
        images.write(train / "image_3" / f"{name}_10.png", right.rgb, s.shape, right_key)
        images.write(train / "image_3" / f"{name}_11.png", right_rgb1 if right_rgb1 is not None else right.rgb1,
                     s.shape, f"{right_key} (frame t+1)")
        # disparity at t
        z0 = ch["full.depth"].astype(np.float64)
        d0 = _disparity(fB, z0)
        occ0 = z0 > 0
        inside, hidden = hidden_in(z0, us - d0, vs, right.channels["full.depth"], rel, abs_tol)
        noc0 = occ0 & inside & ~hidden
        # disparity at t+1 of the same point
        z1 = ch["full.depth1"].astype(np.float64)
        valid = (ch["full.valid"] > 0) & (z1 > 0)
        d1 = _disparity(fB, z1)
        flow = s.flow("full")
        u1, v1 = us + flow[..., 0], vs + flow[..., 1]
        inside1, hidden1 = hidden_in(z1, u1 - d1, v1, right_d1, rel, abs_tol)
        noc = ch["full.noc"] > 0
        noc1 = valid & noc & inside1 & ~hidden1
        for folder, disp, m in (("disp_occ_0", d0, occ0), ("disp_noc_0", d0, noc0), ("disp_occ_1", d1, valid),
                                ("disp_noc_1", d1, noc1)):
            counts["disp_clamped"] += write_disparity(train / folder / f"{name}_10.png", disp, m)
            counts[f"{folder}_pixels"] += int(m.sum())
        counts["flow_clamped"] += write_kitti_flow(train / "flow_occ" / f"{name}_10.png", flow, ch["full.valid"] > 0)
        counts["flow_clamped"] += write_kitti_flow(train / "flow_noc" / f"{name}_10.png", flow, noc)
        write_png(train / "obj_map" / f"{name}_10.png", obj_map(ch["full.instance"]))
        for t, z in (("10", z0), ("11", left_d1.astype(np.float64))):
            counts["disp_clamped"] += write_disparity(train / "disp_dense" / f"{name}_{t}.png", _disparity(fB, z), z > 0)
        write_file(train / "calib_cam_to_cam" / f"{name}.txt", calib_text(K, B, (W, H)).encode())
        ego = invert_pose(np.asarray(s.meta["world_from_camera"]["t_target"], np.float64)) @ \
            np.asarray(s.meta["world_from_camera"]["t"], np.float64)
        write_file(train / "ego_motion" / f"{name}.txt", (EGO_KEY + " " + " ".join(f"{x:.9e}" for x in ego[:3].ravel())
                                                         + "\n").encode())
        # the levels
        for k in range(LEVELS):
            layer = f"M{k}"
            if f"{layer}.depth" in ch:
                zk, zk1 = ch[f"{layer}.depth"].astype(np.float64), ch[f"{layer}.depth1"].astype(np.float64)
                mk, vk = (ch[f"{layer}.mask"] > 0) & (zk > 0), (ch[f"{layer}.valid"] > 0) & (zk1 > 0)
                fk = s.flow(layer)
            else:
                zk = zk1 = np.zeros((H, W))
                mk = vk = np.zeros((H, W), bool)
                fk = np.zeros((H, W, 2), np.float32)
            counts["disp_clamped"] += write_disparity(train / f"disp_occ_0_{layer}" / f"{name}_10.png",
                                                      _disparity(fB, zk), mk)
            counts["disp_clamped"] += write_disparity(train / f"disp_occ_1_{layer}" / f"{name}_10.png",
                                                      _disparity(fB, zk1), vk)
            counts["flow_clamped"] += write_kitti_flow(train / f"flow_occ_{layer}" / f"{name}_10.png", fk, vk)
        counts["samples"] += 1
        if progress:
            progress(counts["samples"])
    from ..io.jsonio import write_json
    write_json(out / "index.json", index)
    return counts


def read_calib(path) -> tuple[np.ndarray, float]:
    """``(K, B)`` of a ``calib_cam_to_cam`` file: K from ``P_rect_02``, the baseline from
    ``P_rect_02`` and ``P_rect_03`` (as KITTI's tools compute it); :class:`InputError` naming the
    file when a key is missing or not 12 numbers."""
    path = Path(path)
    rows = {}
    for line in read_text(path, "calibration").splitlines():
        key, _, rest = line.partition(":")
        rows[key.strip()] = rest.split()
    try:
        P2, P3 = (np.array(rows[k], np.float64).reshape(3, 4) for k in ("P_rect_02", "P_rect_03"))
    except (KeyError, ValueError):
        raise InputError("expected P_rect_02 and P_rect_03, 12 numbers each", path) from None
    return P2[:, :3], float((P2[0, 3] - P3[0, 3]) / P3[0, 0])


def read_ego_motion(path) -> np.ndarray:
    """(4, 4) camera t+1 from camera t of an ``ego_motion`` file; :class:`InputError` naming it."""
    path = Path(path)
    parts = read_text(path, "ego-motion").split()
    if len(parts) != 13 or parts[0] != EGO_KEY:
        raise InputError(f"expected {EGO_KEY} and 12 numbers", path)
    try:
        m = np.array(parts[1:], np.float64).reshape(3, 4)
    except ValueError:
        raise InputError(f"expected {EGO_KEY} and 12 numbers", path) from None
    return np.vstack([m, [0.0, 0.0, 0.0, 1.0]])


__all__ = ["ABS_THRESH", "DISP_SCALE", "EGO_KEY", "read_calib", "read_ego_motion", "LEVELS", "MAX_DISP", "REL_THRESH", "RIGHT_SUFFIX", "calib_text",
           "decode_disparity", "encode_disparity", "export_kitti_sceneflow", "hidden_in", "obj_map",
           "read_disparity", "stereo_pair", "write_disparity"]
