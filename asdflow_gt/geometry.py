"""Cameras, poses and the three pure functions flow is made of.

Conventions (stated once for the whole project; see also the README):

* Camera frame: OpenCV. x right, y down, z forward. The world is right-handed.
* Pixels: ``(u, v) = (column, row)``; the centre of pixel (u, v) is at coordinates (u, v).
  ``K`` maps camera coordinates to pixel coordinates: ``[u, v, 1]^T ~ K [x, y, z]^T``.
* Poses are 4x4 homogeneous matrices named ``b_from_a``: they map coordinates in frame a to
  frame b, so composition reads ``c_from_a = c_from_b @ b_from_a``.
* Depth is planar z-depth in metres, float32; 0 (or +inf) means "no surface".

OpenGL renderers look down -Z with +Y up and put the centre of pixel i at i + 0.5; the one
conversion lives in :func:`opengl_from_opencv_pose` / :func:`opengl_principal_point`, used only
by the renderer boundary.

Vehicle and world frames of the scenes (:mod:`asdflow_gt.analytic`, :mod:`asdflow_gt.render`):
x forward, y left, z up; :data:`CAMERA_AXES_FORWARD` turns an OpenCV camera into such a frame
looking along +x, and :func:`rot_z` turns about the up axis.
"""
from __future__ import annotations

import numpy as np

ROTATION_TOLERANCE = 1e-5

#: ``cv_from_gl``: OpenGL camera coordinates (x right, y up, looking down -z) to OpenCV ones
#: (x right, y down, z forward), so ``world_from_gl = world_from_cv @ CV_FROM_GL``. It is its own
#: inverse (it is also ``gl_from_cv``), but it is named for the way it is used.
CV_FROM_GL = np.diag([1.0, -1.0, -1.0, 1.0])

#: ``body_from_camera`` rotation (3, 3) of an OpenCV camera looking along +x of a body frame with
#: x forward, y left, z up: camera x = body -y (right), camera y = body -z (down), camera z = +x.
CAMERA_AXES_FORWARD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _matrix(x, name: str, n: int) -> np.ndarray:
    """``x`` as a finite (n, n) float64 matrix, or ValueError naming ``name``."""
    try:
        m = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not a {n}x{n} matrix of numbers ({exc})") from None
    if m.shape != (n, n):
        raise ValueError(f"{name}: expected a {n}x{n} matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name}: matrix has NaN or infinite entries")
    return m


def check_pose(b_from_a, name: str = "pose") -> np.ndarray:
    """Validate a 4x4 rigid transform: finite, last row [0 0 0 1], orthonormal rotation with det +1."""
    m = _matrix(b_from_a, name, 4)
    if np.max(np.abs(m[3] - [0, 0, 0, 1])) > ROTATION_TOLERANCE:
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1], got {m[3].tolist()}")
    r = m[:3, :3]
    err = np.max(np.abs(r.T @ r - np.eye(3)))
    if err > ROTATION_TOLERANCE:
        raise ValueError(f"{name}: rotation is not orthonormal (max |R^T R - I| = {err:.3g})")
    det = np.linalg.det(r)
    if abs(det - 1.0) > ROTATION_TOLERANCE:
        raise ValueError(f"{name}: rotation determinant is {det:.6g}, expected +1")
    return m


