"""Imports run strictly downward: cli → experiments → training → {learner, envs, adapt} → {buffers, metrics, ...}."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "macph"
RANK = {
    "cli": 4,
    "experiments": 3,
    "training": 2,
    "learner": 1,
    "envs": 1,
    "adapt": 1,
    "buffers": 0,
    "metrics": 0,
    "spec": 0,
    "configs": 0,
    "provenance": 0,
    "rundir": 0,
    "outdir": 1,
}
"""A layer may import only layers of lower rank (and itself); learner and envs never meet."""


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "macph" else None


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append(node.module)
    return out


def test_imports_run_downward() -> None:
    bad = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        me = _layer(".".join(rel.parts)) if len(rel.parts) > 1 and rel.parts[1] != "__init__" else None
        if me is None:
            continue
        for mod in _imports(path):
            other = _layer(mod)
            if other is None or other == me:
                continue
            if RANK[other] >= RANK[me]:
                bad.append(f"{rel} imports {mod}")
    assert not bad, "imports that run upward or sideways:\n" + "\n".join(sorted(bad))


def test_every_layer_is_ranked() -> None:
    names = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"} | {
        p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()
    }
    assert names <= set(RANK), sorted(names - set(RANK))
