"""The public face: every name in asdflow_gt.__all__ resolves, lazily; modules declare __all__."""
from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys

import asdflow_gt


def test_every_public_name_resolves():
    for name in asdflow_gt.__all__:
        assert getattr(asdflow_gt, name) is not None, name
    from asdflow_gt import compute_sample, iter_samples, read_sample
    from asdflow_gt.flow import compute_sample as cs
    assert compute_sample is cs and callable(iter_samples) and callable(read_sample)


def test_import_is_light():
    code = "import sys, asdflow_gt; print(sorted(m for m in ('cv2', 'OpenEXR', 'numpy', 'trimesh') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_every_module_declares_its_public_names():
    missing = []
    for m in pkgutil.walk_packages(asdflow_gt.__path__, "asdflow_gt."):
        if m.name.endswith(("__main__", ".demo")):
            continue
        mod = importlib.import_module(m.name)
        if not hasattr(mod, "__all__"):
            missing.append(m.name)
            continue
        for name in mod.__all__:
            assert hasattr(mod, name), f"{m.name}.__all__ lists {name}, which it lacks"
    assert missing == [], f"modules without __all__: {missing}"


def test_doctests_of_the_core():
    import doctest

    import asdflow_gt.stratify
    result = doctest.testmod(asdflow_gt.stratify)
    assert result.attempted > 0 and result.failed == 0
