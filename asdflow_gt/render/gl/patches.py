"""Every change this project makes to pyrender, in one place, written for pyrender 0.1.45 only.

pyrender's offscreen ``Renderer`` (``pyrender.renderer.Renderer``, the ``_renderer`` of an
``OffscreenRenderer``) is patched per instance: six of its private methods are replaced on the
instance, the class stays stock. Each replacement keeps the stock signature:

``_configure_main_framebuffer()``
    the same framebuffers with 0 samples (MSAA off): every pixel shows the surface through its
    centre, ids never blend;
``_configure_forward_pass_viewport(flags)``
    stock, then a scissor limiting rasterisation and the clear to the pass's window (no window:
    scissor off, stock behaviour);
``_read_main_framebuffer(scene, flags)``
    reads only the window, straight from the single-sampled buffer (no blit); depth linearised in
    float64, then stored as float32;
``_update_context(scene, flags)``
    stock, skipped while its inputs (the scene's mesh and light sets, the shadow flags) equal those
    of its last run;
``_sorted_mesh_nodes(scene)``
    the stock draw order over the visible nodes only;
``_get_light_cam_matrices(scene, light_node, flags)``
    stock, unless the pass names a ``shadow_box``: then a directional light's shadow map covers
    that box (a square of ``half`` metres about ``centre``, seen along the light) instead of the
    whole scene (stock: the scene's bounding-box diagonal, 2 km for the town: a metre per texel,
    no car would cast a visible shadow).

Besides, the renderer's shader cache (``_program_cache``, a ``ShaderProgramCache``) gets one
instance patch (:func:`flat_id_colours`): the FLAT shaders (``flat.vert`` / ``flat.frag``, the id
and depth passes) read their vertex colour as a ``flat`` varying, the provoking vertex's, instead
of interpolating it. Every vertex of a triangle carries the same id colour, so this is what
interpolation means to give, but interpolation over a triangle seen edge-on (a car roof at the
camera's height, far away) came back off by an id step (seen: one pixel of a car decoded as
another car's plane).

``tests/test_render_patches.py`` compares each replacement with the stock method: the same pixels
(the framebuffer: the same GL calls with 0 samples instead of 4, and stock's pixels wherever MSAA
cannot matter; the read-back: the same colour, depth to float32 rounding, as stock linearises in
float32).

**Guard.** :func:`check_pyrender` refuses (``RuntimeError`` naming every difference) any pyrender
other than 0.1.45, or one whose ``Renderer`` lacks a method patched or called here or gives it
other parameters. The replacements copy stock code, so a silently different pyrender could draw
different pixels.

**State.** All state the replacements share lives in one :class:`RendererPatches` object per
renderer: :attr:`RendererPatches.current` (the :class:`PassState` of the pass being drawn: window,
depth only) and the inputs of the last context update. Nothing of ours is stored on pyrender's
object but the replacement methods themselves (bound to that object).

**Global effects** happen only in :func:`import_pyrender`, called when the first renderer is made
(never at import time): ``PYOPENGL_PLATFORM`` is set to ``egl`` unless it is set (PyOpenGL reads
it once, when OpenGL is first imported, so this must come first), numpy >= 2 gets back the alias
``np.infty`` that pyrender 0.1.45 uses (``Mesh.bounds``), then pyrender is imported and checked.
"""
from __future__ import annotations

import functools
import inspect
import logging
import os
import sys
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_PLATFORM", "FLAT_SHADER_EDITS", "PATCHED_METHODS", "flat_id_colours", "PYRENDER_VERSION", "PassState", "RendererPatches",
           "check_pyrender", "import_pyrender", "opengl_platform"]

#: the pyrender these patches are written for (``pyrender==0.1.45`` in pyproject.toml)
PYRENDER_VERSION = "0.1.45"
#: ``PYOPENGL_PLATFORM`` when the environment does not choose one
DEFAULT_PLATFORM = "egl"

#: stock ``Renderer`` method -> its parameters, for every method replaced here ...
PATCHED_METHODS = {
    "_configure_main_framebuffer": ("self",),
    "_configure_forward_pass_viewport": ("self", "flags"),
    "_read_main_framebuffer": ("self", "scene", "flags"),
    "_update_context": ("self", "scene", "flags"),
    "_sorted_mesh_nodes": ("self", "scene"),
    "_get_light_cam_matrices": ("self", "scene", "light_node", "flags"),
}
#: ... and for the stock methods the replacements call
_CALLED_METHODS = {"_delete_main_framebuffer": ("self",)}
#: instance attributes of a stock ``Renderer`` the replacements read or write
_RENDERER_ATTRIBUTES = ("viewport_width", "viewport_height", "_main_fb", "_main_cb", "_main_db", "_main_fb_ms",
                        "_main_cb_ms", "_main_db_ms", "_main_fb_dims")


