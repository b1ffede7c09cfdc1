"""Proof that the flow matches the rendered frames, computed for every rendered sequence.

Depth consistency (per forward sample t -> t+1; a backward sample t+1 -> t is checked the same
way): take the pixels p with ``full.noc = 1``, move their 3-D point with its surface's motion into
camera t+1 (predicted depth z1: the rigid motion of its surface, or for a non-rigid object the
pixel's own point from the capture's ``next.*`` / ``prev.*``) and land at q = p + flow. Where the four pixels around q at
t+1 all show the same plane as p (the renderer's plane ids: one planar face group of one object or
background item), the depth rendered at t+1 is interpolated bilinearly in *inverse* depth there
(exact on a plane: 1/z is affine in the pixel coordinates) and compared with z1: relative error
``|z1 - z_interp| / z_interp``. Instance agreement: the instance at t+1 at the pixel nearest to q
equals the instance at p (over all noc pixels landing inside).

Why 1e-3 relative is a defensible bound: the depth buffer's step is ``z^2 / znear * 2^-24``
(relative ``z / znear * 6e-8``, 1.2e-5 at 200 m with znear 1 m), float32 flow adds ~1e-7, and
the compared pixels lie on one plane, so a correct flow stays ~100x below 1e-3; a half-pixel error
moves q by 0.5 px, which on a road seen at 20 m changes depth by several per cent. Tests require
>= 99% of compared pixels within 1e-3 (:data:`DEPTH_REL_TOL`, :data:`MIN_FRACTION_WITHIN`).

Photometric check: frame t+1 warped back to t with the flow (bilinear at q) against frame t, mean
absolute RGB error on noc pixels, versus the unwarped error |I_{t+1}(p) - I_t(p)| on the same
pixels. Shading is nearly Lambertian (view-dependent specular is small) and there are no cast
shadows, so the warped error is limited by texture filtering and edges: it must be well below the
unwarped error (ratio <= :data:`MAX_PHOTOMETRIC_RATIO`).

Stereo check (:func:`stereo_consistency`, for every camera ``{name}_right`` beside a camera
``{name}``, every frame): the pair is rectified (same K, same rotation, the right camera ``B``
metres along the left one's +x axis, checked from the poses), so a left pixel p = (u, v) at depth
z shows the same point as the right pixel (u - d, v), d = fx * B / z, at the same depth z. Compared
are the left pixels inside a planar patch (their 3x3 neighbourhood shows one plane id) whose match
has four right neighbours on that same plane, is inside the image and is not occluded (the flow's
rule: z <= D * (1 + 1e-3) + 1e-3 m, D the largest of the four right depths). Depth: the right depth
interpolated in inverse depth at the match against z, relative error. Photometric: the right RGB
sampled bilinearly at the match against the left RGB, mean absolute error, versus the unwarped
error |I_right(p) - I_left(p)|, ratio <= :data:`MAX_STEREO_PHOTOMETRIC_RATIO`. Both images are
rendered at the same instant, so nothing moves between them and only texture filtering and the
small view-dependent specular remain: towns 0 .. 3 give ratios of 0.03 .. 0.05 (320x97,
``kitti-stereo``, two frames), while a baseline 0.06 m off (0.60 or 0.48 m instead of 0.54 m)
gives 0.19 .. 0.24. The depth check sees a wrong baseline only where depth changes along the row
(a wall seen at an angle, not the level road or a fronto-parallel facade): its fraction within
1e-3 falls to 0.70 .. 0.98 in those towns (0.998 in town 0 at 0.48 m).
"""
from __future__ import annotations

import numpy as np

from ..flow import folded_transform, rigid_flow
from ..geometry import invert_pose, transform_points
from ..sample import Sample
from .scene.rigs import RIGHT_SUFFIX

__all__ = ["DEPTH_REL_TOL", "MAX_PHOTOMETRIC_RATIO", "MAX_STEREO_PHOTOMETRIC_RATIO", "MIN_FRACTION_WITHIN",
           "planar_interior", "sample_consistency", "sequence_consistency", "stereo_baseline", "stereo_consistency",
           "stereo_frame_consistency", "stereo_pairs"]

DEPTH_REL_TOL = 1e-3
MIN_FRACTION_WITHIN = 0.99
MAX_PHOTOMETRIC_RATIO = 0.5
MAX_STEREO_PHOTOMETRIC_RATIO = 0.15
_STEREO_NOC_REL_TOL, _STEREO_NOC_ABS_TOL = 1e-3, 1e-3      # the flow's occlusion tolerances (FlowOptions)


