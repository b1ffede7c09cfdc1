"""trimesh with its package ``__init__`` deferred until the package is used, for our own processes.

pyrender imports the trimesh *package* at import time but, for what we render, uses only its
``trimesh.transformations`` module (node poses); the renderer's own primitives come from
``meshes``. trimesh's ``__init__`` imports every trimesh module and, through them,
scipy.spatial, scipy.sparse and more: about 0.35 s at the start of every rendering process, half
of a split worker's start-up, for code we never call.

:func:`defer_trimesh_init` registers ``trimesh`` as a :class:`DeferredPackage`: the real package
(its ``__path__``, ``__spec__``, ``__file__``) with its ``__init__`` not yet run: a submodule
import such as ``import trimesh.transformations`` loads that module (and the three small modules
it needs) alone. The first access to a name of the package (``trimesh.Trimesh``,
``trimesh.load``, ``trimesh.bounds``, ``trimesh.__version__``) runs the real ``__init__`` in the
same module object, so from then on the package is exactly the one ``import trimesh`` would have
given. This is :class:`importlib.util.LazyLoader`'s mechanism (a
module subclass set as ``__class__``) made to work for a package: LazyLoader runs the module on
*any* attribute access, and importing a submodule reads the package's ``__path__``.

Only processes that run nothing but our code defer: the ``asdflow-gt`` command and the workers of
``build-split``. One thing differs while deferred: ``import trimesh.<module>`` of a module other
than those four, before any use of the package, would import that module without the package's
``__init__`` and can fail on trimesh's circular imports; ``import trimesh`` followed by
``trimesh.<module>`` always works. Library imports of :mod:`asdflow_gt` never defer.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
import types

__all__ = ["DeferredPackage", "defer_trimesh_init", "run_deferred_init"]


class DeferredPackage(types.ModuleType):
    """A package whose ``__init__`` runs on the first access to a name it has not defined yet."""

    def __getattr__(self, name: str):
        if self.__dict__.get("_deferred_running") or name.startswith("__") and name not in ("__version__", "__all__"):
            raise AttributeError(name)
        run_deferred_init(self)
        try:
            return getattr(self, name)
        except AttributeError:
            if importlib.util.find_spec(f"{self.__name__}.{name}") is None:
                raise
            return importlib.import_module(f"{self.__name__}.{name}")


def run_deferred_init(module: DeferredPackage) -> None:
    """Run the package's real ``__init__`` in ``module`` (once), then make it a plain module."""
    if not isinstance(module, DeferredPackage):
        return
    d = module.__dict__
    d["_deferred_running"] = True
    try:
        module.__spec__.loader.exec_module(module)
    finally:
        del d["_deferred_running"]
    module.__class__ = types.ModuleType


def defer_trimesh_init() -> None:
    """Register ``trimesh`` with its ``__init__`` deferred (see the module doc), unless trimesh is
    already imported or not installed. Imports nothing itself."""
    if "trimesh" in sys.modules:
        return
    spec = importlib.util.find_spec("trimesh")
    if spec is None or spec.submodule_search_locations is None:
        return
    module = importlib.util.module_from_spec(spec)
    module.__class__ = DeferredPackage
    sys.modules["trimesh"] = module
