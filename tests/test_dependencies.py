"""pyproject.toml declares exactly the third-party packages the code imports: the runtime ones
in [project.dependencies], the tests' in the dev extra; the benchmarks use the runtime's. A few are
declared without being imported (loaded by another package, or command-line tools); they are
named here, and each must still be declared."""

from __future__ import annotations

import re
import sys
import tomllib
from importlib.metadata import packages_distributions, version
from typing import Any

import pytest

from tests.conftest import ROOT
from tests.test_layering import imported_roots

FIRST_PARTY = {"planner", "db", "service", "sim_worker", "benchmarks", "tests"}
RUNTIME_PACKAGES = ("planner", "db", "service", "sim_worker")
# Declared, never imported: uvicorn loads uvloop and httptools (loop="auto", http="auto");
# starlette's TestClient prefers httpx2; SQLAlchemy loads psycopg; the rest are tools.
NOT_IMPORTED = {
    "runtime": {"uvloop", "httptools"},
    "dev": {"httpx2", "pytest-timeout", "pytest-xdist", "ruff", "mypy"},
    "postgres": {"psycopg"},
}


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def declared() -> dict[str, set[str]]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    groups = {"runtime": project["dependencies"], **project["optional-dependencies"]}
    # a requirement's name is what comes before its extras, version or marker
    return {
        g: {normalise(re.split(r"[\s\[=<>!~;]", r, maxsplit=1)[0]) for r in reqs}
        for g, reqs in groups.items()
    }


def third_party_imports(*folders: str) -> dict[str, set[str]]:
    """Each third-party module these folders import, with the distributions that provide it
    (several for one module, as with mujoco and mujoco-core)."""
    providers = packages_distributions()
    roots: set[str] = set()
    for folder in folders:
        for f in (ROOT / folder).rglob("*.py"):
            roots |= imported_roots(f)
    third_party = roots - set(sys.stdlib_module_names) - FIRST_PARTY
    unknown = sorted(r for r in third_party if r not in providers)
    assert unknown == [], f"imported but installed by no distribution: {unknown}"
    return {r: {normalise(d) for d in providers[r]} for r in third_party}


def mismatch(group: set[str], also: set[str], imports: dict[str, set[str]]) -> dict[str, list[str]]:
    """Imports no declared distribution provides (group or also), and declarations in group
    that provide none of the imports (those of NOT_IMPORTED aside)."""
    undeclared = sorted(m for m, provs in imports.items() if not provs & (group | also))
    provided = set().union(*imports.values())
    unused = sorted(d for d in group if d not in provided)
    return {"imported, not declared": undeclared, "declared, not imported": unused}


NONE: dict[str, list[str]] = {"imported, not declared": [], "declared, not imported": []}


def test_the_runtime_dependencies_are_what_the_packages_import() -> None:
    runtime = declared()["runtime"] - NOT_IMPORTED["runtime"]
    assert mismatch(runtime, set(), third_party_imports(*RUNTIME_PACKAGES)) == NONE


def test_the_benchmarks_import_only_what_the_runtime_declares() -> None:
    runtime = declared()["runtime"]
    imports = third_party_imports("benchmarks")
    assert sorted(m for m, provs in imports.items() if not provs & runtime) == []


@pytest.mark.parametrize(("group", "folder"), [("dev", "tests")])
def test_each_extra_is_what_its_folder_imports_beyond_the_runtime(group: str, folder: str) -> None:
    groups = declared()
    imports = {
        m: provs
        for m, provs in third_party_imports(folder).items()
        if not provs & groups["runtime"]
    }
    assert mismatch(groups[group] - NOT_IMPORTED[group], groups["runtime"], imports) == NONE


def test_what_is_declared_without_an_import_is_declared() -> None:
    groups = declared()
    assert {g: names - groups[g] for g, names in NOT_IMPORTED.items()} == {g: set() for g in groups}


def test_the_physics_and_vision_stack_is_pinned_exactly() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert {"mujoco==4.0.1", "opencv-python-headless==5.1.0.95"} <= set(project["dependencies"])


def locked() -> dict[str, Any]:
    return tomllib.loads((ROOT / "uv.lock").read_text(encoding="utf-8"))


def test_the_lock_was_made_from_these_requirements() -> None:
    # uv.lock records the project's requirements it resolved; an edit of pyproject.toml without
    # `make lock` leaves them behind, and `uv sync --frozen` would not notice.
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    groups = {"runtime": project["dependencies"], **project["optional-dependencies"]}
    requirement = re.compile(r"^([A-Za-z0-9._-]+)(?:\[[^\]]*\])?\s*([^;]*)")
    ours = set()
    for group, reqs in groups.items():
        for r in reqs:
            m = requirement.match(r)
            assert m is not None, r
            ours.add((group, normalise(m[1]), m[2].replace(" ", "")))
    (atg,) = [p for p in locked()["package"] if p["name"] == "atg"]
    extra = re.compile(r"extra == '([^']+)'")
    theirs = {
        (
            extra.search(d.get("marker", "")).group(1)  # type: ignore[union-attr]
            if "extra ==" in d.get("marker", "")
            else "runtime",
            normalise(d["name"]),
            d.get("specifier", ""),
        )
        for d in atg["metadata"]["requires-dist"]
    }
    assert ours == theirs


def test_the_locked_and_installed_physics_and_vision_are_the_results_versions() -> None:
    wanted = {"mujoco": "4.0.1", "mujoco-core": "4.0.1", "opencv-python-headless": "5.1.0.95"}
    in_lock = {p["name"]: p["version"] for p in locked()["package"] if p["name"] in wanted}
    assert in_lock == wanted
    assert {name: version(name) for name in wanted} == wanted
