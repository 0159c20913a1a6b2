"""docs/scenarios.md documents every field of the scenario schema, with the model's defaults.

Convention of the reference: each section of the schema has a heading whose first backticked
token is the section's key, and under it a table whose rows start with the field's name in
backticks and which has a ``default`` column. Keys are dotted paths from the top level
(``scenario``): ``environment.network``; ``[]`` marks the entries of a list (``agents[]``,
``environment.wind.gusts[]``) and ``[tag]`` one member of a tagged union (``leader[aircraft]``,
``leader.path[circle]``, ``faults[gust]``); a member's own sections drop its tag
(``leader.path``, whichever leader kind holds it).

The test walks :class:`testbed.scenario.Scenario` recursively (every leader kind, path type and
fault kind) and fails naming each dotted field path the reference does not document, each
documented field the schema does not have, and each documented default that differs from the
model's: the default cell's first backticked token is read as YAML (``null``, ``true``, ``1.5``,
``[0, 0]``, ``power``) and compared with the model's default (floats to 1e-6 relative; a default
that is a section, e.g. ``rates_hz``, is not compared; a required field's cell says
``required``).
"""

from __future__ import annotations

import math
import re
import types
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import pytest
import yaml
from pydantic import BaseModel, create_model
from pydantic_core import PydanticUndefined

from testbed.scenario import Scenario

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"
ROOT = "scenario"
_TICK = re.compile(r"`([^`]+)`")
_CELL = re.compile(r"(?<!\\)\|")  # a cell separator: a pipe not escaped as \|


# -- the schema --------------------------------------------------------------------------------


def _models(annotation: Any, in_list: bool = False) -> list[tuple[type[BaseModel], bool]]:
    """The pydantic models an annotation holds, each with whether it is inside a list."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [(annotation, in_list)]
    origin = get_origin(annotation)
    args = get_args(annotation)
    if origin is Annotated:
        return _models(args[0], in_list)
    if origin in (Union, types.UnionType):
        return [m for a in args for m in _models(a, in_list)]
    if origin in (list, tuple):
        return [m for a in args if a is not Ellipsis for m in _models(a, True)]
    return []  # scalars, literals, and mappings of scalars (formation.beta)


def _tag(model: type[BaseModel]) -> str | None:
    """The value of a union member's ``kind`` or ``type`` literal."""
    for name in ("kind", "type"):
        field = model.model_fields.get(name)
        if field is not None and get_origin(field.annotation) is Literal:
            return str(get_args(field.annotation)[0])
    return None


def sections(model: type[BaseModel] = Scenario) -> dict[str, type[BaseModel]]:
    """Section key -> model, for the whole schema under ``model``."""
    out: dict[str, type[BaseModel]] = {}

    def walk(key: str, base: str, cls: type[BaseModel]) -> None:
        if key in out:
            return
        out[key] = cls
        for name, field in cls.model_fields.items():
            members = _models(field.annotation)
            if not members:
                continue
            path = f"{base}.{name}" if base else name
            entries = path + "[]" if any(in_list for _, in_list in members) else path
            if len(members) == 1:
                walk(entries, entries, members[0][0])
            else:  # a tagged union: faults[gust], leader[aircraft], leader.path[circle]
                for member, _ in members:
                    walk(f"{path}[{_tag(member)}]", entries, member)

    walk(ROOT, "", model)
    return out


def schema_fields(model: type[BaseModel] = Scenario) -> dict[str, dict[str, Any]]:
    """Section key -> {field name: pydantic FieldInfo}."""
    return {key: dict(cls.model_fields) for key, cls in sections(model).items()}


def dotted(key: str, name: str) -> str:
    return name if key == ROOT else f"{key}.{name}"


# -- the reference -----------------------------------------------------------------------------


def documented(text: str) -> dict[str, dict[str, str | None]]:
    """Section key -> {field name: default cell (None when the table has no default column)}."""
    out: dict[str, dict[str, str | None]] = {}
    key: str | None = None
    default_col: int | None = None
    for line in text.splitlines():
        if line.startswith("#"):
            match = _TICK.search(line)
            key = match.group(1) if match else None
            default_col = None
            continue
        if key is None or not line.lstrip().startswith("|"):
            continue
        cells = [c.strip() for c in _CELL.split(line.strip().strip("|"))]
        if set(cells[0]) <= set("-: "):
            continue  # the separator row
        lowered = [c.lower() for c in cells]
        if lowered[0] == "field":
            default_col = lowered.index("default") if "default" in lowered else None
            continue
        match = _TICK.match(cells[0])
        if match:
            cell = (
                cells[default_col] if default_col is not None and default_col < len(cells) else None
            )
            out.setdefault(key, {})[match.group(1)] = cell
    return out


