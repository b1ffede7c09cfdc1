"""The built-in capture sources' shared house: scene descriptions, the procedural town, the
geometry both renderers draw, and the pyrender renderer.

============  ==========================================================================================
``scene``     the frozen scene records (``asdflow-scene/1``), their files, dict form and hash, rig presets,
              the curved-street warp, mesh files: pure descriptions, nothing renders
``town``      the procedural town from a seed (streets, drives, textures): writes scenes
``shapes``    triangle meshes of scene shapes (primitives, vehicles, people, trees, mesh files)
``nodes``     scene -> geometry (nodes, plane ids, articulated pieces): the one place both renderers
              (``gl`` and :mod:`asdflow_gt.blender`) take what they draw from
``finish``    fog and the optional camera model, applied to either renderer's RGB frames
``gl``        the pyrender capture source: OpenGL backend, its pyrender patches, the passes
``consistency``  proof that the flow matches the rendered frames
``sequence``  one rendered sequence end to end (scene -> capture -> samples, report, pictures)
============  ==========================================================================================

Importing this package, or any module of it, imports neither OpenGL nor pyrender: the first
renderer made (:func:`.gl.backend.offscreen_renderer`) does, after choosing the platform.
"""
from .gl.deferred import defer_trimesh_init

__all__ = ["defer_trimesh_init"]
