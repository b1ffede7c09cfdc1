"""The package's import structure: no import cycle between modules, counting imports inside
functions (only those under ``if TYPE_CHECKING:`` are exempt), and no module imports a private
name of another package: one that starts with ``_``, or one its module leaves out of ``__all__``.

The graph is read from the source with :mod:`ast`, so a deferred import that hides a cycle from
Python's import machinery is still an edge here. The scripts of ``blender/inside/`` (run by
Blender's Python with their folder on ``sys.path``) import one another by bare names; those count
as the modules of that folder.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "asdflow_gt"
INSIDE = ROOT / "blender" / "inside"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def package_of(name: str) -> str:
    """The package a module belongs to (a package's ``__init__`` belongs to itself)."""
    return name if is_package(name) else name.rpartition(".")[0]


def under_type_checking(node: ast.AST, parents: dict) -> bool:
    while node in parents:
        node = parents[node]
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else test.attr if isinstance(test, ast.Attribute) else ""
            if name == "TYPE_CHECKING":
                return True
    return False


def resolve(importer: str, module: str | None, level: int) -> str | None:
    """The absolute name of ``from <level dots><module> import ...`` in ``importer``."""
    if level == 0:
        if importer.startswith("asdflow_gt.blender.inside.") and module and f"asdflow_gt.blender.inside.{module}" in MODULES:
            return f"asdflow_gt.blender.inside.{module}"          # a script's sibling, by bare name
        return module
    base = package_of(importer).split(".")
    base = base[:len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def imports(name: str):
    """(imported module, [names], line) of every import in module ``name`` that reaches a module of
    the package, except those under ``TYPE_CHECKING``."""
    tree = ast.parse(MODULES[name].read_text(), str(MODULES[name]))
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    for node in ast.walk(tree):
        if under_type_checking(node, parents):
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = resolve(name, alias.name, 0)
                if target in MODULES:
                    yield target, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            target = resolve(name, node.module, node.level)
            if target is None:
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in MODULES:                      # from package import submodule
                    yield sub, [], node.lineno
                elif target in MODULES:
                    yield target, [alias.name], node.lineno


def graph() -> dict[str, set[str]]:
    return {name: {t for t, _, _ in imports(name) if t != name} for name in MODULES}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_the_reader_sees_every_module_and_its_imports():
    # the graph is only as good as its parsing: the big modules must be there, with edges we know
    edges = graph()
    assert len(MODULES) > 100
    assert "asdflow_gt.render.gl.capture" in edges["asdflow_gt.render.gl.backend"] or \
        "asdflow_gt.render.gl.backend" in edges["asdflow_gt.render.gl.capture"]
    assert "asdflow_gt.blender.inside.checks" in edges["asdflow_gt.blender.inside.prepare"]   # bare-name script import
    assert "asdflow_gt.render.nodes" in edges["asdflow_gt.blender.town"]


def test_the_cycle_finder_finds_a_cycle_through_a_function_level_import(tmp_path):
    src = {"a": "def f():\n    from .b import x\n", "b": "from .c import y\nx = 1\n", "c": "from . import a\ny = 2\n",
           "d": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import f\n"}
    edges = {}
    for mod, text in src.items():
        tree = ast.parse(text)
        parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
        edges[mod] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and not under_type_checking(node, parents):
                edges[mod] |= {node.module} if node.module else {a.name for a in node.names}
    assert cycles(edges) == [["a", "b", "c"]]          # d's import is exempt


def test_no_import_cycle_between_modules():
    found = cycles(graph())
    assert found == [], "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def declared_all(source: str) -> set | None:
    """The names a module's ``__all__`` lists (None: it has none, or not a literal one)."""
    for node in ast.parse(source).body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets) and node.value is not None:
            try:
                return set(ast.literal_eval(node.value))
            except ValueError:
                return None
    return None


def private_imports(importer: str, target: str, names: list, target_all: set | None) -> list[str]:
    """The names of ``names`` that ``importer`` may not take from ``target``: those of another
    package that start with ``_`` or that ``target``'s ``__all__`` leaves out."""
    if package_of(target) == package_of(importer):
        return []
    return [n for n in names if not n.startswith("__") and
            (n.startswith("_") or (target_all is not None and n not in target_all))]


def test_the_private_name_rule_catches_both_kinds():
    assert private_imports("asdflow_gt.blender.town", "asdflow_gt.render.nodes", ["_item", "scene_nodes", "hidden"],
                           {"scene_nodes"}) == ["_item", "hidden"]
    assert private_imports("asdflow_gt.render.gl.capture", "asdflow_gt.render.gl.backend", ["_x"], set()) == []  # same package
    assert declared_all("x = 1\n__all__ = ['a', 'b']\n") == {"a", "b"} and declared_all("x = 1\n") is None


def test_no_module_imports_a_private_name_of_another_package():
    alls = {name: declared_all(path.read_text()) for name, path in MODULES.items()}
    bad = []
    for name in MODULES:
        for target, names, line in imports(name):
            for n in private_imports(name, target, names, alls[target]):
                bad.append(f"{MODULES[name].relative_to(ROOT.parent)}:{line} imports {n} from {target}")
    assert bad == []


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n.startswith("asdflow_gt.blender.inside.")
                                        and not n.endswith("inside")))
def test_blender_scripts_are_short_enough_to_read_at_once(name):
    lines = MODULES[name].read_text().splitlines()
    assert len(lines) <= 300, f"{name}: {len(lines)} lines"
    tree = ast.parse("\n".join(lines))
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef):
            assert node.end_lineno - node.lineno < 80, f"{name}.{node.name}: {node.end_lineno - node.lineno} lines"
