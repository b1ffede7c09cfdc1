"""The pyrender capture source: the OpenGL backend and the passes it renders.

:mod:`.capture` renders every pass of a scene (ids and depth, RGB, the empty scene, each
participant alone in its box) into an in-memory capture (:func:`.capture.render_capture`);
:mod:`.backend` is the renderer behind a small interface (nodes in, depth / id / colour passes
out); :mod:`.patches` is the only code that touches pyrender's internals; :mod:`.deferred`
defers trimesh's package import for processes that run only our code. Importing this package
imports neither OpenGL nor pyrender.
"""

__all__: list[str] = []
