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
"""
from __future__ import annotations

import numpy as np

ROTATION_TOLERANCE = 1e-5

#: right-multiplying an OpenCV camera-to-world pose by this gives the OpenGL one (and back).
GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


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
    """Points in the camera frame, (N, 3) float64 metres, of pixels ``(us, vs)`` with z-``depth``.

    ``X = depth * K^-1 [u, v, 1]^T``; all inputs are 1-D of length N.
    """
    fx, s, cx = K[0]
    fy, cy = K[1, 1], K[1, 2]
    z = np.asarray(depth, dtype=np.float64)
    y = (vs - cy) / fy
    x = (us - cx - s * y) / fx
    return np.stack([x * z, y * z, z], axis=-1)


def transform_points(b_from_a: np.ndarray, points_a: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to (N, 3) points of frame a; returns (N, 3) points of frame b."""
    return points_a @ b_from_a[:3, :3].T + b_from_a[:3, 3]


def project(points_cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates ``(us, vs)`` and depth ``z`` of (N, 3) camera points (z <= 0: us, vs not finite)."""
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
    """World pose of an OpenGL camera (looks down -Z, +Y up) from an OpenCV ``world_from_camera``."""
    return world_from_camera_cv @ GL_FROM_CV


def opengl_principal_point(K: np.ndarray) -> tuple[float, float]:
    """(cx, cy) for an OpenGL renderer whose pixel i has its centre at i + 0.5."""
    return float(K[0, 2]) + 0.5, float(K[1, 2]) + 0.5
