"""The built-in synthetic renderer: scene description -> procedural town -> pyrender passes ->
an in-memory capture the core pipeline turns into samples.

``scene`` (the frozen scene records) and ``scene_io`` (their files, dict form and hash), ``town``
(procedural scenes from a seed), ``textures`` and ``meshes`` (deterministic looks and geometry),
``backend`` (the renderer behind a small interface) and ``pyrender_patches`` (the only code that
touches pyrender's internals), ``capture`` (scene -> capture), ``consistency`` (flow vs
renderings), ``sequence`` (end to end), ``deferred`` (trimesh's package import deferred, for
processes that run only our code).

Importing this package, or any module of it, imports neither OpenGL nor pyrender: the first
renderer made (:func:`.backend.offscreen_renderer`) does, after choosing the platform.
"""
from .deferred import defer_trimesh_init

__all__ = ["defer_trimesh_init"]
