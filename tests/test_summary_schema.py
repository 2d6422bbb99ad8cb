"""``summary.json`` of ``estimate`` follows its shipped JSON Schema.

The check is written here (a subset of JSON Schema 2020-12: ``type``, ``required``,
``properties``, ``additionalProperties``, ``items``, ``enum``, ``minimum``, ``anyOf`` and
local ``$ref``), enough for the schema the package ships; the schema itself is refused if
it uses any other keyword, so the check cannot silently skip part of it.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest

from hopfield_id.report.estimate import summary_schema
from test_estimate_cli import write_csv

_KNOWN = {"$schema", "$id", "$defs", "$ref", "title", "description", "type", "required",
          "properties", "additionalProperties", "items", "enum", "minimum", "anyOf"}
_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, int | float) and not isinstance(v, bool)
    and math.isfinite(v),
    "null": lambda v: v is None,
}


def errors(value: Any, schema: dict[str, Any], root: dict[str, Any],
           where: str = "$") -> list[str]:
    """Where ``value`` breaks ``schema`` (empty: it follows it)."""
    unknown = set(schema) - _KNOWN
    assert not unknown, f"the check does not know {sorted(unknown)} (at {where})"
    if "$ref" in schema:
        target: Any = root
        for key in schema["$ref"].removeprefix("#/").split("/"):
            target = target[key]
        return errors(value, target, root, where)
    out: list[str] = []
    if "type" in schema:
        kinds = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(_TYPES[k](value) for k in kinds):
            return [f"{where}: {value!r:.60} is not {' or '.join(kinds)}"]
    if "enum" in schema and value not in schema["enum"]:
        out.append(f"{where}: {value!r} not one of {schema['enum']}")
    if "minimum" in schema and _TYPES["number"](value) and value < schema["minimum"]:
        out.append(f"{where}: {value!r} < {schema['minimum']}")
    if "anyOf" in schema and all(errors(value, s, root, where) for s in schema["anyOf"]):
        out.append(f"{where}: matches none of anyOf")
    if isinstance(value, dict):
        out += [f"{where}: missing {k!r}" for k in schema.get("required", ())
                if k not in value]
        properties = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        for k, v in value.items():
            if k in properties:
                out += errors(v, properties[k], root, f"{where}.{k}")
            elif extra is False:
                out.append(f"{where}: unexpected key {k!r}")
            elif isinstance(extra, dict):
                out += errors(v, extra, root, f"{where}.{k}")
    if isinstance(value, list) and "items" in schema:
        for i, v in enumerate(value):
            out += errors(v, schema["items"], root, f"{where}[{i}]")
    return out


@pytest.fixture(scope="module")
def summary(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from hopfield_id.cli import main

    tmp = tmp_path_factory.mktemp("summary")
    data = write_csv(tmp / "rec.csv", N=600)
    other = write_csv(tmp / "val.csv", N=300)
    assert main(["estimate", "manipulator", str(data), "--validate", str(other),
                 "--no-progress", "--out", str(tmp / "o")]) == 0
    return dict(json.loads((tmp / "o" / "summary.json").read_text()))


def test_the_summary_estimate_writes_follows_the_schema(summary: dict[str, Any]) -> None:
    schema = summary_schema()
    assert errors(summary, schema, schema) == []
    # Every optional part is present on this run, so all of the schema was exercised.
    assert set(schema["properties"]) == set(summary)


def test_the_schema_check_refuses_a_broken_summary(summary: dict[str, Any]) -> None:
    schema = summary_schema()
    for break_it, expected in (
        (lambda s: s.pop("final"), "$: missing 'final'"),
        (lambda s: s.update(samples="600"), "$.samples: '600' is not integer"),
        (lambda s: s.update(surprise=1), "$: unexpected key 'surprise'"),
        (lambda s: s["fit"]["outputs"]["xddot"].update(nrmse="low"),
         "$.fit.outputs.xddot.nrmse: 'low' is not number or null"),
        (lambda s: s["identifiability"]["record"]["windows"].update(worst=3),
         "$.identifiability.record.windows.worst: matches none of anyOf"),
    ):
        broken = copy.deepcopy(summary)
        break_it(broken)
        assert expected in errors(broken, schema, schema)


def test_the_schema_is_shipped_with_the_package() -> None:
    import hopfield_id.report

    path = Path(hopfield_id.report.__file__).parent / "schemas" / \
        "estimate_summary.schema.json"
    assert json.loads(path.read_text()) == summary_schema()
    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert '"report/schemas/*.json"' in pyproject
