"""Package layering, checked from the import statements of every source file."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "planner": {"db", "service", "sim_worker", "sqlalchemy", "fastapi", "mujoco", "cv2"},
    "db": {"service", "sim_worker"},
    "sim_worker": {"service", "db"},
    "service": {"sim_worker"},
}
# planner is pure: besides the standard library it may import only these.
# pydantic and yaml: the object and demonstration specs (planner/objects); pomdp_py: POUCT.
PLANNER_THIRD_PARTY = {"numpy", "scipy", "filterpy", "pydantic", "yaml", "pomdp_py"}
# sim_worker's one-concept folders; each is checked on its own so a new one cannot slip by.
SIM_WORKER_PACKAGES = (
    "sim",
    "vision",
    "servo",
    "trial",
    "remote",
    "experiments",
    "cli",
    "objects",
    "actions",
)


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


def forbidden_imports(
    files: list[Path], forbidden: set[str], root: Path = ROOT
) -> dict[str, list[str]]:
    """Each file (relative to root) that imports a forbidden package, with those packages."""
    return {
        str(f.relative_to(root)): sorted(imported_roots(f) & forbidden)
        for f in files
        if imported_roots(f) & forbidden
    }


def test_imported_roots_sees_every_import_form(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text(
        "import os.path, numpy as np\nfrom db.tables import x\nfrom . import y\n"
        "def f():\n    import cv2\n"
    )
    assert imported_roots(f) == {"os", "numpy", "db", "cv2"}


def test_a_forbidden_import_is_reported_with_its_file(tmp_path: Path) -> None:
    (tmp_path / "ok.py").write_text("import numpy\nfrom planner import plan\n")
    (tmp_path / "bad.py").write_text("import numpy\ndef f():\n    from service.app import app\n")
    files = sorted(tmp_path.glob("*.py"))
    assert forbidden_imports(files, FORBIDDEN["sim_worker"], tmp_path) == {"bad.py": ["service"]}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_imports_none_of_its_forbidden_packages(package: str) -> None:
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, f"{package} has no source files"
    assert forbidden_imports(files, FORBIDDEN[package]) == {}


@pytest.mark.parametrize("sub", SIM_WORKER_PACKAGES)
def test_each_sim_worker_folder_talks_to_the_service_over_http_only(sub: str) -> None:
    files = sorted((ROOT / "sim_worker" / sub).rglob("*.py"))
    assert (ROOT / "sim_worker" / sub / "__init__.py") in files, f"sim_worker/{sub} is no package"
    assert forbidden_imports(files, FORBIDDEN["sim_worker"]) == {}


def test_planner_imports_only_the_standard_library_and_its_maths_packages() -> None:
    allowed = set(sys.stdlib_module_names) | PLANNER_THIRD_PARTY | {"planner"}
    extra = {
        str(f.relative_to(ROOT)): sorted(imported_roots(f) - allowed)
        for f in sorted((ROOT / "planner").rglob("*.py"))
        if imported_roots(f) - allowed
    }
    assert extra == {}
