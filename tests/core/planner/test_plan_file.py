"""The plan file: round trip, JSON Schema (checked by a small validator of our own), errors."""

from __future__ import annotations

import copy
import json
from typing import Any

import pytest

from commsnav.core.errors import DataError
from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import Plan, plan_mission, plan_schema
from helpers import ROOT


def schema_errors(value: Any, schema: dict[str, Any], root: dict[str, Any], where: str = "$"
                  ) -> list[str]:
    """The keywords of JSON Schema that plan_schema() uses, checked independently of pydantic."""
    if "$ref" in schema:
        name = schema["$ref"].split("/")[-1]
        return schema_errors(value, root["$defs"][name], root, where)
    if "anyOf" in schema:
        options = [schema_errors(value, s, root, where) for s in schema["anyOf"]]
        return [] if any(not o for o in options) else [f"{where}: matches no anyOf branch"]
    kinds = {"object": dict, "array": list, "string": str, "boolean": bool}
    errs: list[str] = []
    t = schema.get("type")
    if t in kinds and not isinstance(value, kinds[t]):
        return [f"{where}: expected {t}"]
    if t in ("number", "integer"):
        if isinstance(value, bool) or not isinstance(value, int | float):
            return [f"{where}: expected {t}"]
        if t == "integer" and not isinstance(value, int):
            return [f"{where}: expected integer"]
        for key, ok in (("minimum", value >= schema.get("minimum", value)),
                        ("maximum", value <= schema.get("maximum", value)),
                        ("exclusiveMinimum", "exclusiveMinimum" not in schema
                         or value > schema["exclusiveMinimum"]),
                        ("exclusiveMaximum", "exclusiveMaximum" not in schema
                         or value < schema["exclusiveMaximum"])):
            if not ok:
                errs.append(f"{where}: violates {key}")
    if "const" in schema and value != schema["const"]:
        errs.append(f"{where}: expected {schema['const']!r}")
    if "enum" in schema and value not in schema["enum"]:
        errs.append(f"{where}: not one of {schema['enum']}")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        errs += [f"{where}: missing {k}" for k in schema.get("required", []) if k not in value]
        for k, v in value.items():
            if k in props:
                errs += schema_errors(v, props[k], root, f"{where}.{k}")
            elif schema.get("additionalProperties") is False:
                errs.append(f"{where}: unexpected {k}")
            elif isinstance(schema.get("additionalProperties"), dict):
                errs += schema_errors(v, schema["additionalProperties"], root, f"{where}.{k}")
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0) or len(value) > schema.get("maxItems", 1e18):
            errs.append(f"{where}: wrong number of items")
        prefix = schema.get("prefixItems", [])
        for i, v in enumerate(value):
            sub = prefix[i] if i < len(prefix) else schema.get("items")
            if sub is not None:
                errs += schema_errors(v, sub, root, f"{where}[{i}]")
    return errs


@pytest.fixture(scope="module")
def plan_json():
    plan = plan_mission(load_mission("levine-corner"), seed=1)
    return json.loads(json.dumps(plan.to_dict()))


def test_plan_round_trips_through_json(plan_json):
    plan = Plan.from_dict(plan_json, "plan.json")
    assert plan.to_dict() == plan_json
    w, n, k = len(plan.times), len(plan.robots), len(plan.flows)
    assert plan.formations_array().shape == (w, n, 2)
    assert plan.alpha_array().shape == (w, n, n, k)
    assert plan.waypoints_of("sensing").shape == (w, 2)
    assert plan.mission.name == "levine-corner" and len(plan.mission.digest) == 64


def test_produced_plan_validates_against_the_schema(plan_json):
    schema = plan_schema()
    assert schema["additionalProperties"] is False and "formations" in schema["required"]
    assert schema_errors(plan_json, schema, schema) == []


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d.pop("alpha"), "alpha"),
    (lambda d: d["times"].__setitem__(0, 1.0), "start at 0"),
    (lambda d: d["formations"][0].pop(), "formations"),
    (lambda d: d["robots"][0].__setitem__("role", "boss"), "role"),
    (lambda d: d.__setitem__("extra", 1), "extra"),
    (lambda d: d.__setitem__("version", 2), "version 2 is not supported"),
    (lambda d: d.__setitem__("format", "x"), "not a plan file"),
])
def test_bad_plans_are_data_errors(plan_json, mutate, words):
    bad = copy.deepcopy(plan_json)
    mutate(bad)
    with pytest.raises(DataError, match=words) as info:
        Plan.from_dict(bad, "bad.json")
    assert info.value.file == "bad.json"


def test_schema_validator_rejects_what_pydantic_rejects(plan_json):
    schema = plan_schema()
    bad = copy.deepcopy(plan_json)
    bad["robots"][1]["radius"] = -1.0
    bad["statistics"].pop("routing_solves")
    errs = schema_errors(bad, schema, schema)
    assert any("radius" in e for e in errs) and any("routing_solves" in e for e in errs)
    with pytest.raises(DataError):
        Plan.from_dict(bad)


def test_docs_show_the_current_schema():
    text = (ROOT / "docs" / "plan-format.md").read_text()
    block = text.split("## JSON Schema", 1)[1].split("```json\n", 1)[1].split("\n```", 1)[0]
    assert json.loads(block) == plan_schema(), "regenerate the schema block of plan-format.md"