def opengl_platform() -> str:
    """The PyOpenGL platform in use (or to be used): ``PYOPENGL_PLATFORM``, ``egl`` by default."""
    return os.environ.get("PYOPENGL_PLATFORM", DEFAULT_PLATFORM)


def check_pyrender(pyrender) -> None:
    """Raise ``RuntimeError`` naming every way the ``pyrender`` module differs from the one the
    patches are written for: its version, and each patched or called ``Renderer`` method that is
    missing or takes other parameters."""
    problems = []
    version = getattr(pyrender, "__version__", None)
    if version != PYRENDER_VERSION:
        problems.append(f"pyrender {version} is installed, the patches need pyrender=={PYRENDER_VERSION}")
    renderer = getattr(getattr(pyrender, "renderer", None), "Renderer", None)
    if renderer is None:
        problems.append("pyrender.renderer.Renderer is missing")
    else:
        for name, expected in {**PATCHED_METHODS, **_CALLED_METHODS}.items():
            method = getattr(renderer, name, None)
            if not callable(method):
                problems.append(f"Renderer.{name} is missing")
                continue
            params = tuple(inspect.signature(method).parameters)
            if params != expected:
                problems.append(f"Renderer.{name} takes ({', '.join(params)}), expected ({', '.join(expected)})")
    if problems:
        raise RuntimeError("pyrender differs from the one asdflow_gt.render.gl.patches is written for: "
                           + "; ".join(problems) + f" (install pyrender=={PYRENDER_VERSION})")


@functools.cache
def import_pyrender():
    """Apply the global effects the renderer needs (see the module doc), import pyrender, check it
    (:func:`check_pyrender`) and return the module. Called when a renderer is made; once per process."""
    if "PYOPENGL_PLATFORM" not in os.environ and "OpenGL" in sys.modules:
        log.warning("OpenGL was imported before PYOPENGL_PLATFORM was set; PyOpenGL may not use %s",
                    DEFAULT_PLATFORM)
    os.environ.setdefault("PYOPENGL_PLATFORM", DEFAULT_PLATFORM)
    if not hasattr(np, "infty"):       # pyrender 0.1.45 uses np.infty (removed in numpy 2)
        np.infty = np.inf
    import pyrender
    check_pyrender(pyrender)
    return pyrender


#: shader file -> (stock text, replacement): the colour varying of the FLAT shaders made ``flat``
FLAT_SHADER_EDITS = {"flat.vert": ("out vec4 color_multiplier;", "flat out vec4 color_multiplier;"),
                     "flat.frag": ("in vec4 color_multiplier;", "flat in vec4 color_multiplier;")}


def _flat_source(name: str, text: str) -> str:
    old, new = FLAT_SHADER_EDITS[name]
    if text.count(old) != 1:
        raise RuntimeError(f"pyrender's shader {name} does not declare {old!r} once: it is not the "
                           f"pyrender=={PYRENDER_VERSION} the patches are written for")
    return text.replace(old, new)


