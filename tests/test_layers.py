"""Arrows point one way: a room imports only rooms below it (DESIGN.md, "The rooms").

Read from the source with ``ast`` (every ``import``, at the top of a module or inside a
function), so a lazy import inside a function counts like any other.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# package -> prefixes of the project's own modules it must never import
FORBIDDEN = {
    "core": ("studio", "robot", "discoforcing"),
    "core/timebase.py": ("core.",),
    "core/motion": ("core.audio", "core.data", "core.model", "core.sampling", "core.train", "core.eval",
                    "core.engine", "core.generate", "core.bench"),
    "core/data": ("core.model", "core.sampling", "core.train", "core.eval", "core.engine", "core.generate",
                  "core.bench"),
    "robot": ("studio", "discoforcing"),
}


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in ``path``, relative imports resolved to absolute names."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(p for p in (*parts, base) if p)
            out.append((node.lineno, base))
    return out


def _files(where: str) -> list[Path]:
    p = ROOT / where
    return [p] if p.is_file() else sorted(p.rglob("*.py"))


@pytest.mark.parametrize("where", sorted(FORBIDDEN))
def test_no_import_runs_up(where):
    bad = []
    for f in _files(where):
        for line, mod in imported_modules(f):
            if any(mod == b.rstrip(".") or mod.startswith(b if b.endswith(".") else b + ".") for b in FORBIDDEN[where]):
                bad.append(f"{f.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "imports against the arrows:\n" + "\n".join(bad)


def test_the_check_sees_a_lazy_import():
    """The reader finds an import inside a function (the kind that once ran from core/data up to core/eval)."""
    f = ROOT / "core" / "data" / "dataset.py"
    assert any(mod == "core.data.index" for _, mod in imported_modules(f))
