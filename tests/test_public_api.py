"""The public face: every name in asdflow_gt.__all__ resolves, lazily, to its module's object;
docs/api.md lists exactly those names and uses each; modules declare __all__."""
from __future__ import annotations

import ast
import importlib
import importlib.metadata
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import asdflow_gt

ROOT = Path(__file__).resolve().parents[1]
#: the scripts Blender's Python runs: they import one another by bare names, so they are read, not imported
INSIDE = "asdflow_gt.blender.inside."


def test_every_public_name_is_its_modules_object_and_says_what_it_is():
    names = [n for n in asdflow_gt.__all__ if n not in ("GENERATOR", "__version__")]
    assert len(names) == len(set(names)) >= 50
    for name in names:
        module = importlib.import_module(f"asdflow_gt.{asdflow_gt._PUBLIC[name]}")
        value = getattr(asdflow_gt, name)
        assert value is getattr(module, name), name
        assert name in module.__all__, f"{name} is public here but private in {module.__name__}"
        assert (getattr(value, "__doc__", None) or "").strip(), f"{name} has no docstring"
    from asdflow_gt import compute_sample, iter_samples
    from asdflow_gt.dataset import iter_samples as its
    from asdflow_gt.flow import compute_sample as cs
    assert compute_sample is cs and iter_samples is its
    assert asdflow_gt.__version__ == importlib.metadata.version("asdflow-gt")


def test_no_public_name_is_shadowed_by_a_module_of_the_same_name():
    """``from asdflow_gt import x`` gives the submodule ``asdflow_gt.x`` once that is imported,
    whatever the lazy table says: a public name must not be a module's name."""
    modules = {m.name for m in pkgutil.iter_modules(asdflow_gt.__path__)}
    assert "stratify" in modules
    assert not modules & set(asdflow_gt._PUBLIC)
    importlib.import_module("asdflow_gt.stratify")   # the case that once shadowed a public function
    for name in asdflow_gt._PUBLIC:
        assert not isinstance(getattr(asdflow_gt, name), type(sys)), name


def test_the_api_page_lists_exactly_the_public_names_and_uses_each():
    text = (ROOT / "docs" / "api.md").read_text()
    table = text[text.index("| job | names |"):]
    table = table[:table.index("\n\n")]
    listed = re.findall(r"`(\w+)`", table)
    public = sorted(n for n in asdflow_gt.__all__ if n not in ("GENERATOR", "__version__"))
    assert sorted(listed) == public
    code = "\n".join(re.findall(r"^```python\n(.*?)^```", text, re.M | re.S))
    used = {n.id for n in ast.walk(ast.parse(code)) if isinstance(n, ast.Name)}
    used |= {a.name for n in ast.walk(ast.parse(code)) if isinstance(n, ast.ImportFrom) and n.module == "asdflow_gt"
             for a in n.names}
    assert set(public) - used == set(), "api.md has no example of these"


def test_import_is_light():
    code = "import sys, asdflow_gt; print(sorted(m for m in ('cv2', 'OpenEXR', 'numpy', 'trimesh') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_every_module_declares_its_public_names():
    missing = []
    for m in pkgutil.walk_packages(asdflow_gt.__path__, "asdflow_gt."):
        if m.name.endswith(("__main__", ".demo")):
            continue
        if m.name.startswith(INSIDE) and not m.name.endswith(".shared"):
            continue                                     # read by the next test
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


def test_every_blender_script_declares_the_names_it_defines():
    folder = ROOT / "asdflow_gt" / "blender" / "inside"
    scripts = [p for p in sorted(folder.glob("*.py")) if p.name != "__init__.py"]
    assert {p.stem for p in scripts} >= {"main", "prepare", "passes", "checks"}
    for path in scripts:
        tree = ast.parse(path.read_text())
        defined = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        defined |= {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Name)}
        alls = [n.value for n in tree.body if isinstance(n, ast.Assign)
                and any(isinstance(t, ast.Name) and t.id == "__all__" for t in n.targets)]
        assert alls, f"{path.name} has no __all__"
        declared = set(ast.literal_eval(alls[0]))
        assert declared <= defined, f"{path.name}.__all__ lists {sorted(declared - defined)}, which it lacks"
