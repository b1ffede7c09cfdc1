"""The optional parts of the package and the extras that install them.

The core install renders captures and writes, reads and checks samples. What only some users
need is an extra of the package: plotting (``[plots]``: matplotlib, for ``stats`` and
``realism``), split regeneration on a cluster (``[dask]``: dask.distributed, for
``build-split --scheduler/--cluster``), torch (``[torch]``, for
:func:`asdflow_gt.dataset.collate_pairs`) and pycocotools (``[segm]``, for the ``kins`` export and
``evaluate --task amodal-segm``). Those modules are imported only where they are used,
through :func:`require`, so that a missing one is one line saying which extra to install.
"""
from __future__ import annotations

import importlib

from .errors import InputError

#: top-level module -> (the extra that installs it, what it is needed for)
EXTRAS = {
    "matplotlib": ("plots", "plots"),
    "dask": ("dask", "building a split on a dask.distributed cluster"),
    "distributed": ("dask", "building a split on a dask.distributed cluster"),
    "torch": ("torch", "torch batches (collate_pairs)"),
    "pycocotools": ("segm", "amodal instance segmentation (export --format kins, evaluate --task amodal-segm)"),
}


def require(module: str):
    """``importlib.import_module(module)``; when its package is not installed, an
    :class:`~asdflow_gt.errors.InputError` naming the extra that installs it
    (``pip install 'asdflow-gt[plots]'``)."""
    top = module.split(".")[0]
    if top not in EXTRAS:
        raise ValueError(f"{module!r} is not a module of an extra ({', '.join(sorted(EXTRAS))})")
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        missing = (exc.name or "").split(".")[0]
        if EXTRAS.get(missing, (None,))[0] != EXTRAS[top][0]:
            raise                                        # something else is missing: not ours to hide
        extra, purpose = EXTRAS[top]
        raise InputError(f"{missing} is not installed (needed for {purpose}): "
                         f"pip install 'asdflow-gt[{extra}]'") from None


__all__ = ["EXTRAS", "require"]
