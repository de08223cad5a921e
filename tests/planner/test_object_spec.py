"""Object and demonstration specs: the library loads, the wire form round-trips, and every bad
spec is a SpecError naming the file and the field."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pytest
import yaml

from planner import PlannerError, model_to_body, screwdriver_model
from planner.objects import (
    InlineFile,
    SpecError,
    demonstrated_model,
    demonstration_from_wire,
    demonstration_to_wire,
    library_names,
    load_demonstration,
    load_object,
    load_pair,
    object_from_wire,
    object_to_wire,
)
from planner.objects.spec import MAX_FILE_BYTES

LIBRARY = Path(__file__).resolve().parents[2] / "planner" / "objects" / "library"


def _write(tmp_path: Path, name: str, body: object) -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(body), encoding="utf-8")
    return path


def _screwdriver_raw() -> dict:
    return yaml.safe_load((LIBRARY / "screwdriver" / "object.yaml").read_text())


def _demo_raw() -> dict:
    return yaml.safe_load((LIBRARY / "screwdriver" / "demo.yaml").read_text())


def test_spec_error_is_a_planner_error() -> None:
    assert issubclass(SpecError, PlannerError)


@pytest.mark.parametrize("name", library_names())
def test_every_library_object_loads_and_round_trips(name: str) -> None:
    obj, demo = load_pair(name)
    assert obj.name == name
    wire = object_to_wire(obj)
    assert object_from_wire(json.loads(json.dumps(wire))) == obj
    assert demonstration_from_wire(json.loads(json.dumps(demonstration_to_wire(demo)))) == demo


def test_screwdriver_spec_describes_the_paper_model() -> None:
    # The paper's model is the demonstrated chain; the head views add aspects and look edges.
    demo = load_demonstration("screwdriver").model_copy(update={"views": []})
    offsets = {"slide-to-beside": (0.0, -0.07, 0.0), "slide-to-pregrasp": (0.0, 0.07, 0.0)}
    model = demonstrated_model("screwdriver", demo, offsets)
    assert model_to_body(model) == model_to_body(screwdriver_model())


def test_load_by_path_and_by_directory() -> None:
    assert load_object(LIBRARY / "screwdriver") == load_object("screwdriver")
    assert load_object(LIBRARY / "screwdriver" / "object.yaml") == load_object("screwdriver")


def test_a_mesh_is_inlined_with_its_sha256(tmp_path: Path) -> None:
    stl = b"solid t\nendsolid t\n"
    (tmp_path / "part.stl").write_bytes(stl)
    raw = _screwdriver_raw()
    raw["parts"][0] = {"name": "shaft", "type": "mesh", "mesh": "part.stl", "collides": False}
    obj = load_object(_write(tmp_path, "object.yaml", raw))
    mesh = obj.parts[0].mesh
    assert mesh is not None and mesh.data == stl and mesh.file == "part.stl"
    wire = json.dumps(object_to_wire(obj))
    assert str(tmp_path) not in wire  # self-contained: no path
    assert object_from_wire(json.loads(wire)) == obj


def _error(tmp_path: Path, raw: dict, file: str = "object.yaml") -> SpecError:
    path = _write(tmp_path, file, raw)
    with pytest.raises(SpecError) as info:
        (load_object if file == "object.yaml" else load_demonstration)(path)
    assert str(path) in str(info.value)
    return info.value


def test_unknown_key_names_the_field(tmp_path: Path) -> None:
    raw = _screwdriver_raw()
    raw["parts"][1]["colour"] = "red"
    err = _error(tmp_path, raw)
    assert err.field == "parts.1.colour"


def test_missing_mesh_names_the_field(tmp_path: Path) -> None:
    raw = _screwdriver_raw()
    raw["parts"][0] = {"name": "shaft", "type": "mesh", "mesh": "nowhere.stl", "collides": False}
    err = _error(tmp_path, raw)
    assert err.field == "parts.0.mesh" and "nowhere.stl" in str(err)


def test_mesh_path_with_directories_is_refused(tmp_path: Path) -> None:
    raw = _screwdriver_raw()
    raw["parts"][0] = {"name": "shaft", "type": "mesh", "mesh": "../x.stl", "collides": False}
    assert _error(tmp_path, raw).field == "parts.0.mesh"


@pytest.mark.parametrize("size", [0.0, -0.01])
def test_zero_or_negative_size_names_the_field(tmp_path: Path, size: float) -> None:
    raw = _screwdriver_raw()
    raw["parts"][3]["size_m"] = [0.0045, size, 0.025]
    err = _error(tmp_path, raw)
    assert err.field == "parts.3.size_m.1" and "greater than 0" in str(err)


@pytest.mark.parametrize("value", ["heavy", True, None, [0.1]])
def test_non_numeric_value_names_the_field(tmp_path: Path, value: object) -> None:
    raw = _screwdriver_raw()
    raw["mass_kg"] = value
    assert _error(tmp_path, raw).field == "mass_kg"


def test_non_finite_value_is_refused(tmp_path: Path) -> None:
    raw = _screwdriver_raw()
    raw["grasp_site_m"] = [0.0, float("nan"), 0.085]
    assert _error(tmp_path, raw).field == "grasp_site_m.1"


def test_wrong_size_count_and_unknown_texture(tmp_path: Path) -> None:
    raw = _screwdriver_raw()
    raw["parts"][3]["size_m"] = [0.0045, 0.0045]
    assert _error(tmp_path, raw).field == "parts.3"
    raw = _screwdriver_raw()
    raw["parts"][1]["texture"] = "velvet"
    err = _error(tmp_path, raw)
    assert "velvet" in str(err) and "known: handle, shaft" in str(err)


def test_declared_mass_must_match_the_densities(tmp_path: Path) -> None:
    raw = _screwdriver_raw()
    raw["mass_kg"] = 0.5
    assert "densities give" in str(_error(tmp_path, raw))


def test_stand_object_needs_a_box_peg(tmp_path: Path) -> None:
    raw = _screwdriver_raw()
    raw["stand_peg"] = "handle"
    assert "stand_peg" in str(_error(tmp_path, raw))
    raw = _screwdriver_raw()
    raw["rests_on"] = "shelf"
    assert _error(tmp_path, raw).field == "rests_on"


def test_unknown_key_in_a_demonstration(tmp_path: Path) -> None:
    raw = _demo_raw()
    raw["aspects"][1]["hand"]["speed"] = 1.0
    err = _error(tmp_path, raw, "demo.yaml")
    assert err.field.startswith("aspects.1.hand")


def test_demonstration_needs_one_edge_per_step(tmp_path: Path) -> None:
    raw = _demo_raw()
    raw["edges"] = raw["edges"][:1]
    assert "edges" in str(_error(tmp_path, raw, "demo.yaml"))


def test_demonstration_controller_choices(tmp_path: Path) -> None:
    raw = _demo_raw()
    raw["edges"][1]["controller"] = "relative-to-head"
    err = _error(tmp_path, raw, "demo.yaml")
    assert err.field == "edges.1.controller" and "relative-to-hand" in str(err)


def test_missing_file_and_bad_yaml(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match="no such file"):
        load_object(tmp_path / "absent.yaml")
    bad = tmp_path / "object.yaml"
    bad.write_text("name: [unclosed", encoding="utf-8")
    with pytest.raises(SpecError, match="not valid YAML"):
        load_object(bad)


def test_wire_file_checks_sha256_and_size() -> None:
    good = InlineFile.of("a.stl", b"solid a\nendsolid a\n").model_dump()
    wire = object_to_wire(load_object("screwdriver"))
    wire["parts"][0] = {"name": "shaft", "type": "mesh", "collides": False, "mesh": dict(good)}
    object_from_wire(wire)
    wire["parts"][0]["mesh"]["sha256"] = "0" * 64
    with pytest.raises(SpecError) as info:
        object_from_wire(wire, source="POST /models")
    assert info.value.file == "POST /models" and info.value.field == "parts.0.mesh"
    big = b"x" * (MAX_FILE_BYTES + 1)
    wire["parts"][0]["mesh"] = InlineFile.model_construct(
        file="a.stl",
        sha256=__import__("hashlib").sha256(big).hexdigest(),
        data_base64=base64.b64encode(big).decode(),
    ).model_dump()
    with pytest.raises(SpecError, match="at most"):
        object_from_wire(wire)


def _tin_demo_raw() -> dict:
    return yaml.safe_load((LIBRARY / "tin-red" / "demo.yaml").read_text())


def _topple_index(raw: dict) -> int:
    return next(i for i, m in enumerate(raw["manual"]) if m["controller"] == "topple")


def test_the_tins_topple_edge_leads_from_the_first_aspect_and_nowhere_on() -> None:
    spec = load_demonstration("tin-red")
    topple = next(m for m in spec.manual if m.controller == "topple")
    model = demonstrated_model("tin-red", spec, {e.action: (0.0, 0.0, 0.0) for e in spec.edges})
    action = model.action(topple.action)
    assert action.controller == "topple"
    assert action.parameters["start_dz_m"] == topple.start_m[2] <= 0.0
    into = [e for e in model.edges if e.target == topple.name]
    assert [(e.source, e.action) for e in into] == [("tool-in-view", topple.action)]
    # a toppled tin is not where the standing tin's slides lead from
    assert not [e for e in model.edges if e.source == topple.name]
    assert model.aspect(topple.name).roa_radius_m == 0.0


def test_a_topple_pushing_from_above_the_top_names_start_m(tmp_path: Path) -> None:
    raw = _tin_demo_raw()
    i = _topple_index(raw)
    raw["manual"][i]["start_m"] = [0.0, -0.05, 0.01]
    err = _error(tmp_path, raw, "demo.yaml")
    assert err.field == f"manual.{i}.start_m" and "dz <= 0" in str(err)
    # the same start is a push's own business (relative to the cloud centre)
    raw["manual"][i]["controller"] = "push"
    assert load_demonstration(_write(tmp_path, "demo.yaml", raw)).manual[i].start_m[2] == 0.01


@pytest.mark.parametrize("push", [[0.0, 0.0, 0.05], [0.005, 0.005, 0.0]])
def test_a_topple_not_pushing_across_the_table_names_push_m(
    tmp_path: Path, push: list[float]
) -> None:
    raw = _tin_demo_raw()
    i = _topple_index(raw)
    raw["manual"][i]["push_m"] = push
    err = _error(tmp_path, raw, "demo.yaml")
    assert err.field == f"manual.{i}.push_m" and "across the table" in str(err)


def test_manual_controller_choices(tmp_path: Path) -> None:
    raw = _tin_demo_raw()
    i = _topple_index(raw)
    raw["manual"][i]["controller"] = "flip"
    err = _error(tmp_path, raw, "demo.yaml")
    assert err.field == f"manual.{i}.controller"
    assert "'push'" in str(err) and "'topple'" in str(err)