def _predicted(sample: Sample, cf0, cf1, poses0, poses1, rows, cols):
    """Predicted depth z1 (float64) at t+1 of pixels (rows, cols), per surface's folded transform."""
    camera = sample.camera
    wc0, wc1 = poses0.world_from_camera[camera], poses1.world_from_camera[camera]
    inst = cf0.instance[rows, cols]
    z1 = np.full(rows.shape, np.nan)
    which = "next" if int(sample.meta["frame_target"]) > int(sample.meta["frame"]) else "prev"
    for oid in np.unique(inst):
        sel = inst == oid
        od = cf0.objects.get(int(oid))
        points = None if od is None else od.motion(which)
        if points is not None:        # non-rigid: the pixel's own point at t+1 (its flow is invalid off the crop)
            r, c = rows[sel] - od.y0, cols[sel] - od.x0
            inside = (r >= 0) & (c >= 0) & (r < points.shape[0]) & (c < points.shape[1])
            p1 = transform_points(invert_pose(wc1) @ poses1.objects[int(oid)].world_from_object,
                                  points[np.where(inside, r, 0), np.where(inside, c, 0)].astype(np.float64))
            z1[sel] = np.where(inside, p1[:, 2], np.nan)
            continue
        if oid == 0:
            T = folded_transform(wc0, wc1)
        else:
            T = folded_transform(wc0, wc1, poses0.objects[oid].world_from_object,
                                 poses1.objects[oid].world_from_object)
        r, c = rows[sel], cols[sel]
        *_, z = rigid_flow(c.astype(np.float64), r.astype(np.float64), cf0.depth[r, c], cf0.intrinsics.K,
                           cf1.intrinsics.K, T)
        z1[sel] = z
    return z1


def _bilinear_setup(qx, qy, W, H):
    x0, y0 = np.floor(qx).astype(np.int64), np.floor(qy).astype(np.int64)
    inside = (x0 >= 0) & (y0 >= 0) & (x0 + 1 <= W - 1) & (y0 + 1 <= H - 1)
    return x0, y0, qx - x0, qy - y0, inside


def _photometric(rgb0, rgb1, rows, cols, yi, xi, fx, fy, mask):
    """(warped sum, unwarped sum, count) of absolute RGB errors at the pixels ``(rows, cols)[mask]``:
    ``rgb1`` sampled bilinearly at ``(xi + fx, yi + fy)`` (corner ``(yi, xi)`` and its fractions, as
    :func:`_bilinear_setup`) against ``rgb0`` at the pixel, and ``rgb1`` at the pixel itself against
    ``rgb0``; summed in float64 over the three channels. None without either image or pixel."""
    if rgb0 is None or rgb1 is None or not mask.any():
        return None
    img0, img1 = rgb0.astype(np.float64), rgb1.astype(np.float64)
    r, c = rows[mask], cols[mask]
    a, b, wx, wy = yi[mask], xi[mask], fx[mask][:, None], fy[mask][:, None]
    warped = ((1 - wx) * (1 - wy) * img1[a, b] + wx * (1 - wy) * img1[a, b + 1] +
              (1 - wx) * wy * img1[a + 1, b] + wx * wy * img1[a + 1, b + 1])
    return (float(np.abs(warped - img0[r, c]).sum()), float(np.abs(img1[r, c] - img0[r, c]).sum()),
            3 * int(mask.sum()))


