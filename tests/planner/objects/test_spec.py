"""Object and demonstration specs: the library loads, the wire form round-trips, and every bad
spec is a SpecError naming the file and the field."""

from __future__ import annotations

import base64
import json
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from planner import PlannerError, Structure, model_to_body, plan, screwdriver_model
from planner.errors import UnreachableGoal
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
    slide_actions,
)
from planner.objects.goals import goal_aspects, names_goal
from planner.objects.spec import MAX_FILE_BYTES

LIBRARY = Path(__file__).resolve().parents[3] / "planner" / "objects" / "library"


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
    raw["edges"][1]["controller"] = "relative_to_head"
    err = _error(tmp_path, raw, "demo.yaml")
    assert err.field == "edges.1.controller" and "relative_to_hand" in str(err)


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


def test_the_tins_topple_leads_on_only_by_its_own_chain_to_a_pregrasp_variant() -> None:
    spec = load_demonstration("tin-red")
    topple = next(m for m in spec.manual if m.controller == "topple")
    offsets = {a: (0.01 * i, 0.0, 0.0) for i, a in enumerate(slide_actions(spec))}
    model = demonstrated_model("tin-red", spec, offsets)
    action = model.action(topple.action)
    assert action.controller == "topple"
    assert action.parameters["start_dz_m"] == topple.start_m[2] <= 0.0
    into = [e for e in model.edges if e.target == topple.name]
    assert [(e.source, e.action) for e in into] == [("tool-in-view", topple.action)]
    # the standing tin's slides do not lead on from the toppled tin: its own chain does
    chain = [f.name for f in topple.then]
    assert [(e.source, e.target) for e in model.edges if e.source == topple.name] == [
        (topple.name, chain[0])
    ]
    assert [e.target for e in model.edges if e.source == chain[0]] == [chain[1]]
    assert model.action(topple.then[0].action).controller == "relative_to_cloud_centre"
    assert model.action(topple.then[1].action).controller == "relative_to_hand"
    # each slide carries its own demonstrated offset
    for f in topple.then:
        assert model.action(f.action).parameters["dx_m"] == offsets[f.action][0]
    assert model.aspect(topple.name).roa_radius_m == 0.0
    assert all(model.aspect(n).roa_radius_m > 0.0 for n in chain)
    # the trial goal "pregrasp" is out of reach from the toppled tin; its variant is not
    assert goal_aspects(model, "pregrasp") == ("pregrasp", "pregrasp-toppled")
    with pytest.raises(UnreachableGoal):
        plan(model, "pregrasp", Structure.FUNNEL_SLIDE_FUNNEL, start=topple.name)
    steps = plan(model, "pregrasp-toppled", Structure.FUNNEL_SLIDE_FUNNEL, start=topple.name)
    assert [(s.action, s.target) for s in steps.steps] == [
        (topple.then[0].action, chain[0]),
        ("servo", chain[0]),
        (topple.then[1].action, chain[1]),
        ("servo", chain[1]),
    ]


def test_a_demonstrated_model_needs_the_chains_slide_offsets() -> None:
    spec = load_demonstration("tin-blue")
    with pytest.raises(PlannerError, match="slide-to-pregrasp-toppled"):
        demonstrated_model("tin-blue", spec, {a: (0.0, 0.0, 0.0) for a in slide_actions(spec)[:-1]})


