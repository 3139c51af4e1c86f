"""The data package and the tracking evaluation import no private name from another module."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "kornia_selc"
MODULES = sorted((PACKAGE / "data").glob("*.py")) + [
    PACKAGE / "eval" / n for n in ("drift.py", "lk_frontend.py", "tracking.py", "tracking_report.py")
]


@pytest.mark.parametrize("path", MODULES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_no_private_name_crosses_modules(path: Path) -> None:
    private = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            module = "." * node.level + (node.module or "")
            private += [f"{module}.{a.name}" for a in node.names if a.name.startswith("_")]
            if any(part.startswith("_") and part not in ("_checks", "_io") for part in (node.module or "").split(".")):
                private.append(module)
    assert not private, f"{path.name} imports private names: {private}"
