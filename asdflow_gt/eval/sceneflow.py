"""Scene-flow scores as KITTI 2015's devkit computes them (``evaluate_scene_flow.cpp``), and the same
per amodal level on the hidden parts.

GT is a ``kitti-sceneflow`` export (:mod:`asdflow_gt.dataset.kitti_sceneflow`); PRED holds
``disp_0/``, ``disp_1/`` and ``flow/`` (``{n:06d}_10.png`` in KITTI's encodings, as KITTI takes
submissions) and, for the amodal figures, ``disp_0_M{k}/``, ``disp_1_M{k}/``, ``flow_M{k}/``.

As the devkit does:

- a prediction's invalid pixels (0) are filled by :func:`interpolate_background` (each gap in a
  row takes the smaller of its two neighbours, a component at a time for flow; the row's ends and
  then the columns' ends are extended from the nearest valid value);
- a disparity is an outlier when ``|d - d_gt| > 3 px`` and ``|d - d_gt| / d_gt > 5 %`` (D1 at t, D2
  at t+1); a flow when its end-point error is above 3 px and above 5 % of ``|flow_gt|`` (Fl); a
  pixel is a scene-flow outlier (SF) when it is any of the three, counted where all three ground
  truths are valid;
- errors and pixels are summed over all pairs, then divided (not a mean of per-pair rates);
  ``bg`` / ``fg`` split by ``obj_map`` (0 = background), ``all`` is both; ``occ`` is every ground
  truth pixel (``disp_occ_*``, ``flow_occ``), ``noc`` the pixels seen in both views and frames.

The amodal figures use the levels' ground truth (``disp_occ_0_M{k}``, ``disp_occ_1_M{k}``,
``flow_occ_M{k}``) on the level's hidden pixels: where its surface at t is behind the visible one
(its disparity at t below the full disparity's, in KITTI's 1/256 px steps).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..dataset.kitti import read_kitti_flow, write_kitti_flow
from ..dataset.kitti_sceneflow import (ABS_THRESH, LEVELS, REL_THRESH, read_calib, read_disparity, read_ego_motion,
                                       write_disparity)
from ..errors import InputError, require_dir
from ..io import read_png
from ..io.jsonio import read_json

#: the figures, as KITTI names them
FIGURES = ("D1", "D2", "Fl", "SF")
REGIONS = ("bg", "fg", "all")


def interpolate_background(values: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The devkit's ``interpolateBackground`` of (H, W) or (H, W, C) ``values`` with ``valid``:
    returns filled values and the new validity (every pixel, unless nothing was valid)."""
    vals = np.array(values, np.float32, copy=True)
    ok = np.array(valid, bool, copy=True)
    H, W = ok.shape
    for v in range(H):
        row, good = vals[v], ok[v]
        idx = np.flatnonzero(good)
        if idx.size == 0:
            continue
        # gaps between two valid pixels, neither at the row's ends: the smaller neighbour
        # (the devkit's condition, first gap pixel > 0 and last < W - 1, always holds between two)
        for g in np.flatnonzero(np.diff(idx) > 1):
            a, b = idx[g], idx[g + 1]                 # valid at a and b, invalid a+1 .. b-1
            row[a + 1:b] = np.minimum(row[a], row[b])
            good[a + 1:b] = True
        first, last = idx[0], idx[-1]
        row[:first] = row[first]
        good[:first] = True
        row[last + 1:] = row[last]
        good[last + 1:] = True
    for u in range(W):
        idx = np.flatnonzero(ok[:, u])
        if idx.size == 0:
            continue
        first, last = idx[0], idx[-1]
        vals[:first, u] = vals[first, u]
        ok[:first, u] = True
        vals[last + 1:, u] = vals[last, u]
        ok[last + 1:, u] = True
    return vals, ok


def disparity_outliers(gt: np.ndarray, est: np.ndarray) -> np.ndarray:
    d = np.abs(gt.astype(np.float32) - est.astype(np.float32))
    with np.errstate(divide="ignore", invalid="ignore"):
        return (d > ABS_THRESH) & (d / np.abs(gt.astype(np.float32)) > REL_THRESH)