def test_goal_variants_are_funnel_aspects_named_after_the_goal() -> None:
    spec = load_demonstration("tin-red")
    model = demonstrated_model("tin-red", spec, {a: (0.0, 0.0, 0.0) for a in slide_actions(spec)})
    assert names_goal("pregrasp", "pregrasp") and names_goal("pregrasp-toppled", "pregrasp")
    assert not names_goal("pregrasping", "pregrasp") and not names_goal("tool-pregrasp", "pregrasp")
    # a name alone is not a goal: the aspect must be one a funnel ends in
    raw = _tin_demo_raw()
    i = _topple_index(raw)
    raw["manual"][i]["then"][0]["name"] = "pregrasp-above"
    renamed = demonstration_from_wire(raw)
    m2 = demonstrated_model("t", renamed, {a: (0.0, 0.0, 0.0) for a in slide_actions(renamed)})
    assert goal_aspects(m2, "pregrasp") == ("pregrasp", "pregrasp-above", "pregrasp-toppled")
    raw["manual"][i]["then"][0]["roa_radius_m"] = 0.0
    no_funnel = demonstration_from_wire(raw)
    m3 = demonstrated_model("t", no_funnel, {a: (0.0, 0.0, 0.0) for a in slide_actions(no_funnel)})
    assert goal_aspects(m3, "pregrasp") == ("pregrasp", "pregrasp-toppled")
    # variants are of a goal the model has: "hand-beside" is no aspect of the tin's
    assert goal_aspects(model, "hand-beside") == ()
    assert goal_aspects(model, "hand-beside-tool") == ("hand-beside-tool",)


def _chain_error(tmp_path: Path, edit: Callable[[dict, int], None]) -> SpecError:
    raw = _tin_demo_raw()
    i = _topple_index(raw)
    edit(raw, i)
    return _error(tmp_path, raw, "demo.yaml")


def test_bad_chains_after_a_manual_action_name_the_field(tmp_path: Path) -> None:
    i = _topple_index(_tin_demo_raw())

    def first_by_hand(raw: dict, i: int) -> None:
        raw["manual"][i]["then"][0]["controller"] = "relative_to_hand"

    err = _chain_error(tmp_path, first_by_hand)
    assert err.field == f"manual.{i}.then" and "then.0.controller" in str(err)
    assert "'relative_to_cloud_centre' from the manual aspect" in str(err)

    def second_by_cloud(raw: dict, i: int) -> None:
        raw["manual"][i]["then"][1]["controller"] = "relative_to_cloud_centre"

    err = _chain_error(tmp_path, second_by_cloud)
    assert err.field == f"manual.{i}.then" and "'relative_to_hand' from then.0" in str(err)

    def ends_without_funnel(raw: dict, i: int) -> None:
        raw["manual"][i]["then"][1]["roa_radius_m"] = 0.0

    err = _chain_error(tmp_path, ends_without_funnel)
    assert err.field == f"manual.{i}.then" and "then.1.roa_radius_m" in str(err)

    def on_a_push(raw: dict, i: int) -> None:
        raw["manual"][i]["controller"] = "push"

    err = _chain_error(tmp_path, on_a_push)
    assert err.field == f"manual.{i}.then" and "only a topple" in str(err)

    def unknown_key(raw: dict, i: int) -> None:
        raw["manual"][i]["then"][1]["grip"] = True

    err = _chain_error(tmp_path, unknown_key)
    assert err.field == f"manual.{i}.then.1.grip"

    def non_numeric(raw: dict, i: int) -> None:
        raw["manual"][i]["then"][0]["position_m"] = [0.0, "up", 0.0]

    err = _chain_error(tmp_path, non_numeric)
    assert err.field == f"manual.{i}.then.0.position_m.1"

    def name_taken(raw: dict, i: int) -> None:
        raw["manual"][i]["then"][1]["name"] = "pregrasp"

    err = _chain_error(tmp_path, name_taken)
    assert err.field == "(top level)" and "manual: names must be unique" in str(err)

    def action_taken(raw: dict, i: int) -> None:
        raw["manual"][i]["then"][1]["action"] = "slide-to-pregrasp"

    err = _chain_error(tmp_path, action_taken)
    assert "manual: actions must be unique" in str(err)


def test_a_topple_pushing_from_above_the_top_names_start_m(tmp_path: Path) -> None:
    raw = _tin_demo_raw()
    i = _topple_index(raw)
    raw["manual"][i]["start_m"] = [0.0, -0.05, 0.01]
    err = _error(tmp_path, raw, "demo.yaml")
    assert err.field == f"manual.{i}.start_m" and "dz <= 0" in str(err)
    # the same start is a push's own business (relative to the cloud centre; a push has no chain)
    raw["manual"][i]["controller"] = "push"
    del raw["manual"][i]["then"]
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