def check_intrinsics(K, name: str = "K") -> np.ndarray:
    """Validate a 3x3 pinhole matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0."""
    k = _matrix(K, name, 3)
    if k[0, 0] <= 0 or k[1, 1] <= 0 or np.any(k[2] != [0, 0, 1]) or k[1, 0] != 0:
        raise ValueError(f"{name}: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
    return k


def invert_pose(b_from_a: np.ndarray) -> np.ndarray:
    """``a_from_b`` of a rigid ``b_from_a`` (exact transpose of the rotation)."""
    r = b_from_a[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ b_from_a[:3, 3]
    return out


def pixel_grid(x0: int, y0: int, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates of a window: ``us, vs`` each (height, width) float64."""
    us = np.arange(x0, x0 + width, dtype=np.float64)
    vs = np.arange(y0, y0 + height, dtype=np.float64)
    return np.broadcast_to(us[None, :], (height, width)), np.broadcast_to(vs[:, None], (height, width))


def unproject(us: np.ndarray, vs: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Points in the camera frame of pixels ``(us, vs)`` with z-``depth``: ``X = depth * K^-1 [u, v, 1]^T``.

    Parameters
    ----------
    us, vs : ndarray, shape (N,), float64, pixels
        Pixel-centre coordinates (column, row).
    depth : ndarray, shape (N,), float32 or float64, metres
        Planar z-depth of each pixel (0 gives the camera centre: filter "no surface" first).
    K : ndarray, shape (3, 3), float64
        Pinhole intrinsics (skew allowed).

    Returns
    -------
    points_cam : ndarray, shape (N, 3), float64, metres
        Points in the OpenCV camera frame; ``points_cam[:, 2] == depth``.

    Examples
    --------
    The inverse of :func:`project`:

    >>> K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
    >>> us, vs, z = np.array([0.0, 319.5, 600.25]), np.array([10.0, 239.5, 470.0]), np.array([2.0, 5.0, 80.0])
    >>> p = unproject(us, vs, z, K)
    >>> p[1].tolist()
    [0.0, 0.0, 5.0]
    >>> u2, v2, z2 = project(p, K)
    >>> bool(np.allclose(u2, us) and np.allclose(v2, vs) and np.array_equal(z2, z))
    True
    """
    fx, s, cx = K[0]
    fy, cy = K[1, 1], K[1, 2]
    z = np.asarray(depth, dtype=np.float64)
    y = (vs - cy) / fy
    x = (us - cx - s * y) / fx
    return np.stack([x * z, y * z, z], axis=-1)


def transform_points(b_from_a: np.ndarray, points_a: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to points of frame a: ``points_b = R points_a + t``.

    Parameters
    ----------
    b_from_a : ndarray, shape (4, 4), float64
        Rigid transform (rotation R, translation t in metres) from frame a to frame b.
    points_a : ndarray, shape (N, 3), float64, metres
        Points in frame a.

    Returns
    -------
    points_b : ndarray, shape (N, 3), float64, metres
        The same points in frame b.

    Examples
    --------
    >>> b_from_a = np.eye(4)
    >>> b_from_a[:3, :3], b_from_a[:3, 3] = rot_z(np.pi / 2), (1.0, 0.0, 0.0)
    >>> transform_points(b_from_a, np.array([[1.0, 0.0, 0.0]])).round(12).tolist()
    [[1.0, 1.0, 0.0]]
    """
    return points_a @ b_from_a[:3, :3].T + b_from_a[:3, 3]


def project(points_cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates and z-depth of camera points: ``[u, v, 1]^T ~ K X``.

    Parameters
    ----------
    points_cam : ndarray, shape (N, 3), float64, metres
        Points in the OpenCV camera frame.
    K : ndarray, shape (3, 3), float64
        Pinhole intrinsics (skew allowed).

    Returns
    -------
    us, vs : ndarray, shape (N,), float64, pixels
        Pixel-centre coordinates; not finite where ``z <= 0`` (behind or at the camera centre).
    z : ndarray, shape (N,), float64, metres
        ``points_cam[:, 2]`` (a view, not a copy).

    Examples
    --------
    >>> K = np.array([[100.0, 0.0, 50.0], [0.0, 100.0, 40.0], [0.0, 0.0, 1.0]])
    >>> us, vs, z = project(np.array([[1.0, -0.5, 4.0], [0.0, 0.0, -1.0]]), K)
    >>> us[0].item(), vs[0].item(), z.tolist(), bool(np.isfinite(us[1]) or np.isfinite(vs[1]))
    (75.0, 27.5, [4.0, -1.0], False)
    """
    z = points_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(z > 0, 1.0 / np.where(z > 0, z, 1.0), np.inf)
        xn, yn = points_cam[:, 0] * inv, points_cam[:, 1] * inv
        us = K[0, 0] * xn + K[0, 1] * yn + K[0, 2]
        vs = K[1, 1] * yn + K[1, 2]
    return us, vs, z


def ray_directions(us: np.ndarray, vs: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Unnormalised rays ``K^-1 [u, v, 1]`` (z component 1), (N, 3) float64."""
    return unproject(us, vs, np.ones_like(us, dtype=np.float64), K)


def range_to_z(range_m: np.ndarray, us: np.ndarray, vs: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Convert Euclidean range along each pixel's ray to planar z-depth (same shape as ``range_m``)."""
    rays = ray_directions(us.ravel(), vs.ravel(), K)
    norm = np.linalg.norm(rays, axis=1).reshape(range_m.shape)
    return (range_m / norm).astype(range_m.dtype)


def opengl_from_opencv_pose(world_from_camera_cv: np.ndarray) -> np.ndarray:
    """World pose of an OpenGL camera (looks down -Z, +Y up) from an OpenCV ``world_from_camera``.

    Parameters
    ----------
    world_from_camera_cv : ndarray, shape (4, 4), float64
        Pose of the OpenCV camera (x right, y down, z forward) in the world.

    Returns
    -------
    world_from_camera_gl : ndarray, shape (4, 4), float64
        ``world_from_camera_cv @ CV_FROM_GL``: the same centre, y and z axes flipped.

    Examples
    --------
    >>> opengl_from_opencv_pose(np.eye(4)).diagonal().tolist()
    [1.0, -1.0, -1.0, 1.0]
    """
    return world_from_camera_cv @ CV_FROM_GL


def opengl_principal_point(K: np.ndarray) -> tuple[float, float]:
    """(cx, cy) for an OpenGL renderer whose pixel i has its centre at i + 0.5."""
    return float(K[0, 2]) + 0.5, float(K[1, 2]) + 0.5


def rot_z(angle: float) -> np.ndarray:
    """Rotation about +z (the up axis of the scene frames) by ``angle``, counter-clockwise seen from above.

    Parameters
    ----------
    angle : float, radians

    Returns
    -------
    R : ndarray, shape (3, 3), float64
        ``[[cos, -sin, 0], [sin, cos, 0], [0, 0, 1]]``; ``R @ x`` turns +x towards +y.

    Examples
    --------
    >>> (rot_z(np.pi / 2) @ [1.0, 0.0, 0.0]).round(12).tolist()
    [0.0, 1.0, 0.0]
    >>> bool(np.allclose(rot_z(0.3) @ rot_z(-0.3), np.eye(3)))
    True
    """
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


__all__ = ["CAMERA_AXES_FORWARD", "CV_FROM_GL", "ROTATION_TOLERANCE", "check_intrinsics", "check_pose",
           "invert_pose", "opengl_from_opencv_pose", "opengl_principal_point", "pixel_grid", "project",
           "range_to_z", "ray_directions", "rot_z", "transform_points", "unproject"]
