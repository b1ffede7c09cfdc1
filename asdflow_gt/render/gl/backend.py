"""The renderer behind a small interface: nodes in, depth / id / colour passes out (pyrender, headless).

* Platform: ``PYOPENGL_PLATFORM`` chooses (``egl`` when unset; ``osmesa`` as the fallback where
  EGL is unavailable, which needs PyOpenGL >= 3.1.4 and libosmesa6). Nothing is imported or set
  when this module is imported: the first renderer made (:func:`offscreen_renderer`) applies the
  global effects and imports pyrender (:func:`.patches.import_pyrender`).
* One ``pyrender.OffscreenRenderer`` per process, created on first use and reused (deleting one on
  EGL terminates the shared display). One ``pyrender.Scene`` per rendered sequence: meshes are
  uploaded once, passes toggle ``mesh.is_visible`` and move the camera node.
* pyrender's internals are touched only by :mod:`.patches` (pinned pyrender 0.1.45,
  checked): MSAA is off for every pass (pyrender's stock framebuffer has 4 samples, which makes
  depth come from sample 0, not the pixel centre, and blends ids at edges), so each pixel shows
  exactly the surface through its centre; windows are scissored; the context update and the draw
  sort skip work that cannot change the pixels.
* Conventions: OpenCV poses and intrinsics come in; :func:`geometry.opengl_from_opencv_pose` and
  :func:`geometry.opengl_principal_point` convert them, nowhere else.
* Windows: a pass can be restricted to a pixel window (x0, y0, w, h) of the image. The camera and
  the framebuffer stay those of the full image; a scissor limits rasterisation (and the clear) to
  the window and only the window is read back. The window's pixels are therefore bit-identical to
  the same pixels of a full-frame pass, at the cost of the window only. (A crop camera — principal
  point shifted by (-x0, -y0), a w x h viewport — clips triangles differently and changed depth at
  grazing pixels by up to 1.6e-3 relative at 1920x1080, beyond the capture's agreement rule.)
* Depth is the planar z-depth from the 24-bit depth buffer, linearised in float64 and stored as
  float32 metres, 0 = nothing. Its quantisation step is about ``z^2 / znear * 2^-24``: callers
  pass the largest safe znear.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...geometry import opengl_from_opencv_pose, opengl_principal_point
from ..finish import fogged
from ..nodes import PrimitiveSpec, decode_ids
from ..town.textures import texture
from .patches import RendererPatches, flat_id_colours, import_pyrender, opengl_platform

if TYPE_CHECKING:
    import pyrender

log = logging.getLogger(__name__)

__all__ = ["SceneRenderer", "View", "gl_info", "offscreen_renderer", "platform", "renderer_patches"]

#: the process's renderer and its patches (made once by :func:`offscreen_renderer`)
_PROCESS: dict = {}


def platform() -> str:
    """The PyOpenGL platform (``PYOPENGL_PLATFORM``, ``egl`` by default)."""
    return opengl_platform()


def offscreen_renderer() -> pyrender.OffscreenRenderer:
    """The process's renderer (created once, with pyrender imported and its renderer patched:
    MSAA off, windowed passes; see :mod:`.patches`)."""
    r = _PROCESS.get("renderer")
    if r is None:
        pyrender = import_pyrender()
        try:
            r = pyrender.OffscreenRenderer(64, 64)
        except Exception as exc:   # EGL/OSMesa raise assorted errors when no context can be made
            raise RuntimeError(f"cannot create a headless OpenGL context with PYOPENGL_PLATFORM="
                               f"{platform()} ({type(exc).__name__}: {exc}); try PYOPENGL_PLATFORM=osmesa "
                               f"(needs libosmesa6 and PyOpenGL >= 3.1.4) or egl") from None
        log.debug("pyrender %s renderer: %s", platform(), gl_info(r))      # in report.json too
        patches = RendererPatches(r._renderer, r._platform)
        patches.install()
        flat_id_colours(r._renderer._program_cache)
        _PROCESS["renderer"], _PROCESS["patches"] = r, patches
    return r


def renderer_patches() -> RendererPatches:
    """The patches (and pass state) of the process's renderer, made by :func:`offscreen_renderer`."""
    offscreen_renderer()
    return _PROCESS["patches"]


def gl_info(r: pyrender.OffscreenRenderer | None = None) -> dict:
    """Platform, GL renderer and GL version strings of ``r`` (default: the process's renderer;
    only the platform while none has been made)."""
    r = r or _PROCESS.get("renderer")
    if r is None:
        return {"platform": platform()}
    from OpenGL import GL
    r._platform.make_current()
    try:
        txt = lambda e: (GL.glGetString(e) or b"").decode(errors="replace")
        return {"platform": platform(), "renderer": txt(GL.GL_RENDERER), "version": txt(GL.GL_VERSION)}
    finally:
        r._platform.make_uncurrent()