def flow_outliers(gt: np.ndarray, est: np.ndarray) -> np.ndarray:
    d = np.sqrt(((gt.astype(np.float32) - est.astype(np.float32)) ** 2).sum(axis=-1))
    mag = np.sqrt((gt.astype(np.float32) ** 2).sum(axis=-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        return (d > ABS_THRESH) & (d / mag > REL_THRESH)


class _Sums:
    """Errors and pixels per figure and region, with the prediction's own (not interpolated) pixels."""

    def __init__(self):
        self.s = {f: {r: [0, 0, 0, 0] for r in REGIONS} for f in FIGURES}

    def add(self, figure: str, err: np.ndarray, where: np.ndarray, orig: np.ndarray, fg: np.ndarray) -> None:
        for region, m in (("bg", where & ~fg), ("fg", where & fg), ("all", where)):
            e = self.s[figure][region]
            e[0] += int((err & m).sum())
            e[1] += int(m.sum())
            e[2] += int((err & m & orig).sum())
            e[3] += int((m & orig).sum())

    def figures(self) -> dict:
        out = {}
        for f, regions in self.s.items():
            out[f] = {r: (e[0] / e[1] if e[1] else None) for r, e in regions.items()}
            out[f]["pixels"] = regions["all"][1]
            out[f]["density"] = regions["all"][3] / regions["all"][1] if regions["all"][1] else None
        return out


def _pred_disp(path: Path, shape):
    raw, valid = read_disparity(path, shape)
    filled, _ = interpolate_background(np.where(valid, raw, -1.0), valid)
    return filled, valid


def _pred_flow(path: Path, shape):
    flow, valid = read_kitti_flow(path, shape)           # the ground truth's size, from the header
    filled, _ = interpolate_background(flow, valid)
    return filled, valid


def _need(path: Path) -> Path:
    if not path.is_file():
        raise InputError("prediction file is missing (KITTI needs one for every pair)", path)
    return path


def evaluate_sceneflow(gt, pred) -> dict:
    """The report of PRED against the kitti-sceneflow export GT (see the module doc): ``occ`` and
    ``noc`` figures (D1, D2, Fl, SF, each bg / fg / all), ``levels`` (per amodal level, on its
    hidden pixels, where PRED has that level's folders), ``pairs``."""
    gt, pred = Path(gt), Path(pred)
    require_dir(gt, "ground truth (a kitti-sceneflow export)")
    require_dir(pred, "prediction")
    train = gt / "training"
    index = read_json(gt / "index.json")
    if not isinstance(index, dict) or not index:
        raise InputError("expected a non-empty mapping of pair names to sample keys", gt / "index.json")
    names = sorted(index)
    for sub in ("disp_0", "disp_1", "flow"):
        require_dir(pred / sub, f"prediction folder {sub}/")
    levels = [k for k in range(LEVELS) if all((pred / f"{f}_M{k}").is_dir() for f in ("disp_0", "disp_1", "flow"))]
    sums = {"occ": _Sums(), "noc": _Sums()}
    level_sums = {k: _Sums() for k in levels}
    for name in names:
        f = f"{name}_10.png"
        d0_gt = {m: read_disparity(train / f"disp_{m}_0" / f) for m in ("occ", "noc")}
        shape = d0_gt["occ"][0].shape
        d1_gt = {m: read_disparity(train / f"disp_{m}_1" / f, shape) for m in ("occ", "noc")}
        fl_gt = {m: read_kitti_flow(train / f"flow_{m}" / f) for m in ("occ", "noc")}
        fg = read_png(train / "obj_map" / f, flags="unchanged", shape=shape) > 0
        d0, o0 = _pred_disp(_need(pred / "disp_0" / f), shape)
        d1, o1 = _pred_disp(_need(pred / "disp_1" / f), shape)
        fl, of = _pred_flow(_need(pred / "flow" / f), shape)
        for m, s in sums.items():
            e0 = disparity_outliers(d0_gt[m][0], d0) & d0_gt[m][1]
            e1 = disparity_outliers(d1_gt[m][0], d1) & d1_gt[m][1]
            ef = flow_outliers(fl_gt[m][0], fl) & fl_gt[m][1]
            s.add("D1", e0, d0_gt[m][1], o0, fg)
            s.add("D2", e1, d1_gt[m][1], o1, fg)
            s.add("Fl", ef, fl_gt[m][1], of, fg)
            s.add("SF", e0 | e1 | ef, d0_gt[m][1] & d1_gt[m][1] & fl_gt[m][1], o0, fg)
        full_raw = (d0_gt["occ"][0] * 256).round()
        for k in levels:
            g0 = read_disparity(train / f"disp_occ_0_M{k}" / f, shape)
            g1 = read_disparity(train / f"disp_occ_1_M{k}" / f, shape)
            gf = read_kitti_flow(train / f"flow_occ_M{k}" / f)
            hidden = g0[1] & ((g0[0] * 256).round() < full_raw)
            p0, q0 = _pred_disp(_need(pred / f"disp_0_M{k}" / f), shape)
            p1, _ = _pred_disp(_need(pred / f"disp_1_M{k}" / f), shape)
            pf, _ = _pred_flow(_need(pred / f"flow_M{k}" / f), shape)
            e0 = disparity_outliers(g0[0], p0)
            e1 = disparity_outliers(g1[0], p1)
            ef = flow_outliers(gf[0], pf)
            none = np.zeros(shape, bool)
            level_sums[k].add("D1", e0 & hidden, hidden, q0, none)
            level_sums[k].add("D2", e1 & hidden & g1[1], hidden & g1[1], q0, none)
            level_sums[k].add("Fl", ef & hidden & gf[1], hidden & gf[1], q0, none)
            both = hidden & g1[1] & gf[1]
            level_sums[k].add("SF", (e0 | e1 | ef) & both, both, q0, none)
    return {"pairs": len(names), "occ": sums["occ"].figures(), "noc": sums["noc"].figures(),
            "levels": {f"M{k}": {f: v["all"] for f, v in level_sums[k].figures().items()} |
                       {"hidden_pixels": level_sums[k].figures()["D1"]["pixels"]} for k in levels}}


def sceneflow_table(report: dict) -> str:
    """The report as a table: percent outliers, bg / fg / all, occ and noc, then the levels."""
    def pct(x):
        return "-" if x is None else f"{100 * x:.2f}"
    lines = [f"scene flow, {report['pairs']} pairs (KITTI 2015 outliers: > 3 px and > 5 %)",
             "        " + "  ".join(f"{f + '-' + r:>9}" for f in FIGURES for r in REGIONS)]
    for m in ("occ", "noc"):
        lines.append(f"{m:<8}" + "  ".join(f"{pct(report[m][f][r]):>9}" for f in FIGURES for r in REGIONS))
    if report["levels"]:
        lines.append("amodal, on each level's hidden pixels:   " + "  ".join(f"{f:>6}" for f in FIGURES) + "   pixels")
        for k, row in report["levels"].items():
            lines.append(f"  {k:<39}" + "  ".join(f"{pct(row[f]):>6}" for f in FIGURES) + f"   {row['hidden_pixels']}")
    return "\n".join(lines)


def static_world(disp: np.ndarray, valid: np.ndarray, K: np.ndarray, B: float, ego: np.ndarray):
    """The static world's scene flow of disparity ``disp`` at t: every point moved by the camera
    alone (``ego``: camera t+1 from camera t). Returns (disparity at t+1, flow (H, W, 2), valid)."""
    H, W = disp.shape
    f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
    vs, us = np.mgrid[0:H, 0:W].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(valid, f * B / np.where(valid, disp, 1.0), 0.0)
    X = np.stack([(us - cx) * z / f, (vs - cy) * z / K[1, 1], z], axis=-1)
    X1 = X @ ego[:3, :3].T + ego[:3, 3]
    z1 = X1[..., 2]
    ok = valid & (z1 > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        u1 = np.where(ok, f * X1[..., 0] / z1 + cx, 0)
        v1 = np.where(ok, K[1, 1] * X1[..., 1] / z1 + cy, 0)
        d1 = np.where(ok, f * B / np.where(ok, z1, 1.0), 0)
    return d1, np.stack([u1 - us, v1 - vs], axis=-1).astype(np.float32) * ok[..., None], ok


def static_world_baseline(gt, out) -> dict:
    """Write the static-world baseline of the kitti-sceneflow export ``gt`` to ``out`` in the
    prediction layout (``disp_0``, ``disp_1``, ``flow`` and per level ``_M{k}``): disparity at t is
    the ground truth's (``disp_dense`` for the visible surface, ``disp_occ_0_M{k}`` for a level),
    disparity at t+1 and flow are those of that depth moved by the ego-motion alone. What it scores
    is what the participants' own motion adds. Returns counts."""
    from ..io import staged_replacement
    gt = Path(gt)
    require_dir(gt, "ground truth (a kitti-sceneflow export)")
    train = gt / "training"
    names = sorted(read_json(gt / "index.json"))
    with staged_replacement(out, "prediction directory", kind="sceneflow baseline") as tmp:
        for k in ["", *(f"_M{n}" for n in range(LEVELS))]:
            for sub in ("disp_0", "disp_1", "flow"):
                (tmp / f"{sub}{k}").mkdir(parents=True)
        for name in names:
            f = f"{name}_10.png"
            K, B = read_calib(train / "calib_cam_to_cam" / f"{name}.txt")
            ego = read_ego_motion(train / "ego_motion" / f"{name}.txt")
            for k, src in [("", train / "disp_dense" / f)] + [(f"_M{n}", train / f"disp_occ_0_M{n}" / f)
                                                            for n in range(LEVELS)]:
                d0, v0 = read_disparity(src)
                d1, flow, ok = static_world(d0, v0, K, B, ego)
                write_disparity(tmp / f"disp_0{k}" / f, d0, v0)
                write_disparity(tmp / f"disp_1{k}" / f, d1, ok)
                write_kitti_flow(tmp / f"flow{k}" / f, flow, ok)
    return {"pairs": len(names), "levels": LEVELS}


__all__ = ["FIGURES", "static_world", "static_world_baseline", "REGIONS", "disparity_outliers", "evaluate_sceneflow", "flow_outliers", "interpolate_background",
           "sceneflow_table"]
