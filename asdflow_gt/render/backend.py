"""The only OpenGL code of the project: pyrender, headless, one renderer per process.

* Platform: ``PYOPENGL_PLATFORM`` chooses (``egl`` by default, set here if unset; ``osmesa`` as the
  fallback where EGL is unavailable, which needs PyOpenGL >= 3.1.4 and libosmesa6). It must be
  set before anything imports OpenGL.
* One ``pyrender.OffscreenRenderer`` per process, created on first use and reused (deleting one on
  EGL terminates the shared display). One ``pyrender.Scene`` per rendered sequence: meshes are
  uploaded once, passes toggle ``mesh.is_visible`` and move the camera node.
* MSAA is off for every pass: pyrender's offscreen framebuffer is rebuilt with 0 samples (its stock
  setup uses 4, which makes depth come from sample 0, not the pixel centre, and blends ids at edges).
  Each pixel therefore shows exactly the surface through its centre.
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
import os
import types
from dataclasses import dataclass

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402

if not hasattr(np, "infty"):       # pyrender 0.1.45 uses np.infty (removed in numpy 2)
    np.infty = np.inf

import pyrender  # noqa: E402
from OpenGL import GL  # noqa: E402

from ..geometry import opengl_from_opencv_pose, opengl_principal_point  # noqa: E402
from .textures import texture  # noqa: E402

log = logging.getLogger(__name__)

_STATE: dict = {}


def platform() -> str:
    return os.environ.get("PYOPENGL_PLATFORM", "egl")


def _single_sample_framebuffer(self) -> None:
    """pyrender ``Renderer._configure_main_framebuffer`` with 0 samples (MSAA off)."""
    dims = (self.viewport_width, self.viewport_height)
    if self._main_fb is not None and dims != self._main_fb_dims:
        self._delete_main_framebuffer()
    if self._main_fb is not None:
        return
    w, h = dims
    self._main_cb, self._main_db = GL.glGenRenderbuffers(2)
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_cb)
    GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA, w, h)
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_db)
    GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, w, h)
    self._main_fb = GL.glGenFramebuffers(1)
    GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
    GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, self._main_cb)
    GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, self._main_db)
    # the "multisample" target pyrender draws into and blits from: 0 samples = a plain buffer
    self._main_cb_ms, self._main_db_ms = GL.glGenRenderbuffers(2)
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_cb_ms)
    GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, 0, GL.GL_RGBA, w, h)
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_db_ms)
    GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, 0, GL.GL_DEPTH_COMPONENT24, w, h)
    self._main_fb_ms = GL.glGenFramebuffers(1)
    GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb_ms)
    GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER,
                                 self._main_cb_ms)
    GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER,
                                 self._main_db_ms)
    self._main_fb_dims = dims


def _forward_viewport_with_scissor(self, flags) -> None:
    """pyrender's forward-pass viewport setup, then the scissor of the current window (if any)."""
    type(self)._configure_forward_pass_viewport(self, flags)
    win = getattr(self, "_asdflow_window", None)
    if win is None:
        GL.glDisable(GL.GL_SCISSOR_TEST)
        return
    x0, y0, w, h = win
    GL.glEnable(GL.GL_SCISSOR_TEST)
    GL.glScissor(int(x0), int(self.viewport_height - y0 - h), int(w), int(h))


