"""What both renderers apply to a finished RGB frame: fog (:func:`fogged`) and the optional camera
model (exposure, vignetting and sensor noise: :func:`apply_camera_model`).

The camera model is applied to a finished RGB frame (either renderer's: pyrender's, after its supersampling and fog,
or Cycles', after the fog) in linear light, in this order:

1. **exposure**: ``I * 2 ** exposure_ev``;
2. **vignetting**: ``I * (1 - vignetting * (1 - cos(theta) ** 4))``, ``theta`` the angle between
   the pixel centre's ray and the optical axis (from the camera's K): the natural cos^4 fall-off
   of a lens, ``vignetting`` 0 .. 1 its strength;
3. **noise**: Gaussian noise of variance ``noise ** 2 * (I + 0.01)`` per channel (shot noise that
   grows with the signal, and a read-noise floor), drawn from
   ``numpy.random.default_rng((scene seed, crc32(camera name), frame index))``: the same image in
   every run, whatever the workers, the renderer or the other cameras rendered with it;

then clipped to 0 .. 1 and encoded as 8-bit sRGB (gamma 2.2, as the rest of the renderer). The
ground-truth passes (depth, ids, flow) never see the model. The three parameters are fields of
:class:`~asdflow_gt.render.scene.CameraSpec` (``exposure_ev``, ``vignetting``, ``noise``; left out
of scene files while 0, so older files hash and render as before) and options of
``render-sequence`` (``--exposure``, ``--vignetting``, ``--noise``), which set them for every camera.
"""
from __future__ import annotations

import zlib

import numpy as np

from .scene.records import CAMERA_MODEL_KEYS

__all__ = ["CAMERA_MODEL_KEYS", "apply_camera_model", "fogged", "has_camera_model"]

#: the read-noise floor, as a linear intensity added to the signal in the noise variance
READ_FLOOR = 0.01


def has_camera_model(cam) -> bool:
    """True where camera ``cam`` (a CameraSpec) changes its RGB frames."""
    return any(float(getattr(cam, k)) != v for k, v in CAMERA_MODEL_KEYS.items())


def apply_camera_model(rgb: np.ndarray, K: np.ndarray, cam, seed: int | None, frame_index: int) -> np.ndarray:
    """The frame ``rgb`` (H, W, 3) uint8 sRGB seen through the camera model of ``cam`` (see the
    module doc); ``K`` (3, 3) its intrinsics; the scene's ``seed`` (None: 0), the camera's name
    and ``frame_index`` seed the noise. Returns (H, W, 3) uint8 (``rgb`` itself where the model changes nothing)."""
    if not has_camera_model(cam):
        return rgb
    lin = (rgb.astype(np.float64) / 255.0) ** 2.2
    if cam.exposure_ev:
        lin = lin * 2.0 ** float(cam.exposure_ev)
    if cam.vignetting:
        h, w = rgb.shape[:2]
        K = np.asarray(K, np.float64)
        x = (np.arange(w, dtype=np.float64) - K[0, 2]) / K[0, 0]
        y = (np.arange(h, dtype=np.float64) - K[1, 2]) / K[1, 1]
        cos2 = 1.0 / (1.0 + x[None, :] ** 2 + y[:, None] ** 2)          # cos(theta) ** 2
        lin = lin * (1.0 - float(cam.vignetting) * (1.0 - cos2 ** 2))[..., None]
    if cam.noise:
        rng = np.random.default_rng((int(seed or 0), zlib.crc32(cam.name.encode()), int(frame_index)))
        sigma = float(cam.noise) * np.sqrt(np.clip(lin, 0.0, None) + READ_FLOOR)
        lin = lin + sigma * rng.standard_normal(lin.shape)
    return np.ascontiguousarray(np.clip(np.rint(np.clip(lin, 0.0, 1.0) ** (1 / 2.2) * 255.0), 0, 255).astype(np.uint8))


def fogged(linear: np.ndarray, depth: np.ndarray, density: float, color) -> np.ndarray:
    """Fog over a picture in linear light: (H, W, 3) float64 mixed with ``color`` (sRGB 0..1,
    gamma 2.2) by ``exp(-density * depth)`` per pixel (z-depth in metres; where ``depth`` is 0,
    the sky, all fog). Used by the pyrender backend and for Cycles frames (:mod:`asdflow_gt.blender.town`)."""
    t = np.where(depth > 0, np.exp(-density * depth.astype(np.float64)), 0.0)[..., None]
    return linear * t + (np.asarray(color, np.float64) ** 2.2) * (1.0 - t)