def flat_id_colours(program_cache) -> None:
    """Patch pyrender's ``ShaderProgramCache`` instance (see the module doc): the programs it
    returns for ``flat.vert`` + ``flat.frag`` load their sources with the colour varying ``flat``.
    Idempotent; other programs are untouched."""
    if getattr(program_cache.get_program, "_asdflow_flat", False):
        return
    stock = program_cache.get_program

    def get_program(vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        program = stock(vertex_shader, fragment_shader, geometry_shader, defines)
        names = (os.path.basename(vertex_shader), os.path.basename(fragment_shader))
        if names == ("flat.vert", "flat.frag") and "_load" not in program.__dict__:
            load = program._load

            def flat_load(path):
                return _flat_source(os.path.basename(path), load(path))
            program._load = flat_load
        return program
    get_program._asdflow_flat = True
    program_cache.get_program = get_program


@dataclass(frozen=True)
class PassState:
    """What the replacements need to know about the pass being drawn.

    ``window``: (x0, y0, w, h) pixels of the full image to rasterise and read back, None = the
    whole image. ``depth_only``: read back depth only, whatever the flags (a FLAT pass drawn for
    its depth: see :meth:`.backend.SceneRenderer.depth`). ``shadow_box``: ``((x, y, z), half)``,
    the world region a directional light's shadow map covers (None: stock, the whole scene)."""
    window: tuple[int, int, int, int] | None = None
    depth_only: bool = False
    shadow_box: tuple | None = None       # ((x, y, z) centre, half size m): directional shadow map extent


class RendererPatches:
    """The patches of one pyrender ``Renderer`` and all the state they share.

    :meth:`install` replaces the methods of :data:`PATCHED_METHODS` on ``renderer`` (checking that
    it has the attributes the replacements use), :meth:`uninstall` brings the stock ones back,
    :meth:`stock` does so for the duration of a ``with`` block (comparisons with stock pyrender).
    ``platform``: the GL context of the ``OffscreenRenderer`` holding ``renderer``, made current to
    switch the scissor off when the viewport setup turns stock (None: never touched here).
    Each pass is drawn inside :meth:`pass_state`, which sets :attr:`current` and resets it after.
    """

    def __init__(self, renderer, platform=None):
        missing = [a for a in _RENDERER_ATTRIBUTES if not hasattr(renderer, a)]
        if missing:
            raise RuntimeError(f"pyrender's Renderer has no attribute(s) {', '.join(missing)}: it is not the "
                               f"pyrender=={PYRENDER_VERSION} the patches are written for")
        self.renderer = renderer
        self._platform = platform          # the OffscreenRenderer's GL context (None: no GL calls here)
        #: the pass being drawn (reset to ``PassState()`` after each)
        self.current = PassState()
        self._context_inputs = None        # see _context_key
        self._replacements = {
            "_configure_main_framebuffer": self._single_sample_framebuffer,
            "_configure_forward_pass_viewport": self._forward_viewport_with_scissor,
            "_read_main_framebuffer": self._read_window,
            "_update_context": self._update_context_when_changed,
            "_sorted_mesh_nodes": self._sorted_visible_mesh_nodes,
            "_get_light_cam_matrices": self._light_matrices_in_box,
        }

    # -- installing -----------------------------------------------------------------------------
    @property
    def installed(self) -> frozenset:
        """Names of the stock methods replaced right now."""
        return frozenset(n for n, fn in self._replacements.items() if self.renderer.__dict__.get(n) == fn)

    def install(self, names=tuple(PATCHED_METHODS)) -> None:
        for name in names:
            setattr(self.renderer, name, self._replacements[name])
        self._changed(names)

    def uninstall(self, names=tuple(PATCHED_METHODS)) -> None:
        for name in names:
            self.renderer.__dict__.pop(name, None)
        self._changed(names)

    @contextmanager
    def stock(self, *names):
        """Stock pyrender's ``names`` (default: all) inside the block, the replacements again after."""
        names = names or tuple(PATCHED_METHODS)
        was = self.installed & set(names)
        self.uninstall(names)
        try:
            yield self
        finally:
            self.install(tuple(n for n in names if n in was))

    def _changed(self, names) -> None:
        if "_configure_main_framebuffer" in names:
            # the framebuffer was made by the other method (0 or 4 samples): forget its size, so
            # that the next pass (its GL context current) deletes and rebuilds it, stock or patched
            self.renderer._main_fb_dims = (None, None)
        if "_update_context" in names:
            self._context_inputs = None
        if "_configure_forward_pass_viewport" in names and self._platform is not None:
            # stock pyrender never touches the scissor: leave it off, as a full-frame pass does
            from OpenGL import GL
            self._platform.make_current()
            try:
                GL.glDisable(GL.GL_SCISSOR_TEST)
            finally:
                self._platform.make_uncurrent()

    @contextmanager
    def pass_state(self, *, window=None, depth_only: bool = False, shadow_box=None):
        """Draw one pass (``renderer.render``) inside the block with this :class:`PassState`."""
        self.current = PassState(None if window is None else tuple(int(v) for v in window), bool(depth_only),
                                 shadow_box)
        try:
            yield self.current
        finally:
            self.current = PassState()

    # -- the replacements (stock signatures, bound to this object) ---------------------------------
    def _single_sample_framebuffer(self) -> None:
        """Stock ``_configure_main_framebuffer`` with 0 samples (MSAA off)."""
        from OpenGL import GL
        r = self.renderer
        dims = (r.viewport_width, r.viewport_height)
        if r._main_fb is not None and dims != r._main_fb_dims:
            r._delete_main_framebuffer()
        if r._main_fb is not None:
            return
        w, h = dims
        r._main_cb, r._main_db = GL.glGenRenderbuffers(2)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, r._main_cb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, r._main_db)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, w, h)
        r._main_fb = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, r._main_fb)
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, r._main_cb)
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, r._main_db)
        # the "multisample" target pyrender draws into and blits from: 0 samples = a plain buffer
        r._main_cb_ms, r._main_db_ms = GL.glGenRenderbuffers(2)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, r._main_cb_ms)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, 0, GL.GL_RGBA, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, r._main_db_ms)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, 0, GL.GL_DEPTH_COMPONENT24, w, h)
        r._main_fb_ms = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, r._main_fb_ms)
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER,
                                     r._main_cb_ms)
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER,
                                     r._main_db_ms)
        r._main_fb_dims = dims

    def _forward_viewport_with_scissor(self, flags) -> None:
        """Stock forward-pass viewport setup, then the scissor of the current window (if any)."""
        from OpenGL import GL
        r = self.renderer
        type(r)._configure_forward_pass_viewport(r, flags)
        win = self.current.window
        if win is None:
            GL.glDisable(GL.GL_SCISSOR_TEST)
            return
        x0, y0, w, h = win
        GL.glEnable(GL.GL_SCISSOR_TEST)
        GL.glScissor(int(x0), int(r.viewport_height - y0 - h), int(w), int(h))

    def _read_window(self, scene, flags):
        """Stock framebuffer read-back, limited to the current window; depth linearised in float64.

        Returns depth (h, w) float32 metres (0 = nothing) for DEPTH_ONLY passes or with
        ``current.depth_only``, else (color (h, w, 3) uint8, depth)."""
        from OpenGL import GL
        from pyrender.constants import RenderFlags
        W, H = self.renderer._main_fb_dims
        x0, y0, w, h = self.current.window or (0, 0, W, H)
        gl_y = H - y0 - h
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self.renderer._main_fb_ms)   # single-sampled: read directly
        raw = GL.glReadPixels(x0, gl_y, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT)
        d = np.flip(np.frombuffer(raw, dtype=np.float32).reshape(h, w), axis=0).astype(np.float64)
        cam = scene.main_camera_node.camera
        n, f = float(cam.znear), float(cam.zfar)
        hit = d < 1.0
        ndc = 2.0 * d - 1.0
        depth = np.where(hit, 2.0 * n * f / np.where(hit, f + n - ndc * (f - n), 1.0), 0.0).astype(np.float32)
        if flags & RenderFlags.DEPTH_ONLY or self.current.depth_only:
            return depth
        raw = GL.glReadPixels(x0, gl_y, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
        color = np.flip(np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3), axis=0)
        return np.ascontiguousarray(color), depth

    def _light_matrices_in_box(self, scene, light_node, flags):
        """Stock ``_get_light_cam_matrices`` (view V, projection P of the light's shadow camera),
        or, for a directional light while the pass has a ``shadow_box``, an orthographic camera of
        half-width ``half`` looking along the light at the box centre from ``4 half`` away (depth
        range 0.1 .. 8 half)."""
        from pyrender import DirectionalLight, OrthographicCamera
        box = self.current.shadow_box
        if box is None or not isinstance(light_node.light, DirectionalLight):
            return type(self.renderer)._get_light_cam_matrices(self.renderer, scene, light_node, flags)
        centre, half = np.asarray(box[0], np.float64), float(box[1])
        pose = scene.get_pose(light_node).copy()
        direction = -pose[:3, 2]
        pose[:3, 3] = centre - direction * 4.0 * half
        camera = OrthographicCamera(xmag=half, ymag=half, znear=0.1, zfar=8.0 * half)
        return np.linalg.inv(pose), camera.get_projection_matrix()

    @staticmethod
    def _context_key(scene, flags) -> tuple:
        """Everything stock ``_update_context`` reads: the scene's set of meshes (it uploads new
        ones and their textures, deletes those gone), its set of lights and the shadow flags
        (shadow textures). It also walks the material textures of every primitive of every mesh,
        on every pass: that walk is what the skip saves, so a mesh's primitives and materials
        must not change once it is in a scene (:class:`.backend.SceneRenderer` builds each mesh
        once; stock pyrender, too, never re-uploads an edited primitive)."""
        from pyrender.constants import RenderFlags
        return frozenset(scene.meshes), frozenset(scene.lights), int(flags) & int(RenderFlags.SHADOWS_ALL)

    def _update_context_when_changed(self, scene, flags) -> None:
        """Stock ``_update_context``, skipped while :meth:`_context_key` equals that of its last run
        (then the stock version would find nothing to add or delete)."""
        key = self._context_key(scene, flags)
        if key == self._context_inputs:
            return
        r = self.renderer
        type(r)._update_context(r, scene, flags)
        self._context_inputs = key

    def _sorted_visible_mesh_nodes(self, scene):
        """Stock draw order (solid then transparent, far to near) over the visible nodes only.
        Python's sort is stable, so the visible nodes keep exactly the order the stock function
        gives them among all nodes (and stock ``_forward_pass`` skips hidden ones): the same
        draws, the same pixels, without sorting hidden nodes."""
        cam_loc = scene.get_pose(scene.main_camera_node)[:3, 3]
        solid, trans = [], []
        for node in scene.mesh_nodes:
            if node.mesh.is_visible:
                (trans if node.mesh.is_transparent else solid).append(node)
        key = lambda n: -np.linalg.norm(scene.get_pose(n)[:3, 3] - cam_loc)
        trans.sort(key=key)
        solid.sort(key=key)
        return solid + trans