def _read_window(self, scene, flags):
    """pyrender's framebuffer read-back, limited to the current window; depth linearised in float64.

    Returns depth (h, w) float32 for DEPTH_ONLY passes, else (color (h, w, 3) uint8, depth)."""
    W, H = self._main_fb_dims
    x0, y0, w, h = getattr(self, "_asdflow_window", None) or (0, 0, W, H)
    gl_y = H - y0 - h
    GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb_ms)     # single-sampled: read directly
    raw = GL.glReadPixels(x0, gl_y, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT)
    d = np.flip(np.frombuffer(raw, dtype=np.float32).reshape(h, w), axis=0).astype(np.float64)
    cam = scene.main_camera_node.camera
    n, f = float(cam.znear), float(cam.zfar)
    hit = d < 1.0
    ndc = 2.0 * d - 1.0
    depth = np.where(hit, 2.0 * n * f / np.where(hit, f + n - ndc * (f - n), 1.0), 0.0).astype(np.float32)
    if flags & pyrender.RenderFlags.DEPTH_ONLY or getattr(self, "_asdflow_depth_only", False):
        return depth
    raw = GL.glReadPixels(x0, gl_y, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
    color = np.flip(np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3), axis=0)
    return np.ascontiguousarray(color), depth


def _update_context_once_per_scene(self, scene, flags) -> None:
    """pyrender's ``_update_context`` (upload new meshes and textures), skipped while the scene and
    its mesh and light sets are those of the last pass: our scenes only toggle visibility and move
    nodes, and the stock version walks every primitive's textures on every pass."""
    key = (len(scene.meshes), len(scene.lights), int(flags) & int(pyrender.RenderFlags.SHADOWS_ALL))
    if getattr(self, "_asdflow_ctx_scene", None) is scene and self._asdflow_ctx_key == key:
        return
    type(self)._update_context(self, scene, flags)
    self._asdflow_ctx_scene, self._asdflow_ctx_key = scene, key


def _sorted_visible_mesh_nodes(self, scene):
    """pyrender's draw order (solid then transparent, far to near) over the visible nodes only.
    Python's sort is stable, so the visible nodes keep exactly the order the stock function gives
    them among all nodes: the same draws, the same pixels, without sorting hidden nodes."""
    cam_loc = scene.get_pose(scene.main_camera_node)[:3, 3]
    solid, trans = [], []
    for node in scene.mesh_nodes:
        if node.mesh.is_visible:
            (trans if node.mesh.is_transparent else solid).append(node)
    key = lambda n: -np.linalg.norm(scene.get_pose(n)[:3, 3] - cam_loc)
    trans.sort(key=key)
    solid.sort(key=key)
    return solid + trans


def offscreen_renderer() -> pyrender.OffscreenRenderer:
    """The process's renderer (created once; its GL renderer patched: MSAA off, windowed passes)."""
    r = _STATE.get("renderer")
    if r is None:
        try:
            r = pyrender.OffscreenRenderer(64, 64)
        except Exception as exc:   # EGL/OSMesa raise assorted errors when no context can be made
            raise RuntimeError(f"cannot create a headless OpenGL context with PYOPENGL_PLATFORM="
                               f"{platform()} ({type(exc).__name__}: {exc}); try PYOPENGL_PLATFORM=osmesa "
                               f"(needs libosmesa6 and PyOpenGL >= 3.1.4) or egl") from None
        _STATE["renderer"] = r
        log.info("pyrender %s renderer: %s", platform(), gl_info(r))
    _patch(r)
    return r


def _patch(r: pyrender.OffscreenRenderer) -> None:
    inner = r._renderer
    if getattr(inner, "_asdflow_patched", False):
        return
    inner._configure_main_framebuffer = types.MethodType(_single_sample_framebuffer, inner)
    inner._configure_forward_pass_viewport = types.MethodType(_forward_viewport_with_scissor, inner)
    inner._read_main_framebuffer = types.MethodType(_read_window, inner)
    inner._update_context = types.MethodType(_update_context_once_per_scene, inner)
    inner._sorted_mesh_nodes = types.MethodType(_sorted_visible_mesh_nodes, inner)
    inner._delete_main_framebuffer()
    inner._asdflow_window = None
    inner._asdflow_patched = True


def gl_info(r: pyrender.OffscreenRenderer | None = None) -> dict:
    r = r or _STATE.get("renderer")
    if r is None:
        return {"platform": platform()}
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


