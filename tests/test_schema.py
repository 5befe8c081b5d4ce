"""summary.json against its JSON Schema (docs/summary.schema.json): every field documented, all valid.

The schema is checked as a Draft 2020-12 schema whose every property says
what it means, and whose figures with a unit in their name (``_s``, ``_m``,
``_m2``, ``_m_s``) carry that unit in ``x-unit``. Then the summaries the
project writes are validated against it: the hand-built plans of
tests/_plan_fixtures.py through ``write_plan_files``, and one real pipeline
(Firth of Lorn, which also plans a capture), whose every key must be
documented in the schema, none left undescribed. The duplicate
``close_s_after_sighting`` is gone: ``capture.close_after_sighting_s`` is the one name.
"""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest
from _plan_fixtures import make_capturing_plan, make_containing_plan, make_fixture_terrain

from geocage.config import load_config
from geocage.plan import plan_scenario
from geocage.report import write_plan_files

ROOT = Path(__file__).resolve().parents[1]
SCHEMA_PATH = ROOT / "docs" / "summary.schema.json"
UNITS = {"_m_s": "m/s", "_m2": "m²", "_s": "s", "_m": "m"}  # longest suffix first


@pytest.fixture(scope="module")
def schema() -> dict:
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def validator(schema):
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema, format_checker=jsonschema.FormatChecker())


def _properties(node: dict, path: str = ""):
    """(dotted path, name, sub-schema) of every documented property, nested objects and array items too."""
    for name, sub in (node.get("properties") or {}).items():
        yield f"{path}{name}", name, sub
        yield from _properties(sub, f"{path}{name}.")
    if isinstance(node.get("items"), dict):
        yield from _properties(node["items"], f"{path}[].")


def test_every_field_has_a_meaning_and_its_unit(schema):
    fields = list(_properties(schema))
    assert len(fields) > 60
    for path, name, sub in fields:
        assert len(sub.get("description", "")) > 10, f"{path} has no description"
        suffix = next((s for s in UNITS if name.endswith(s)), None)
        if suffix:
            assert sub.get("x-unit") == UNITS[suffix], f"{path}: unit {sub.get('x-unit')!r}"
    decision = schema["properties"]["decision"]
    assert decision["enum"] == ["contain", "capture", "wait"]
    for word in decision["enum"]:
        assert f"{word} (" in decision["description"]  # each value explained
    assert "close_s_after_sighting" not in {name for _, name, _ in fields}  # the one name kept:
    assert "close_after_sighting_s" in schema["properties"]["capture"]["properties"]


def _documented(schema: dict, data, path: str = "") -> list[str]:
    """Keys of ``data`` that the schema does not describe (recursively)."""
    missing = []
    if isinstance(data, dict):
        props = schema.get("properties")
        if props is None:
            return missing  # a free-form object (e.g. advice)
        for key, value in data.items():
            if key not in props:
                missing.append(f"{path}{key}")
            else:
                missing += _documented(props[key], value, f"{path}{key}.")
    elif isinstance(data, list) and isinstance(schema.get("items"), dict):
        for value in data:
            missing += _documented(schema["items"], value, f"{path}[].")
    return missing


@pytest.mark.parametrize("make", [make_containing_plan, make_capturing_plan])
def test_fixture_plans_write_a_valid_summary(validator, make, tmp_path):
    terrain = make_fixture_terrain()
    write_plan_files(make(terrain), terrain, tmp_path / "out")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert list(validator.iter_errors(summary)) == []


def test_the_validator_catches_a_wrong_summary(validator, tmp_path):
    terrain = make_fixture_terrain()
    good = make_containing_plan(terrain).summary
    for bad in (
        {k: v for k, v in good.items() if k != "reachable"},  # a required figure missing
        {**good, "containment_margin_s": "466 m"},  # a figure as words
        {**good, "decision": "hold"},  # not a decision
        {**good, "inputs": {"bathymetry": {"path": "/x.tif", "sha256": "not-a-checksum"}}},
    ):
        assert list(validator.iter_errors(json.loads(json.dumps(bad))))


@pytest.fixture(scope="module")
def firth_summary(tmp_path_factory) -> dict:
    result = plan_scenario(load_config(ROOT / "pipelines" / "firth_of_lorn.toml"))
    out = tmp_path_factory.mktemp("firth") / "plan"
    write_plan_files(result.plan, result.terrain, out)
    return json.loads((out / "summary.json").read_text())


def test_a_real_pipeline_writes_a_valid_fully_documented_summary(validator, schema, firth_summary):
    assert list(validator.iter_errors(firth_summary)) == []
    assert _documented(schema, firth_summary) == []
    assert firth_summary.get("search")
    capture = firth_summary.get("capture")
    if capture is not None:
        assert "close_s_after_sighting" not in capture
        assert "close_after_sighting_s" in capture
