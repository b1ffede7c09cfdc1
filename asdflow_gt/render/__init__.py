"""The built-in synthetic renderer: scene description -> procedural town -> pyrender passes ->
an in-memory capture the core pipeline turns into samples.

``scene`` (the frozen, serialisable scene description), ``town`` (procedural scenes from a seed),
``textures`` and ``meshes`` (deterministic looks and geometry), ``backend`` (the only OpenGL code),
``capture`` (scene -> capture), ``consistency`` (flow vs renderings), ``sequence`` (end to end).
Importing this package does not import OpenGL; ``backend`` does, on first use.
"""
