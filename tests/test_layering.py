"""Package layering, checked from the import statements of every source file."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "planner": {"db", "service", "sim_worker", "sqlalchemy", "fastapi", "mujoco", "cv2"},
    "sim_worker": {"service", "db"},
    "service": {"sim_worker"},
}


def imported_roots(path: Path) -> set[str]:
    """Top-level package names a file imports (relative imports are within the package)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    roots: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def test_imported_roots_sees_every_import_form(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text(
        "import os.path, numpy as np\nfrom db.tables import x\nfrom . import y\n"
        "def f():\n    import cv2\n"
    )
    assert imported_roots(f) == {"os", "numpy", "db", "cv2"}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_imports_none_of_its_forbidden_packages(package: str) -> None:
    files = sorted((ROOT / package).rglob("*.py"))
    if package == "planner":
        assert files, "planner has no source files"
    bad = {
        str(f.relative_to(ROOT)): sorted(imported_roots(f) & FORBIDDEN[package])
        for f in files
        if imported_roots(f) & FORBIDDEN[package]
    }
    assert bad == {}