def sample_consistency(sample: Sample, cf0, cf1, poses0, poses1, surface0: np.ndarray,
                       surface1: np.ndarray, rgb0: np.ndarray | None = None, rgb1: np.ndarray | None = None) -> dict:
    """Raw figures of one forward sample: relative depth errors (1-D float64) and counts. The
    photometric figures warp ``rgb1`` onto ``rgb0`` (default: the frames' own RGB)."""
    noc = sample.channels["full.noc"] > 0
    rows, cols = np.nonzero(noc)
    u, v = sample.channels["full.u"][rows, cols], sample.channels["full.v"][rows, cols]
    qx, qy = cols + u.astype(np.float64), rows + v.astype(np.float64)
    H, W = noc.shape
    x0, y0, fx, fy, inside = _bilinear_setup(qx, qy, W, H)
    xi, yi = np.where(inside, x0, 0), np.where(inside, y0, 0)
    s0 = surface0[rows, cols]
    corners = [(yi, xi), (yi, xi + 1), (yi + 1, xi), (yi + 1, xi + 1)]
    weights = [(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy]
    same = inside.copy()
    for r, c in corners:
        same &= (surface1[r, c] == s0) & (cf1.depth[r, c] > 0)
    inv = sum(w / np.where(same, cf1.depth[r, c], 1.0).astype(np.float64) for (r, c), w in zip(corners, weights))
    z1 = _predicted(sample, cf0, cf1, poses0, poses1, rows[same], cols[same])
    z_interp = 1.0 / inv[same]
    rel = np.abs(z1 - z_interp) / z_interp
    ids = cf0.instance[rows, cols]
    class_of = np.zeros(int(ids.max(initial=0)) + 1, np.int64)
    for oid in np.unique(ids[ids > 0]):
        class_of[oid] = poses0.objects[int(oid)].class_id
    noc_classes = class_of[ids]      # class id of each noc pixel, 0 = background
    classes = noc_classes[same]      # ... of each compared pixel

    # instance agreement at the nearest pixel
    xr, yr = np.rint(qx).astype(np.int64), np.rint(qy).astype(np.int64)
    land = (xr >= 0) & (xr < W) & (yr >= 0) & (yr < H)
    agree = cf1.instance[yr[land], xr[land]] == cf0.instance[rows[land], cols[land]]

    # photometric: warp t+1 back to t
    photo = _photometric(cf0.rgb if rgb0 is None else rgb0, cf1.rgb if rgb1 is None else rgb1,
                         rows, cols, yi, xi, fx, fy, inside)
    return {"noc": int(noc.sum()), "compared": int(same.sum()), "rel": rel, "classes": classes,
            "noc_classes": noc_classes,
            "landed": int(land.sum()), "agree": int(agree.sum()), "photo": photo}


def _add_photometric(out: dict, photo) -> None:
    """``out["photometric"]``: the mean absolute errors of a (warped sum, unwarped sum, count)
    triple (:func:`_photometric`) and their ratio; nothing without pixels."""
    if photo and photo[2]:
        warped, unwarped = photo[0] / photo[2], photo[1] / photo[2]
        out["photometric"] = {"warped_mae": warped, "unwarped_mae": unwarped,
                              "ratio": warped / unwarped if unwarped else None}


def _summary(rel: np.ndarray, noc: int, landed: int, agree: int, photo) -> dict:
    out = {"noc_pixels": noc, "compared_pixels": int(rel.size),
           "compared_fraction_of_noc": rel.size / noc if noc else 0.0}
    if rel.size:
        out.update({"median_rel_error": float(np.median(rel)), "p99_rel_error": float(np.quantile(rel, 0.99)),
                    "max_rel_error": float(rel.max()),
                    "fraction_within_1e-3": float(np.mean(rel <= 1e-3)),
                    "fraction_within_1e-4": float(np.mean(rel <= 1e-4))})
    out["instance_agreement"] = agree / landed if landed else None
    _add_photometric(out, photo)
    return out


def _per_class(rel: np.ndarray, classes: np.ndarray, noc_classes: np.ndarray, names: dict) -> dict:
    """Depth-consistency figures of each class (by name; 'background' for the static world): noc
    and compared pixels (a point that lands off its own face is not compared: a wrong motion of a
    limb shows as a lower compared fraction), median, p99 and max relative error, fraction within
    1e-3 (of the compared pixels)."""
    out = {}
    for cid in np.unique(classes):
        r = rel[classes == cid]
        noc = int(np.count_nonzero(noc_classes == cid))
        out["background" if cid == 0 else names.get(int(cid), str(int(cid)))] = {
            "noc_pixels": noc, "compared_fraction_of_noc": r.size / noc if noc else 0.0,
            "compared_pixels": int(r.size), "median_rel_error": float(np.median(r)),
            "p99_rel_error": float(np.quantile(r, 0.99)), "max_rel_error": float(r.max()),
            "fraction_within_1e-3": float(np.mean(r <= DEPTH_REL_TOL))}
    return out


def sequence_consistency(rendered, samples, *, direction: str = "forward") -> dict:
    """Figures of every sample of ``direction`` and of the whole sequence (pooled), with pass/fail
    flags. The check is the same both ways: from the sample's ``frame`` to its ``frame_target``.

    ``rendered``: a :class:`~asdflow_gt.render.nodes.RenderedSequence`; ``samples``:
    :class:`Sample` records of its capture (those of the other direction are skipped). The
    photometric check warps the frames as rendered, before any camera model (its noise and
    vignetting belong to no surface, so no flow could carry them: ``rendered.scene_rgb``)."""
    cap = rendered.capture
    per, rels, classes, noc_classes = [], [], [], []
    tot = {"noc": 0, "landed": 0, "agree": 0}
    photo_tot = [0.0, 0.0, 0]
    for s in samples:
        if s.direction != direction:
            continue
        f0, f1 = s.meta["frame"], s.meta["frame_target"]
        raw = sample_consistency(s, cap.camera_frame(f0, s.camera), cap.camera_frame(f1, s.camera),
                                 cap.poses(f0), cap.poses(f1), rendered.surfaces[(f0, s.camera)],
                                 rendered.surfaces[(f1, s.camera)], rendered.scene_rgb.get((f0, s.camera)),
                                 rendered.scene_rgb.get((f1, s.camera)))
        rels.append(raw["rel"])
        classes.append(raw["classes"])
        noc_classes.append(raw["noc_classes"])
        for k in tot:
            tot[k] += raw[k]
        if raw["photo"]:
            photo_tot = [a + b for a, b in zip(photo_tot, raw["photo"])]
        row = _summary(raw["rel"], raw["noc"], raw["landed"], raw["agree"], raw["photo"])
        row["key"] = f"{s.sequence}/{s.camera}/{f0}"
        per.append(row)
    rel = np.concatenate(rels) if rels else np.zeros(0)
    pooled = _summary(rel, tot["noc"], tot["landed"], tot["agree"], tuple(photo_tot))
    ok_depth = bool(rel.size) and pooled["fraction_within_1e-3"] >= MIN_FRACTION_WITHIN
    ratio = pooled.get("photometric", {}).get("ratio")
    pooled["thresholds"] = {"depth_rel_tol": DEPTH_REL_TOL, "min_fraction_within": MIN_FRACTION_WITHIN,
                            "max_photometric_ratio": MAX_PHOTOMETRIC_RATIO}
    pooled["depth_ok"] = ok_depth
    empty = np.zeros(0, np.int64)
    pooled["per_class"] = _per_class(rel, np.concatenate(classes) if classes else empty,
                                     np.concatenate(noc_classes) if noc_classes else empty, cap.info.classes)
    pooled["photometric_ok"] = ratio is not None and ratio <= MAX_PHOTOMETRIC_RATIO
    out = {"direction": direction, "sequence": pooled, "samples": per}
    if stereo_pairs(cap.info.cameras):
        out["stereo"] = stereo_consistency(rendered)
    return out


# -- stereo ----------------------------------------------------------------------------------------

def stereo_pairs(camera_names) -> list[tuple[str, str]]:
    """(left, right) name pairs of a rig: every camera ``{name}_right`` beside a camera ``{name}``."""
    names = list(camera_names)
    return [(n, n + RIGHT_SUFFIX) for n in names if n + RIGHT_SUFFIX in names]


def planar_interior(surface: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose 3x3 neighbourhood shows one plane id (``surface``, (H, W) ints,
    the renderer's plane ids; 0 = no surface is never planar); the image border is False."""
    H, W = surface.shape
    out = np.zeros((H, W), bool)
    if H < 3 or W < 3:
        return out
    c = surface[1:-1, 1:-1]
    inner = c > 0
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            inner &= surface[dy:dy + H - 2, dx:dx + W - 2] == c
    out[1:-1, 1:-1] = inner
    return out


def stereo_baseline(world_from_left: np.ndarray, world_from_right: np.ndarray) -> float:
    """Baseline B (metres) of a rectified pair: the right camera is the left one moved B > 0 along
    its own +x axis (same rotation); ValueError for any other pair."""
    right_from_left = invert_pose(np.asarray(world_from_right, np.float64)) @ np.asarray(world_from_left, np.float64)
    t = right_from_left[:3, 3]
    b = -float(t[0])
    scale = max(1.0, abs(b))
    if not (np.allclose(right_from_left[:3, :3], np.eye(3), atol=1e-9)
            and abs(t[1]) <= 1e-9 * scale and abs(t[2]) <= 1e-9 * scale and b > 0):
        raise ValueError(f"not a rectified stereo pair: right_from_left translation {t.tolist()}")
    return b


def stereo_frame_consistency(left, right, surface_left: np.ndarray, surface_right: np.ndarray, baseline: float,
                             rgb_left: np.ndarray | None = None, rgb_right: np.ndarray | None = None) -> dict:
    """Raw stereo figures of one frame: ``left`` / ``right`` are the pair's
    :class:`~asdflow_gt.capture.records.CameraFrame` (same K), ``surface_*`` their plane ids,
    ``baseline`` in metres (a wrong one shows as larger errors). ``rel`` (1-D float64): relative
    depth errors of the compared pixels; ``photo``: (warped sum, unwarped sum, count) of absolute
    RGB errors (default: the frames' own RGB), None without RGB."""
    K = left.intrinsics.K
    if not np.array_equal(K, right.intrinsics.K) or left.depth.shape != right.depth.shape:
        raise ValueError("the stereo pair's cameras differ in intrinsics or size")
    planar = planar_interior(surface_left) & (left.depth > 0)
    rows, cols = np.nonzero(planar)
    z = left.depth[rows, cols].astype(np.float64)
    qx, qy = cols - K[0, 0] * baseline / z, rows.astype(np.float64)
    H, W = planar.shape
    x0, y0, fx, fy, inside = _bilinear_setup(qx, qy, W, H)
    xi, yi = np.where(inside, x0, 0), np.where(inside, y0, 0)
    corners = [(yi, xi), (yi, xi + 1), (yi + 1, xi), (yi + 1, xi + 1)]
    weights = [(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy]
    s0 = surface_left[rows, cols]
    same, bound = inside.copy(), np.zeros(rows.shape)
    for r, c in corners:
        d = right.depth[r, c].astype(np.float64)
        same &= (surface_right[r, c] == s0) & (d > 0)
        bound = np.maximum(bound, np.where(d > 0, d, np.inf))
    visible = inside & (z <= bound * (1 + _STEREO_NOC_REL_TOL) + _STEREO_NOC_ABS_TOL)
    keep = same & visible
    inv = sum(w / np.where(keep, right.depth[r, c], 1.0).astype(np.float64) for (r, c), w in zip(corners, weights))
    z_interp = 1.0 / inv[keep]
    rel = np.abs(z[keep] - z_interp) / z_interp
    photo = _photometric(left.rgb if rgb_left is None else rgb_left, right.rgb if rgb_right is None else rgb_right,
                         rows, cols, yi, xi, fx, fy, keep)
    return {"planar": int(planar.sum()), "compared": int(keep.sum()), "occluded": int((inside & ~visible).sum()),
            "rel": rel, "photo": photo}


def _stereo_summary(rel: np.ndarray, planar: int, occluded: int, photo) -> dict:
    out = {"planar_pixels": planar, "compared_pixels": int(rel.size), "occluded_pixels": occluded}
    if rel.size:
        out.update({"median_rel_error": float(np.median(rel)), "p99_rel_error": float(np.quantile(rel, 0.99)),
                    "fraction_within_1e-3": float(np.mean(rel <= DEPTH_REL_TOL))})
    _add_photometric(out, photo)
    return out


def stereo_consistency(rendered, *, baseline: float | None = None) -> dict:
    """Stereo figures of every pair (:func:`stereo_pairs`) and frame of a
    :class:`~asdflow_gt.render.nodes.RenderedSequence`, pooled over the sequence with pass/fail
    flags (as :func:`sequence_consistency`; RGB before any camera model). ``baseline``: metres,
    instead of the one of the poses (to show that a wrong one fails)."""
    cap = rendered.capture
    per, rels, tot, photo_tot = [], [], [0, 0], [0.0, 0.0, 0]
    pairs = stereo_pairs(cap.info.cameras)
    for frame in cap.info.frames:
        poses = cap.poses(frame)
        for a, b in pairs:
            B = stereo_baseline(poses.world_from_camera[a], poses.world_from_camera[b]) if baseline is None else baseline
            left, right = cap.camera_frame(frame, a), cap.camera_frame(frame, b)
            raw = stereo_frame_consistency(left, right, rendered.surfaces[(frame, a)], rendered.surfaces[(frame, b)],
                                           B, rendered.scene_rgb.get((frame, a)), rendered.scene_rgb.get((frame, b)))
            rels.append(raw["rel"])
            tot = [tot[0] + raw["planar"], tot[1] + raw["occluded"]]
            if raw["photo"]:
                photo_tot = [x + y for x, y in zip(photo_tot, raw["photo"])]
            row = _stereo_summary(raw["rel"], raw["planar"], raw["occluded"], raw["photo"])
            row.update({"key": f"{a}/{frame}", "right": b, "baseline_m": B})
            per.append(row)
    rel = np.concatenate(rels) if rels else np.zeros(0)
    pooled = _stereo_summary(rel, tot[0], tot[1], tuple(photo_tot))
    pooled["pairs"] = [list(p) for p in pairs]
    pooled["depth_ok"] = bool(rel.size) and pooled["fraction_within_1e-3"] >= MIN_FRACTION_WITHIN
    ratio = pooled.get("photometric", {}).get("ratio")
    pooled["thresholds"] = {"depth_rel_tol": DEPTH_REL_TOL, "min_fraction_within": MIN_FRACTION_WITHIN,
                            "max_photometric_ratio": MAX_STEREO_PHOTOMETRIC_RATIO}
    pooled["photometric_ok"] = ratio is not None and ratio <= MAX_STEREO_PHOTOMETRIC_RATIO
    return {"sequence": pooled, "frames": per}
