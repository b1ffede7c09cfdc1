"""The README's module table names every module and package of asdflow_gt (sub-packages of
sub-packages too), and only those; the command line's modules are its commands."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "asdflow_gt"
#: a package whose modules the table does not list one by one: one module per command
BY_COMMAND = "cli"


def table_of(text: str) -> str:
    return text[text.index("| stage | module |"):text.index("### Design: one house")]


def named_in(table: str) -> tuple[set[str], set[str]]:
    """(modules, packages) a module table names, as paths relative to the package: a row's last
    cell is ``file.py``, or ``pkg/`` or ``pkg/sub/`` with its modules in brackets."""
    modules, packages = set(), set()
    for cell, subs in re.findall(r"\| `([^`|]+)`(?: \(([^|]*)\))? \|$", table, re.M):
        if cell.endswith("/"):
            packages.add(cell.rstrip("/"))
            for sub in re.findall(r"`(\w+)`", subs or ""):
                modules.add(f"{cell}{sub}.py")
        else:
            modules.add(cell)
    return modules, packages


def tree_of(pkg: Path) -> tuple[set[str], set[str]]:
    """(modules, packages) of the source tree, relative to ``pkg`` (a sub-package's ``__init__``
    and ``__main__`` are the package's own; the top one's ``__init__`` is the public face)."""
    modules = {p.relative_to(pkg).as_posix() for p in pkg.rglob("*.py")
               if p.name not in ("__init__.py", "__main__.py") or p == pkg / "__init__.py"}
    packages = {p.parent.relative_to(pkg).as_posix() for p in pkg.rglob("__init__.py") if p.parent != pkg}
    return modules, packages


def problems(table: str, pkg: Path) -> list[str]:
    named_mods, named_pkgs = named_in(table)
    mods, pkgs = tree_of(pkg)
    out = [f"the table does not name package {p}/" for p in sorted(pkgs - named_pkgs)]
    out += [f"the table names {p}/, which does not exist" for p in sorted(named_pkgs - pkgs)]
    listed = {m for m in mods if not m.startswith(BY_COMMAND + "/")}
    out += [f"the table does not name {m}" for m in sorted(listed - named_mods)]
    out += [f"the table names {m}, which does not exist" for m in sorted(named_mods - mods)]
    return out


def test_module_table_matches_the_tree():
    assert problems(table_of((ROOT / "README.md").read_text()), PKG) == []


def test_the_check_finds_a_missing_module_a_missing_package_and_a_ghost(tmp_path):
    pkg = tmp_path / "p"
    for f in ("__init__.py", "a.py", "sub/__init__.py", "sub/b.py", "sub/deep/__init__.py", "sub/deep/c.py"):
        (pkg / f).parent.mkdir(parents=True, exist_ok=True)
        (pkg / f).write_text("")
    good = "| w | `__init__.py` |\n| x | `a.py` |\n| y | `sub/` (`b`) |\n| z | `sub/deep/` (`c`) |\n"
    assert problems(good, pkg) == []
    assert problems(good.replace("(`c`)", "(`c`, `d`)"), pkg) == ["the table names sub/deep/d.py, which does not exist"]
    assert problems(good.replace("| z | `sub/deep/` (`c`) |\n", ""), pkg) == [
        "the table does not name package sub/deep/", "the table does not name sub/deep/c.py"]


def test_the_command_line_modules_are_its_commands():
    import click

    from asdflow_gt.cli import cli
    commands = set(cli.list_commands(click.Context(cli)))
    assert {"from-capture", "verify", "export"} <= commands
    modules = {p.stem.replace("_", "-") for p in (PKG / BY_COMMAND).glob("*.py")
               if p.stem not in ("__init__", "__main__", "progress")}
    assert modules == commands