@dataclass(frozen=True)
class View:
    """A camera for one pass: OpenCV ``K`` (3, 3) (no skew) of the full image, ``world_from_camera``
    (4, 4), the full image size, near/far planes (metres) and the window (x0, y0, w, h) of the
    image that is rendered and read back (None = the whole image)."""
    K: np.ndarray
    world_from_camera: np.ndarray
    width: int
    height: int
    znear: float
    zfar: float
    window: tuple | None = None

    def crop(self, x0: int, y0: int, x1: int, y1: int) -> "View":
        return View(self.K, self.world_from_camera, self.width, self.height, self.znear, self.zfar,
                    (int(x0), int(y0), int(x1 - x0), int(y1 - y0)))

    @property
    def size(self) -> tuple[int, int]:
        return (self.width, self.height) if self.window is None else self.window[2:]


class SceneRenderer:
    """All nodes of one sequence in one pyrender scene, drawn by the process's renderer."""

    def __init__(self, nodes, *, sky_color=(0.6, 0.75, 0.9), ambient: float = 0.35,
                 sun_direction=(0.4, 0.3, 0.85), sun_intensity: float = 3.0, sun_color=(1.0, 1.0, 1.0),
                 shadows: bool = False, fog_density: float = 0.0, fog_color=(0.75, 0.78, 0.8)):
        self.shadows, self.fog_density = bool(shadows), float(fog_density)
        self.fog_color = np.asarray(fog_color, np.float64)
        self.renderer = offscreen_renderer()
        self._patches = renderer_patches()
        pyrender = import_pyrender()
        self.scene = pyrender.Scene(bg_color=[*sky_color, 1.0], ambient_light=[ambient] * 3)
        self._textures: dict = {}
        self.nodes: dict = {}
        for spec in nodes:
            prims = [self._primitive(p) for p in spec.primitives]
            self.nodes[spec.key] = self.scene.add(pyrender.Mesh(prims, name=str(spec.key)), pose=spec.pose)
        z = np.asarray(sun_direction, float)
        z /= np.linalg.norm(z)
        x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        sun = np.eye(4)
        sun[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
        self.scene.add(pyrender.DirectionalLight(color=np.asarray(sun_color, np.float64), intensity=sun_intensity),
                       pose=sun)
        self.camera = pyrender.IntrinsicsCamera(1.0, 1.0, 0.0, 0.0, znear=0.1, zfar=100.0)
        self.camera_node = self.scene.add(self.camera, pose=np.eye(4))
        self._visible = None

    def _primitive(self, p: PrimitiveSpec) -> pyrender.Primitive:
        pyrender = import_pyrender()
        tex = None
        if p.texture is not None:
            key = tuple(p.texture)
            if key not in self._textures:
                self._textures[key] = pyrender.Texture(source=np.ascontiguousarray(texture(*key)),
                                                       source_channels="RGB")
            tex = self._textures[key]
        mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=[*p.color, 1.0], baseColorTexture=tex,
                                                 metallicFactor=0.0, roughnessFactor=1.0)
        return pyrender.Primitive(positions=p.vertices, normals=p.normals, indices=p.faces,
                                  texcoord_0=p.uv if tex is not None else None,
                                  color_0=p.colors, material=mat)

    # -- state ---------------------------------------------------------------------------------
    def set_pose(self, key, world_from_node: np.ndarray) -> None:
        self.scene.set_pose(self.nodes[key], world_from_node)

    def show(self, keys) -> None:
        """Make exactly ``keys`` visible."""
        keys = frozenset(keys)
        if keys == self._visible:
            return
        for k, node in self.nodes.items():
            node.mesh.is_visible = k in keys
        self._visible = keys

    def _set_view(self, view: View) -> None:
        K = view.K
        if K[0, 1] != 0:
            raise ValueError("the renderer takes intrinsics without skew (K[0, 1] = 0)")
        cx, cy = opengl_principal_point(K)
        cam = self.camera
        cam.fx, cam.fy = float(K[0, 0]), float(K[1, 1])
        cam.cx, cam.cy = cx, cy
        cam.znear, cam.zfar = float(view.znear), float(view.zfar)
        self.scene.set_pose(self.camera_node, opengl_from_opencv_pose(view.world_from_camera))
        self.renderer.viewport_width, self.renderer.viewport_height = int(view.width), int(view.height)

    def _render(self, view: View, flags, *, depth_only: bool = False, shadow_box=None):
        """One pass: (color, depth) of the view's window, or depth alone with ``depth_only``."""
        self._set_view(view)
        with self._patches.pass_state(window=view.window, depth_only=depth_only, shadow_box=shadow_box):
            out = self.renderer.render(self.scene, flags=flags | import_pyrender().RenderFlags.SKIP_CULL_FACES)
        if view.window is not None and not self.renderer._platform.supports_framebuffers():
            # OSMesa draws into its default buffer, read back whole by pyrender: cut the window out
            x0, y0, w, h = view.window
            cut = lambda a: np.ascontiguousarray(a[y0:y0 + h, x0:x0 + w])
            out = cut(out) if isinstance(out, np.ndarray) else tuple(cut(a) for a in out)
        return out

    # -- passes --------------------------------------------------------------------------------
    def depth(self, view: View) -> np.ndarray:
        """z-depth of the visible nodes, (h, w) float32 metres, 0 = nothing.

        Drawn with the id pass's (FLAT) shader program, colour not read back: a surface's
        fragments, and so its depth, are then exactly those of the full-scene id pass. pyrender's
        depth-only program rounds vertex positions differently, so a face seen edge-on could
        cover a pixel in one pass and not in the other (seen: a rider's frame along the centre
        column, 7 pixels 1 cm apart)."""
        out = self._render(view, import_pyrender().RenderFlags.FLAT, depth_only=True)
        depth = out[1] if isinstance(out, tuple) else out
        return np.ascontiguousarray(depth, np.float32)

    def ids(self, view: View) -> tuple[np.ndarray, np.ndarray]:
        """Unlit (FLAT) pass over id-coloured nodes: ids (h, w) uint32 (see
        :func:`decode_ids`, 0 = nothing) and the z-depth (h, w) float32 of the same pass."""
        sky = self.scene.bg_color.copy()
        self.scene.bg_color = np.array([0.0, 0.0, 0.0, 1.0])
        try:
            color, depth = self._render(view, import_pyrender().RenderFlags.FLAT)
        finally:
            self.scene.bg_color = sky
        return decode_ids(color), np.ascontiguousarray(depth, np.float32)

    def rgb(self, view: View, *, supersampling: int = 1) -> np.ndarray:
        """Lit, textured colour (h, w, 3) uint8.

        With ``supersampling`` 1, no shadows and no fog (the defaults): one sample per pixel, at its
        centre (no MSAA), as every ground-truth pass. Otherwise (see :meth:`_look`) the picture is
        drawn at ``supersampling`` times the size, with the sun's shadows and the fog, and each
        pixel is the mean of its ``s x s`` samples in linear light (a box filter over the pixel's
        area): anti-aliased. Ground-truth passes are never supersampled."""
        k = int(supersampling)
        if k < 1:
            raise ValueError(f"supersampling must be >= 1, got {supersampling}")
        if k == 1 and not self.shadows and self.fog_density == 0:
            color, _ = self._render(view, import_pyrender().RenderFlags.NONE)
            return np.ascontiguousarray(color[..., :3], np.uint8)
        return self._look(view, k)

    def _look(self, view: View, k: int) -> np.ndarray:
        """The RGB of :meth:`rgb` with supersampling ``k``, shadows and fog: the view drawn at
        ``k`` times its size (the same rays through each sample: ``K' = S K`` with the pixel-centre
        shift ``(k - 1) / 2``); fog mixes each sample's colour with the fog colour by
        ``exp(-density * depth)`` (z-depth; the sky is all fog); then ``k x k`` means in linear light."""
        pyrender = import_pyrender()
        K = np.array(view.K, np.float64)
        big_K = K.copy()
        big_K[0, 0], big_K[1, 1] = K[0, 0] * k, K[1, 1] * k
        big_K[0, 2], big_K[1, 2] = (K[0, 2] + 0.5) * k - 0.5, (K[1, 2] + 0.5) * k - 0.5
        window = None if view.window is None else tuple(int(v) * k for v in view.window)
        big = View(big_K, view.world_from_camera, view.width * k, view.height * k, view.znear, view.zfar, window)
        flags = pyrender.RenderFlags.NONE
        box = None
        if self.shadows:
            flags |= pyrender.RenderFlags.SHADOWS_DIRECTIONAL
            box = self._shadow_box(view)
            self.renderer._platform.make_current()      # a crop pass may have left its scissor on
            try:
                from OpenGL import GL
                GL.glDisable(GL.GL_SCISSOR_TEST)
            finally:
                self.renderer._platform.make_uncurrent()
        color, depth = self._render(big, flags, shadow_box=box)
        lin = (color[..., :3].astype(np.float64) / 255.0) ** 2.2
        if self.fog_density > 0:
            lin = fogged(lin, depth, self.fog_density, self.fog_color)
        h, w = lin.shape[0] // k, lin.shape[1] // k
        mean = lin.reshape(h, k, w, k, 3).mean(axis=(1, 3))
        return np.ascontiguousarray(np.clip(np.rint(mean ** (1 / 2.2) * 255.0), 0, 255).astype(np.uint8))

    @staticmethod
    def _shadow_box(view: View) -> tuple:
        """The region whose shadows are drawn: 60 m about a point on the ground 30 m ahead of the camera."""
        wc = view.world_from_camera
        ahead = wc[:3, 2].copy()
        ahead[2] = 0.0
        n = np.linalg.norm(ahead)
        ahead = ahead / n if n > 1e-9 else ahead
        centre = wc[:3, 3] + 30.0 * ahead
        centre[2] = 0.0
        return tuple(float(v) for v in centre), 60.0
