"""The README's module table names every module and package of asdflow_gt, and only those."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_module_table_matches_the_tree():
    text = (ROOT / "README.md").read_text()
    table = text[text.index("| stage | module |"):text.index("### Design: one house")]
    named = set()
    for cell in re.findall(r"\| `([^`|]+)`( \([^|]*\))? \|$", table, re.M):
        top, subs = cell[0].rstrip("/"), cell[1]
        named.add(top)
        for sub in re.findall(r"`(\w+)`", subs):
            if (ROOT / "asdflow_gt" / top / f"{sub}.py").is_file():
                named.add(f"{top}/{sub}")
    pkg = ROOT / "asdflow_gt"
    tops = {p.name if p.is_dir() else p.name for p in pkg.iterdir()
            if (p.is_dir() and (p / "__init__.py").is_file()) or (p.suffix == ".py" and p.name not in ("demo.py",))}
    assert {t for t in tops} - named - {"__init__.py"} <= set(), sorted(set(tops) - named)
    for t in named:
        assert (pkg / t).is_dir() or (pkg / t).is_file() or (pkg / f"{t}.py").is_file(), f"README names {t}, absent"
    # every listed sub-package names all its modules
    for sub in ("capture", "flow", "io", "dataset", "render", "splits", "stats"):
        mods = {p.stem for p in (pkg / sub).glob("*.py") if p.stem != "__init__"}
        listed = {n.split("/")[1] for n in named if n.startswith(sub + "/")}
        assert mods <= listed, f"{sub}/: the README does not name {sorted(mods - listed)}"