@dataclass(frozen=True)
class PrimitiveSpec:
    """Triangles of one material: vertices/normals (N, 3) float32, faces (M, 3) uint32, texture
    coordinates uv (N, 2) float32 and the procedural ``texture`` (name, seed) or None, per-vertex
    ``colors`` (N, 3) float32 0..1 or None, and a ``color`` factor (3,) multiplying both."""
    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    texture: tuple | None = None
    colors: np.ndarray | None = None
    color: tuple = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class NodeSpec:
    """One node of the scene: ``key`` (hashable), its primitives, initial pose (4, 4)."""
    key: object
    primitives: tuple
    pose: np.ndarray


def id_colors(ids) -> np.ndarray:
    """Per-vertex colours (n, 3) float32 of the 24-bit ids (n,) that a FLAT pass writes back
    exactly (8-bit channels: c / 255 rounds to c)."""
    i = np.asarray(ids, np.int64)
    if i.size and (i.min() <= 0 or i.max() >= 1 << 24):
        raise ValueError(f"ids must be 1 .. 2^24 - 1, got {i.min()} .. {i.max()}")
    c = np.stack([i & 255, (i >> 8) & 255, (i >> 16) & 255], axis=-1).astype(np.float32)
    return c / np.float32(255)


def decode_ids(color: np.ndarray) -> np.ndarray:
    """(h, w) uint32 ids of a FLAT pass over id-coloured nodes (0 = nothing)."""
    c = color[..., :3].astype(np.uint32)
    return c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16)


FLAGS = pyrender.RenderFlags.SKIP_CULL_FACES


class SceneRenderer:
    """All nodes of one sequence in one pyrender scene, drawn by the process's renderer."""

    def __init__(self, nodes, *, sky_color=(0.6, 0.75, 0.9), ambient: float = 0.35,
                 sun_direction=(0.4, 0.3, 0.85), sun_intensity: float = 3.0):
        self.renderer = offscreen_renderer()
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
        self.scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=sun_intensity), pose=sun)
        self.camera = pyrender.IntrinsicsCamera(1.0, 1.0, 0.0, 0.0, znear=0.1, zfar=100.0)
        self.camera_node = self.scene.add(self.camera, pose=np.eye(4))
        self._visible = None

    def _primitive(self, p: PrimitiveSpec) -> pyrender.Primitive:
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

    def _render(self, view: View, flags):
        self._set_view(view)
        _patch(self.renderer)
        inner = self.renderer._renderer
        inner._asdflow_window = view.window
        try:
            out = self.renderer.render(self.scene, flags=flags | FLAGS)
        finally:
            inner._asdflow_window = None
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
        inner = self.renderer._renderer
        inner._asdflow_depth_only = True
        try:
            out = self._render(view, pyrender.RenderFlags.FLAT)
        finally:
            inner._asdflow_depth_only = False
        depth = out[1] if isinstance(out, tuple) else out
        return np.ascontiguousarray(depth, np.float32)

    def ids(self, view: View) -> tuple[np.ndarray, np.ndarray]:
        """Unlit (FLAT) pass over id-coloured nodes: ids (h, w) uint32 (see
        :func:`decode_ids`, 0 = nothing) and the z-depth (h, w) float32 of the same pass."""
        sky = self.scene.bg_color.copy()
        self.scene.bg_color = np.array([0.0, 0.0, 0.0, 1.0])
        try:
            color, depth = self._render(view, pyrender.RenderFlags.FLAT)
        finally:
            self.scene.bg_color = sky
        return decode_ids(color), np.ascontiguousarray(depth, np.float32)

    def rgb(self, view: View) -> np.ndarray:
        """Lit, textured colour (h, w, 3) uint8 (no MSAA: each pixel shows its centre's surface)."""
        color, _ = self._render(view, pyrender.RenderFlags.NONE)
        return np.ascontiguousarray(color[..., :3], np.uint8)
