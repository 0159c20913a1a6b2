"""Fuzz the scenario loader: any YAML either builds or raises a ScenarioError naming the file.

Two generators feed :func:`testbed.build.load_and_build` through a real file: arbitrary YAML-able
trees (mostly mappings keyed by real field names, so validation gets past the first level), and
valid scenarios with one to three random mutations (a node replaced, a key inserted, a key or
list entry deleted, a list entry appended). Anything other than a :class:`Built` or a
:class:`ScenarioError` is a bug: the CLI would print a traceback instead of ``error: ...``.

NumPy RuntimeWarnings are ignored here (pytest makes them errors): they are not exceptions for a
user of the CLI. Scenarios that validate but overflow are pinned as xfail files in
``tests/bad_inputs`` (leader_line_direction_subnormal, leader_circle_radius_tiny).
"""

from __future__ import annotations

import copy
import math
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from testbed.build import Built, load_and_build
from testbed.errors import ScenarioError
from testbed.scenario import shipped_scenarios

FUZZ_SETTINGS = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

COMPACT = {
    "name": "fuzz_base",
    "duration_s": 2,
    "plant": "unicycle",
    "dimension": 2,
    "rates_hz": {"physics": 100, "control": 10},
    "leader": {"kind": "virtual", "path": {"type": "line", "speed_mps": 15, "direction": [1, 1]}},
    "agents": [
        {
            "id": "a",
            "offset_m": [0, 20],
            "alpha": [2, 3],
            "speed_limits_mps": [5, 30],
            "initial": {"position_m": [0, 0], "speed_mps": 14, "heading_deg": 10},
        },
        {"id": "b", "offset_m": [-20, 0], "initial": {"position_m": [5, -30], "speed_mps": 16}},
        {
            "id": "c",
            "offset_m": [-20, 40],
            "gamma": 2,
            "initial": {"position_m": [-9, 40], "speed_mps": 15},
        },
    ],
    "formation": {
        "edges": [["a", "b"], ["b", "c"]],
        "beta": {"a": {"b": 5}, "b": {"c": [1, 2]}},
        "speed_model": {"f_per_s": -0.4, "g_per_s": 0.4},
    },
    "metrics": {"convergence_threshold_m": 5, "steady_after_s": 1},
}

BASES = [
    COMPACT,
    *(yaml.safe_load(p.read_text()) for p in sorted(shipped_scenarios().glob("*.yaml"))),
]


def _keys_of(tree: Any) -> Iterator[str]:
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield key
            yield from _keys_of(value)
    elif isinstance(tree, list):
        for value in tree:
            yield from _keys_of(value)


FIELD_NAMES = sorted(
    {k for base in BASES for k in _keys_of(base)}
    | {"circle", "rectangle", "line", "start_m", "direction", "length_m", "width_m"}
    | {"corner_radius_m", "center_m", "altitude_m", "clockwise", "autopilot", "gps", "network"}
    | {"origin", "lat_deg", "lon_deg", "alt_m", "speed_limits_mps", "pitch_deg", "uav1", "uav2"}
)

SPECIAL_NUMBERS = [
    0,
    -1,
    1,
    2,
    3,
    0.5,
    -0.0,
    1e-320,
    1e-300,
    1e300,
    -1e300,
    1e7,
    1e9 + 1,
    2**63,
    10**400,
    math.inf,
    -math.inf,
    math.nan,
]

texts = st.text(st.characters(exclude_categories=("Cs",)), max_size=12)
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(),
    st.sampled_from(SPECIAL_NUMBERS),
    texts,
    st.sampled_from([*FIELD_NAMES, "unicycle", "virtual", "jsbsim", ".inf", "1e300"]),
)
keys = st.one_of(st.sampled_from(FIELD_NAMES), texts, st.integers(-3, 3), st.none(), st.booleans())
trees = st.recursive(
    scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=4),
        st.dictionaries(keys, children, max_size=5),
    ),
    max_leaves=25,
)
top_level = st.one_of(trees, st.dictionaries(keys, trees, max_size=12))


def _paths(tree: Any, prefix: tuple = ()) -> Iterator[tuple]:
    """Every node below the root, as a tuple of keys and indices."""
    items = tree.items() if isinstance(tree, dict) else enumerate(tree)
    for key, value in items:
        yield (*prefix, key)
        if isinstance(value, dict | list):
            yield from _paths(value, (*prefix, key))


def _containers(tree: Any, prefix: tuple = ()) -> Iterator[tuple]:
    """Every dict or list node, the root included."""
    yield prefix
    items = tree.items() if isinstance(tree, dict) else enumerate(tree)
    for key, value in items:
        if isinstance(value, dict | list):
            yield from _containers(value, (*prefix, key))


def _at(tree: Any, path: tuple) -> Any:
    for key in path:
        tree = tree[key]
    return tree


@st.composite
def mutated_scenarios(draw: st.DrawFn) -> Any:
    tree = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["replace", "replace", "insert", "delete", "append"]))
        if kind in ("replace", "delete"):
            paths = list(_paths(tree))
            if not paths:
                continue
            path = draw(st.sampled_from(paths))
            parent = _at(tree, path[:-1])
            if kind == "delete":
                del parent[path[-1]]
            else:
                parent[path[-1]] = draw(st.one_of(scalars, trees))
        else:
            where = _at(tree, draw(st.sampled_from(list(_containers(tree)))))
            value = draw(st.one_of(scalars, trees))
            if isinstance(where, dict):
                where[draw(keys)] = value
            else:
                where.append(value)
    return tree


def check_loads(tree: Any) -> None:
    """Write ``tree`` as YAML and load it: a Built or a ScenarioError, nothing else."""
    text = yaml.safe_dump(tree, sort_keys=False, allow_unicode=True)
    note(text)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.yaml"
        path.write_text(text, encoding="utf-8")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            try:
                built = load_and_build(str(path))
            except ScenarioError as exc:
                message = str(exc)
                note(message)
                assert message.startswith(str(path)), message
                assert len(message.splitlines()) == 1, message  # the CLI prints one line
                return
    assert isinstance(built, Built)


@FUZZ_SETTINGS
@given(top_level)
def test_random_trees_load_or_fail_cleanly(tree: Any) -> None:
    check_loads(tree)


@FUZZ_SETTINGS
@given(mutated_scenarios())
def test_mutated_scenarios_load_or_fail_cleanly(tree: Any) -> None:
    check_loads(tree)


def test_bases_are_valid() -> None:
    """The mutation bases themselves build (so mutations start from valid scenarios)."""
    for base in BASES:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "base.yaml"
            path.write_text(yaml.safe_dump(base, sort_keys=False), encoding="utf-8")
            assert isinstance(load_and_build(str(path)), Built)
