"""What some tests need beside the package (Blender's environment, the external KITTI data): a
test without it skips with the reason, except under CI (``CI`` set), where it fails, since CI
installs both (``make test``) and must not pass by skipping."""
from __future__ import annotations

import os
from pathlib import Path

import pytest


def missing(message: str, *, module: bool = False):
    """Fail under CI, else skip (a whole module with ``module=True``, called at import)."""
    if os.environ.get("CI"):
        pytest.fail(f"CI needs it: {message}", pytrace=False)
    pytest.skip(message, allow_module_level=module)


def require_blender(*, module: bool = False) -> Path:
    """The Python that has ``bpy`` (see :func:`asdflow_gt.blender.runner.blender_python`)."""
    from asdflow_gt.blender.runner import blender_python
    from asdflow_gt.errors import InputError
    try:
        return blender_python()
    except InputError as exc:
        missing(str(exc), module=module)


def require_dir(path: Path, what: str) -> Path:
    """``path``, a folder ``what`` needs (external data beside the repository)."""
    if not path.is_dir():
        missing(f"{what} needs {path}, which is absent")
    return path