# -- comparisons -------------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


def _same(doc: Any, model: Any) -> bool:
    doc, model = _plain(doc), _plain(model)
    if isinstance(model, list) and len(model) == 1 and not isinstance(doc, list):
        model = model[0]  # a gain given as a scalar: the same on every axis
    if isinstance(model, bool) or isinstance(doc, bool):
        return doc is model
    if isinstance(model, int | float) and isinstance(doc, int | float):
        return math.isclose(doc, model, rel_tol=1e-6, abs_tol=1e-12)
    if isinstance(model, list) and isinstance(doc, list):
        return len(doc) == len(model) and all(_same(a, b) for a, b in zip(doc, model, strict=True))
    return doc == model


def default_problems(fields: dict[str, dict[str, Any]], docs: dict) -> list[str]:
    problems = []
    for key, names in fields.items():
        for name, info in names.items():
            cell = docs.get(key, {}).get(name)
            if cell is None:
                continue  # undocumented (reported apart) or no default column
            where = dotted(key, name)
            if info.is_required():
                if "required" not in cell.lower():
                    problems.append(f"{where}: required, documented default {cell!r}")
                continue
            default = info.get_default(call_default_factory=True)
            if default is PydanticUndefined or isinstance(default, BaseModel):
                continue  # a section: its fields carry the defaults
            token = _TICK.search(cell)
            if token is None:
                problems.append(f"{where}: default {default!r} not given (cell {cell!r})")
                continue
            try:
                value = yaml.safe_load(token.group(1))
            except yaml.YAMLError:
                value = token.group(1)
            if isinstance(value, str) and isinstance(default, int | float) and "/" in value:
                num, den = value.split("/", 1)  # 1/7
                value = float(num) / float(den)
            if not _same(value, default):
                problems.append(f"{where}: documented default {value!r}, model {default!r}")
    return problems


def undocumented(fields: dict[str, dict[str, Any]], docs: dict) -> list[str]:
    return [
        dotted(key, name)
        for key, names in fields.items()
        for name in names
        if name not in docs.get(key, {})
    ]


# -- tests -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def docs() -> dict[str, dict[str, str | None]]:
    return documented(DOC.read_text(encoding="utf-8"))


def test_the_walk_reaches_every_kind_and_path_type():
    keys = set(sections())
    for tag in ("line", "circle", "rectangle", "figure_eight", "waypoints"):
        assert f"leader.path[{tag}]" in keys
    for tag in ("virtual", "aircraft"):
        assert f"leader[{tag}]" in keys
    from testbed.faults import FAULT_KINDS

    assert {f"faults[{kind}]" for kind in FAULT_KINDS} <= keys
    assert {"agents[]", "agents[].initial", "environment.wind.gusts[]", "autopilot.params"} <= keys


def test_every_field_is_documented(docs):
    missing = undocumented(schema_fields(), docs)
    assert not missing, "docs/scenarios.md does not document: " + ", ".join(missing)


def test_every_documented_field_exists(docs):
    fields = schema_fields()
    stale = [
        dotted(key, name)
        for key, names in docs.items()
        for name in names
        if name not in fields.get(key, {})
    ]
    assert not stale, "docs/scenarios.md documents fields the schema lacks: " + ", ".join(stale)


def test_documented_defaults_are_the_models(docs):
    problems = default_problems(schema_fields(), docs)
    assert not problems, "\n".join(problems)


def test_a_new_field_is_caught(docs):
    """The check is not vacuous: a field added to the schema and not to the reference fails."""
    from testbed import scenario as sc

    env = create_model("EnvWithNew", __base__=sc.Environment, brand_new_knob_m=(float, 1.0))
    grown = create_model(
        "ScenarioWithNew", __base__=Scenario, new_top_level=(int, 0), environment=(env, env())
    )
    missing = undocumented(schema_fields(grown), docs)
    assert missing == ["new_top_level", "environment.brand_new_knob_m"]
