"""Sweep files: which variants of a scenario a batch runs, expanded into validated run specs.

A sweep file is YAML with up to five sections; it needs ``grid``, ``zip`` and/or ``random``::

    name: latency_loss              # optional; default the file stem
    description: what it shows      # optional
    seeds: 5                        # optional; like --seeds 5 (--seeds on the command line wins)
    grid:                           # cartesian product of lists, one axis per path
      environment.network.latency_ms: [0, 50, 100, 200]
      environment.network.loss: [0.0, 0.1, 0.3]
    zip:                            # paths varied together: one axis per group, equal lengths
      - agents.uav1.aircraft: [skywalker_x8, skywalker_x8_gryte2018]
        agents.uav2.aircraft: [skywalker_x8, skywalker_x8_gryte2018]
    random:                         # Monte Carlo samples, combined with the grid as a product
      samples: 16
      seed: 7                       # the sampling seed: numpy Generator(PCG64(seed)); default 0
      params:
        formation.gamma: {uniform: [0.5, 2.0]}              # low, high (low < high)
        environment.wind.speed_mps: {normal: [2.0, 0.5]}    # mean, sigma (sigma >= 0)
        agents.uav1.aircraft: {choice: [skywalker_x8, skywalker_x8_gryte2018]}

Paths are ``--set`` paths (:func:`testbed.scenario.apply_override`): mapping keys, list indices
or agent ids (``agents.uav1.alpha``); values are any YAML value the field accepts (a per-axis
gain is a list: ``agents.uav1.alpha: [[105, 105, 31.5], [52.5, 52.5, 15.75]]``). ``zip`` may
also be a single mapping (one group). A path appears once in the whole file, no path lies inside
another, and ``seed`` is not swept (the run seed comes from ``--seeds``; ``random.seed`` is the
sampling seed; ``environment.seeds.*`` may be swept). NaN and infinities are refused (sweep
``null`` where a field allows it, e.g. no speed limits).

Order (deterministic): for each scenario, the grid points (the axes in file order, the last
varying fastest, like nested loops), for each grid point every random sample, for each sample
the seeds ``s0 .. s0+N-1`` (``s0`` the scenario's seed; only ``s0`` without ``--seeds``).
Random draws: each parameter in file order takes a block of ``samples`` draws from one stream,
so appending a parameter leaves the earlier ones' values unchanged.

:func:`expand` reads, validates and builds every run up front (:func:`testbed.build.build` once
per point: the build does not depend on the seed), so a bad point stops the batch before
anything runs; a batch of more than :data:`MAX_RUNS` runs is refused before anything is
expanded (the product of the axis sizes, samples, seeds and scenarios is computed first), and
the YAML itself is bounded by :func:`testbed.scenario.load_yaml` (aliases counted at every use,
:data:`testbed.limits.MAX_YAML_NODES`). Every error is a :class:`ScenarioError` naming the
sweep file, its field (``grid.environment.network.loss``, ``zip[0].leader.aircraft``,
``random.params.formation.gamma``) and its line. Two runs that resolve to the same scenario
(equal run ids) are an error.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from testbed.build import build
from testbed.errors import ScenarioError, show
from testbed.scenario import (
    Scenario,
    apply_override,
    check_fields,
    line_of,
    load_yaml,
    override_loc,
    resolve_scenario_path,
    shipped_scenarios,
    validate_data,
)

SECTIONS = ("name", "description", "seeds", "grid", "zip", "random")
RANDOM_KEYS = ("samples", "seed", "params")
DISTRIBUTIONS = ("uniform", "normal", "choice")
MAX_SEED = 2**63 - 1
#: Runs one batch may expand to (scenarios x points x seeds), checked before anything is
#: expanded: 100 000 runs of the shortest scenarios are already days of work on a few cores.
MAX_RUNS = 100_000
#: Seeds per point (``--seeds``, ``seeds:``), and samples of ``random`` (each at most MAX_RUNS).
MAX_SEEDS = MAX_SAMPLES = MAX_RUNS
_PATH = re.compile(r"[A-Za-z0-9_\-]+(?:\.[A-Za-z0-9_\-]+)*")
_NAME = re.compile(r"[A-Za-z0-9_.\-]{1,100}")


# ---------------------------------------------------------------------------------------------
# The parsed sweep


@dataclass(frozen=True)
class Setting:
    """One swept value of one point: ``path`` gets ``value``; ``field`` and ``line`` say where
    in the sweep file it came from (for errors)."""

    path: str
    value: Any
    field: str
    line: int | None = None


@dataclass(frozen=True)
class Axis:
    """One grid dimension: a ``grid`` path, or a ``zip`` group of paths varied together.

    ``entries[k]`` is the k-th step of the axis: one :class:`Setting` per path.
    """

    entries: tuple[tuple[Setting, ...], ...]

    @property
    def paths(self) -> tuple[str, ...]:
        """The scenario paths this axis varies."""
        return tuple(s.path for s in self.entries[0])


@dataclass(frozen=True)
class Distribution:
    """A random parameter: ``kind`` is uniform (low, high), normal (mean, sigma) or choice."""

    path: str
    kind: str
    args: tuple[Any, ...]
    field: str
    line: int | None = None

    def draw(self, rng: np.random.Generator, n: int) -> list[Any]:
        """``n`` values (plain Python floats, or copies of the choice values)."""
        if self.kind == "uniform":
            return rng.uniform(self.args[0], self.args[1], n).tolist()
        if self.kind == "normal":
            return rng.normal(self.args[0], self.args[1], n).tolist()
        picks = rng.integers(0, len(self.args), n).tolist()
        return [copy.deepcopy(self.args[k]) for k in picks]


@dataclass(frozen=True)
class RandomSpec:
    """The ``random`` section: ``samples`` draws of every parameter from ``PCG64(seed)``."""

    samples: int
    seed: int
    params: tuple[Distribution, ...]


@dataclass(frozen=True)
class Sweep:
    """A parsed, checked sweep file (see the module docstring for the format)."""

    source: str
    name: str
    description: str = ""
    axes: tuple[Axis, ...] = ()
    random: RandomSpec | None = None
    seeds: int | None = None

    @property
    def paths(self) -> tuple[str, ...]:
        """Every swept path, grid and zip axes first, then the random parameters."""
        grid = tuple(p for axis in self.axes for p in axis.paths)
        return grid + tuple(d.path for d in (self.random.params if self.random else ()))

    def grid_points(self) -> list[tuple[Setting, ...]]:
        """The cartesian product of the axes (file order, the last axis fastest); ``[()]``
        without axes."""
        return [
            tuple(s for entry in combo for s in entry)
            for combo in itertools.product(*(axis.entries for axis in self.axes))
        ]

    def random_samples(self) -> list[tuple[Setting, ...]]:
        """The Monte Carlo samples (same values on every call); ``[()]`` without ``random``."""
        if self.random is None:
            return [()]
        rng = np.random.Generator(np.random.PCG64(self.random.seed))
        n = self.random.samples
        columns = [
            [Setting(d.path, v, d.field, d.line) for v in d.draw(rng, n)]
            for d in self.random.params
        ]
        return [tuple(col[k] for col in columns) for k in range(n)]

    def points(self) -> list[tuple[Setting, ...]]:
        """Every point: each grid point x each random sample (grid outer)."""
        samples = self.random_samples()
        return [g + r for g in self.grid_points() for r in samples]

    def __len__(self) -> int:
        """The number of points (without scenarios and seeds)."""
        n = math.prod(len(axis.entries) for axis in self.axes)
        return n * (self.random.samples if self.random else 1)


# ---------------------------------------------------------------------------------------------
# Reading


def shipped_sweeps() -> Path:
    """The folder of sweeps installed with the package (``scenarios/sweeps``)."""
    return shipped_scenarios() / "sweeps"


def resolve_sweep_path(name_or_path: str | Path) -> Path:
    """A path as given, or the name of a shipped sweep (``latency_loss``)."""
    path = Path(name_or_path)
    text = str(name_or_path)
    if path.is_file() or path.suffix in (".yaml", ".yml") or "/" in text:
        return path
    shipped = shipped_sweeps() / f"{text}.yaml"
    return shipped if shipped.exists() else path


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file (a path, or a shipped sweep's name)."""
    path = resolve_sweep_path(path)
    source = str(path)
    data, node = load_yaml(path)
    return SweepParser(source, node).sweep(data, path.stem)


class SweepParser:
    """Checks the sweep data; every failure names the sweep file, the field and the line."""

    def __init__(self, source: str, node: yaml.Node | None) -> None:
        self.source = source
        self.node = node
        self.seen: dict[str, str] = {}  # path -> field that sweeps it

    def fail(self, loc: tuple[Any, ...], field: str | None, message: str) -> ScenarioError:
        return ScenarioError(self.source, field, message, line_of(self.node, loc) if loc else None)

    def sweep(self, data: Any, stem: str) -> Sweep:
        if not isinstance(data, dict):
            raise self.fail((), None, "a sweep must be a YAML mapping with grid, zip and/or random")
        for key in data:
            if key not in SECTIONS:
                raise self.fail(
                    (key,), str(key), f"unknown field (expected one of {', '.join(SECTIONS)})"
                )
        name = data.get("name", stem)
        if "name" in data and not (isinstance(name, str) and _NAME.fullmatch(name)):
            raise self.fail(
                ("name",), "name", "expected 1-100 letters, digits, '_', '-' or '.', got "
                f"{show_value(name)}",
            )  # fmt: skip
        description = data.get("description", "")
        if not isinstance(description, str):
            raise self.fail(("description",), "description", "expected text")
        seeds = data.get("seeds")
        if "seeds" in data:
            seeds = self.whole(data["seeds"], ("seeds",), "seeds", 1, MAX_SEEDS)
        axes: list[Axis] = []
        random = None
        for key, value in data.items():  # file order: the axes' order
            if key == "grid":
                axes.extend(self.grid(value))
            elif key == "zip":
                axes.extend(self.zip(value))
            elif key == "random":
                random = self.random(value)
        if not axes and random is None:
            raise self.fail((), None, "a sweep needs a grid, zip or random section")
        return Sweep(self.source, name, description, tuple(axes), random, seeds)

    # -- sections -------------------------------------------------------------------------------

    def grid(self, grid: Any) -> list[Axis]:
        if not isinstance(grid, dict) or not grid:
            raise self.fail(
                ("grid",), "grid", "expected a mapping of scenario paths to lists of values, "
                "e.g. environment.network.loss: [0.0, 0.1]",
            )  # fmt: skip
        axes = []
        for path, values in grid.items():
            where = f"grid.{path}"
            self.path(path, ("grid", path), where)
            items = self.values(values, ("grid", path), where)
            settings = [
                Setting(path, v, where, line_of(self.node, ("grid", path, k)))
                for k, v in enumerate(items)
            ]
            self.no_repeats([(s,) for s in settings], ("grid", path), where)
            axes.append(Axis(tuple((s,) for s in settings)))
        return axes

    def zip(self, value: Any) -> list[Axis]:
        if isinstance(value, dict):
            groups: list[tuple[Any, tuple[Any, ...], str]] = [(value, ("zip",), "zip")]
        elif isinstance(value, list) and value:
            groups = [(g, ("zip", k), f"zip[{k}]") for k, g in enumerate(value)]
        else:
            raise self.fail(
                ("zip",), "zip", "expected a list of groups (mappings of paths to lists of "
                "equal length, varied together)",
            )  # fmt: skip
        axes = []
        for group, loc, where in groups:
            if not isinstance(group, dict) or not group:
                raise self.fail(
                    loc, where, "expected a mapping of scenario paths to lists of equal length"
                )
            columns: list[list[Setting]] = []
            first = None
            for path, values in group.items():
                here = f"{where}.{path}"
                self.path(path, (*loc, path), here)
                items = self.values(values, (*loc, path), here)
                if first is None:
                    first = (here, len(items))
                elif len(items) != first[1]:
                    raise self.fail(
                        (*loc, path), here, f"has {_count(len(items))} but {first[0]} has "
                        f"{_count(first[1])}: the lists of a zip group vary together and "
                        "need equal length",
                    )  # fmt: skip
                columns.append(
                    [
                        Setting(path, v, here, line_of(self.node, (*loc, path, k)))
                        for k, v in enumerate(items)
                    ]
                )
            entries = [tuple(col[k] for col in columns) for k in range(len(columns[0]))]
            self.no_repeats(entries, loc, where)
            axes.append(Axis(tuple(entries)))
        return axes

    def random(self, section: Any) -> RandomSpec:
        loc = ("random",)
        if not isinstance(section, dict):
            raise self.fail(loc, "random", "expected a mapping with samples, seed and params")
        for key in section:
            if key not in RANDOM_KEYS:
                raise self.fail(
                    (*loc, key), f"random.{key}",
                    f"unknown field (expected one of {', '.join(RANDOM_KEYS)})",
                )  # fmt: skip
        if "samples" not in section:
            raise self.fail(loc, "random.samples", "required field is missing")
        samples = self.whole(section["samples"], (*loc, "samples"), "random.samples", 1,
                             MAX_SAMPLES)  # fmt: skip
        seed = self.whole(section.get("seed", 0), (*loc, "seed"), "random.seed", 0, MAX_SEED)
        params = section.get("params")
        if not isinstance(params, dict) or not params:
            raise self.fail(
                (*loc, "params") if "params" in section else loc, "random.params",
                "expected a mapping of scenario paths to distributions, e.g. "
                "formation.gamma: {uniform: [0.5, 2.0]}",
            )  # fmt: skip
        dists = [self.distribution(path, spec) for path, spec in params.items()]
        return RandomSpec(samples, seed, tuple(dists))

    def distribution(self, path: Any, spec: Any) -> Distribution:
        loc = ("random", "params", path)
        where = f"random.params.{path}"
        self.path(path, loc, where)
        line = line_of(self.node, loc)
        usage = "{uniform: [low, high]}, {normal: [mean, sigma]} or {choice: [values...]}"
        if not isinstance(spec, dict) or len(spec) != 1:
            raise self.fail(
                loc, where, f"expected one distribution: {usage}, got {show_value(spec)}"
            )
        ((kind, args),) = spec.items()
        if kind not in DISTRIBUTIONS:
            raise self.fail(
                loc, where, f"unknown distribution {show_value(kind)} (expected {usage})"
            )
        if kind == "choice":
            items = self.choices(path, args, (*loc, kind), where)
            return Distribution(path, kind, tuple(items), where, line)
        names = ("low", "high") if kind == "uniform" else ("mean", "sigma")
        shape = f"{kind} needs [{', '.join(names)}]"
        self.pair(args, loc, where, shape)
        a, b = float(args[0]), float(args[1])
        if kind == "uniform" and not a < b:
            raise self.fail(loc, where, f"{shape} with low < high, got [{a:g}, {b:g}]")
        if kind == "normal" and b < 0:
            raise self.fail(loc, where, f"{shape} with sigma >= 0, got sigma {b:g}")
        if max(abs(a), abs(b)) > 1e300 or (kind == "uniform" and not math.isfinite(b - a)):
            raise self.fail(loc, where, f"{shape}: values too large")
        return Distribution(path, kind, (a, b), where, line)

    # -- pieces ---------------------------------------------------------------------------------

    def path(self, path: Any, loc: tuple[Any, ...], where: str) -> None:
        """A dotted scenario path, not swept elsewhere in the file and not inside another."""
        if not isinstance(path, str) or not _PATH.fullmatch(path):
            raise self.fail(
                loc, where, f"{show_value(path)} is not a scenario path: dotted field names, list "
                "indices or agent ids, e.g. agents.uav1.alpha",
            )  # fmt: skip
        if path == "seed":
            raise self.fail(
                loc, where, "the run seed is not swept: use --seeds N (or seeds: N) for seeds "
                "s0..s0+N-1; random.seed is the sampling seed",
            )  # fmt: skip
        for other, other_field in self.seen.items():
            if other == path:
                raise self.fail(loc, where, f"duplicate path: {other_field} sweeps it already")
            if path.startswith(other + ".") or other.startswith(path + "."):
                raise self.fail(
                    loc, where, f"overlaps {other_field}: one path lies inside the other, so "
                    "the result would depend on the order",
                )  # fmt: skip
        self.seen[path] = where

    def values(self, values: Any, loc: tuple[Any, ...], where: str, what: str = "") -> list[Any]:
        """A non-empty list of plain, finite YAML values that survive a ``--set`` round trip."""
        label = f"{what} needs a" if what else "expected a"
        if not isinstance(values, list):
            raise self.fail(loc, where, f"{label} list of values, got {show_value(values)}")
        if not values:
            raise self.fail(loc, where, "empty list: give at least one value")
        for k, v in enumerate(values):
            problem = _plain_problem(v)
            if problem is None:
                try:
                    format_value(v)
                except ValueError as exc:
                    problem = str(exc)
            if problem is not None:
                raise self.fail((*loc, k), where, f"entry {k}: {problem}")
        return values

    def choices(self, path: str, args: Any, loc: tuple[Any, ...], where: str) -> list[Any]:
        """The values of a ``choice`` of ``path`` (:meth:`values`, no two equal)."""
        items = self.values(args, loc, where, what="choice")
        self.no_repeats([(Setting(path, v, where),) for v in items], loc, where)
        return items

    def pair(self, args: Any, loc: tuple[Any, ...], where: str, shape: str) -> list[Any]:
        """``args`` as a list of two finite numbers (``shape`` opens each error: ``uniform needs
        [low, high]``)."""
        if not isinstance(args, list) or len(args) != 2:
            raise self.fail(loc, where, f"{shape}, got {show_value(args)}")
        for v in args:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise self.fail(loc, where, f"{shape} (numbers), got {show_value(args)}")
            if not math.isfinite(v):
                raise self.fail(loc, where, f"{shape}: NaN and infinities are not allowed")
        return args

    def no_repeats(self, entries: list[tuple[Setting, ...]], loc: tuple[Any, ...], where: str):
        """Equal steps of an axis would be equal runs."""
        first: dict[str, int] = {}
        for k, entry in enumerate(entries):
            key = json.dumps([s.value for s in entry], sort_keys=True)
            if key in first:
                shown = ", ".join(format_value(s.value) for s in entry)
                raise self.fail(
                    (*loc, k) if len(entry) == 1 else loc, where,
                    f"entries {first[key]} and {k} repeat the value {shown}: they would be the "
                    "same run",
                )  # fmt: skip
            first[key] = k

    def whole(self, value: Any, loc: tuple[Any, ...], where: str, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(loc, where, f"expected a whole number, got {show_value(value)}")
        if not low <= value <= high:
            raise self.fail(loc, where, f"must be at least {low} and at most {high}, got {value}")
        return value


def _plain_problem(value: Any) -> str | None:
    """Why ``value`` is not a plain finite JSON-like YAML value (None when it is)."""
    if value is None or isinstance(value, bool | int | str):
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else "NaN and infinities are not allowed"
    if isinstance(value, list):
        return next((p for p in map(_plain_problem, value) if p), None)
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            return "mapping keys must be text"
        return next((p for p in map(_plain_problem, value.values()) if p), None)
    return f"a {type(value).__name__} is not a plain YAML value (quote it to make it text)"


def _count(n: int) -> str:
    return f"{n} value" if n == 1 else f"{n} values"


def show_value(value: Any) -> str:
    """A value in an error message: bounded in time and length (:func:`testbed.errors.show`)."""
    return show(value, 60)


def format_value(value: Any) -> str:
    """``value`` as one line of YAML flow that loads back exactly (the text after ``=``)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 30, allow_unicode=True)
    text = text.strip()
    if text.endswith("\n..."):
        text = text[: -len("\n...")].strip()
    if "\n" in text or "\r" in text:
        raise ValueError(f"{show_value(value)} cannot be written as a one-line --set value")
    try:
        back = yaml.safe_load(text)
    except yaml.YAMLError:
        back = None
    if json.dumps(back, sort_keys=True) != json.dumps(value, sort_keys=True):
        raise ValueError(f"{show_value(value)} does not survive a YAML round trip")
    return text


def format_override(path: str, value: Any) -> str:
    """The ``path=value`` override of one swept value."""
    return f"{path}={format_value(value)}"


# ---------------------------------------------------------------------------------------------
# Expanding


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch, validated.

    ``run_id``: the first 16 hex digits of the SHA-256 of the resolved scenario's JSON (after
    overrides and seed), so equal resolved runs get equal ids whatever file they came from.
    ``overrides`` are every ``path=value`` of the run, the batch's own (``--set``) first, then
    the swept ones: ``load_and_build(scenario, list(overrides), seed)`` rebuilds the run.
    ``swept`` maps each swept path to its value (JSON-serialisable); ``index`` is the run's
    position in the batch.
    """

    run_id: str
    scenario: str
    scenario_name: str
    seed: int
    overrides: tuple[str, ...]
    swept: dict[str, Any] = field(hash=False)
    index: int


def run_id_of(scenario: Scenario) -> str:
    """The run id of a validated scenario (with its seed and overrides applied)."""
    return hashlib.sha256(scenario.model_dump_json().encode()).hexdigest()[:16]


@dataclass
class BaseScenario:
    """A scenario as given, read once: its data after the batch's overrides, validated."""

    given: str
    source: str
    data: dict[str, Any]
    node: yaml.Node | None
    seed: int

    @classmethod
    def read(cls, given: str, base_overrides: Sequence[str]) -> BaseScenario:
        """As :func:`testbed.scenario.read_scenario` + build: errors are the scenario's own."""
        path = resolve_scenario_path(given)
        source = str(path)
        data, node = load_yaml(path)
        if not isinstance(data, dict):
            raise ScenarioError(source, None, "a scenario must be a YAML mapping of fields")
        data.setdefault("name", path.stem)
        for item in base_overrides:
            apply_override(data, item)
        scenario = validate_data(copy.deepcopy(data), source, node)
        check_fields(scenario, source, node)
        build(scenario, source, node)
        return cls(given, source, data, node, scenario.seed)

    def loc_of(self, path: str) -> str:
        """A sweep path as the scenario's errors name it (``agents.uav1.alpha`` ->
        ``agents[0].alpha``)."""
        return override_loc(path, self.data)


def expand(
    scenarios: Sequence[str],
    sweep: Sweep | None = None,
    seeds: int | None = None,
    base_overrides: Sequence[str] = (),
) -> list[RunSpec]:
    """Every run of a batch, validated: scenarios x sweep points x seeds, in that order.

    ``seeds`` None takes the sweep's ``seeds`` (if any), else each scenario's own seed only;
    ``seeds`` N runs seeds s0 .. s0+N-1 with s0 the scenario's seed (after ``base_overrides``,
    the ``--set`` overrides of every run). Raises :class:`ScenarioError` on the first bad point
    (naming the sweep file and field) or on two runs that resolve to the same scenario.
    """
    if isinstance(scenarios, str):
        scenarios = [scenarios]
    if not scenarios:
        raise ScenarioError("testbed batch", None, "give at least one scenario")
    n_seeds = seeds if seeds is not None else (sweep.seeds if sweep is not None else None)
    if n_seeds is not None and (isinstance(n_seeds, bool) or not isinstance(n_seeds, int)):
        raise ScenarioError("--seeds", None, f"expected a whole number, got {n_seeds!r}")
    if n_seeds is not None and n_seeds < 1:
        raise ScenarioError("--seeds", None, f"must be >= 1, got {n_seeds}")
    if n_seeds is not None and n_seeds > MAX_SEEDS:
        raise ScenarioError("--seeds", None, f"at most {MAX_SEEDS}, got {n_seeds}")
    n_points = len(sweep) if sweep is not None else 1
    total = len(scenarios) * n_points * (n_seeds or 1)
    if total > MAX_RUNS:
        raise ScenarioError(
            sweep.source if sweep is not None else "--seeds", None,
            f"the batch would be {total} runs ({len(scenarios)} scenario(s) x {n_points} "
            f"point(s) x {n_seeds or 1} seed(s)), more than the {MAX_RUNS} a batch may have; "
            "split it into several batches",
        )  # fmt: skip
    base_overrides = list(base_overrides)
    if sweep is not None:
        fields = {s.path: s.field for axis in sweep.axes for s in axis.entries[0]}
        fields.update({d.path: d.field for d in (sweep.random.params if sweep.random else ())})
        check_base_overrides(base_overrides, fields, f"swept by {sweep.source}")
    points = sweep.points() if sweep is not None else [()]
    texts = [tuple(format_override(s.path, s.value) for s in point) for point in points]

    specs: list[RunSpec] = []
    by_id: dict[str, tuple[RunSpec, tuple[Setting, ...]]] = {}
    for given in scenarios:
        base = BaseScenario.read(given, base_overrides)
        if n_seeds is None:
            seed_list = [base.seed]
        else:
            seed_list = list(range(base.seed, base.seed + n_seeds))
            if seed_list[-1] > MAX_SEED:
                raise ScenarioError(
                    "--seeds", None, f"seeds {base.seed}..{seed_list[-1]} of {given} go past "
                    f"the largest seed {MAX_SEED}",
                )  # fmt: skip
        for k, (point, sweep_texts) in enumerate(zip(points, texts, strict=True)):
            data = copy.deepcopy(base.data)
            for setting, text in zip(point, sweep_texts, strict=True):
                try:
                    apply_override(data, text)
                except ScenarioError as exc:
                    assert sweep is not None
                    inner = f"{base.source}: {exc.field}: {exc.message}"
                    raise _sweep_error(sweep, setting, f"not a scenario field ({inner})") from None
            overrides = (*base_overrides, *sweep_texts)
            swept = {s.path: copy.deepcopy(s.value) for s in point}
            for j, seed in enumerate(seed_list):
                data["seed"] = seed
                try:
                    scenario = validate_data(data, base.source, base.node)
                    check_fields(scenario, base.source, base.node)
                    if j == 0:  # the build does not depend on the seed
                        build(scenario, base.source, base.node)
                except ScenarioError as exc:
                    raise _point_error(exc, sweep, point, k, base) from None
                spec = RunSpec(
                    run_id=run_id_of(scenario),
                    scenario=given,
                    scenario_name=scenario.name,
                    seed=seed,
                    overrides=overrides,
                    swept=copy.deepcopy(swept),
                    index=len(specs),
                )
                if spec.run_id in by_id:
                    raise _duplicate_error(*by_id[spec.run_id], spec, point, sweep, base)
                by_id[spec.run_id] = (spec, point)
                specs.append(spec)
    return specs


def check_base_overrides(base_overrides: Sequence[str], fields: dict[str, str], by: str) -> None:
    """A ``--set`` (``base_overrides``: ``path=value`` items) on a path that a sweep or a search
    also sets, or inside one or above one, would be silently overwritten: ScenarioError on
    ``--set`` naming it, ``by`` (``swept by FILE``, ``an axis of FILE``) and the field that sets
    the path (``fields``: path -> field, in file order; the first clash is the one named)."""
    for item in base_overrides:
        path = item.split("=", 1)[0].strip()
        for swept, where in fields.items():
            if path == swept or path.startswith(swept + ".") or swept.startswith(path + "."):
                raise ScenarioError("--set", path, f"is also {by} ({where}); drop one of them")


def _sweep_error(sweep: Sweep, setting: Setting, message: str) -> ScenarioError:
    return ScenarioError(sweep.source, setting.field, message, setting.line)


def _point_error(
    exc: ScenarioError,
    sweep: Sweep | None,
    point: tuple[Setting, ...],
    k: int,
    base: BaseScenario,
) -> ScenarioError:
    """A scenario's error at one sweep point, attributed to the swept value that caused it."""
    if sweep is None or not point:
        return exc
    if exc.field == "seed" and exc.source == base.source:
        return ScenarioError("--seeds", None, f"{base.given}: {exc.message}")
    best: tuple[int, Setting] | None = None
    err = exc.field or ""
    for setting in point:
        loc = base.loc_of(setting.path)
        if err == loc:
            rank = 3 * 1000 + len(loc)
        elif err.startswith((loc + ".", loc + "[")):
            rank = 2 * 1000 + len(loc)  # inside the swept value
        elif loc.startswith((err + ".", err + "[")) and err:
            rank = 1 * 1000 + len(loc)  # at a section the swept path lies in
        else:
            continue
        if best is None or rank > best[0]:
            best = (rank, setting)
    if best is None:
        shown = ", ".join(format_override(s.path, s.value) for s in point)
        return ScenarioError(
            sweep.source, None, f"point {k} ({shown}) is not a valid run of {base.given}: {exc}"
        )
    setting = best[1]
    if best[0] // 1000 != 2 and exc.message.startswith("unknown field"):
        return _sweep_error(sweep, setting, f"not a scenario field ({exc})")
    value = format_value(setting.value)
    return _sweep_error(sweep, setting, f"{value} is not valid for {base.given} ({exc})")


def _duplicate_error(
    first: RunSpec,
    first_point: tuple[Setting, ...],
    second: RunSpec,
    second_point: tuple[Setting, ...],
    sweep: Sweep | None,
    base: BaseScenario,
) -> ScenarioError:
    """Two runs of the batch resolve to the same scenario."""

    def describe(spec: RunSpec) -> str:
        swept = ", ".join(f"{p}={format_value(v)}" for p, v in spec.swept.items())
        return f"run {spec.index} ({spec.scenario} seed {spec.seed}{': ' if swept else ''}{swept})"

    a = {s.path: s for s in first_point}
    differ = [
        s
        for s in second_point
        if s.path in a and json.dumps(a[s.path].value) != json.dumps(s.value)
    ]
    message = (
        f"{describe(first)} and {describe(second)} resolve to "
        f"the same scenario (run id {second.run_id}); every run of a batch must differ"
    )
    if differ:
        message += f": the values of {', '.join(s.field for s in differ)} mean the same"
    elif sweep is not None and sweep.random is not None and first.scenario == second.scenario:
        message += ": random choice draws can repeat, sweep discrete values in grid or zip"
    elif first.scenario == second.scenario or first.scenario_name == second.scenario_name:
        message += " (a scenario given twice?)"
    source = sweep.source if sweep is not None else base.source
    field_ = ", ".join(s.field for s in differ) or None
    line = differ[0].line if differ else None
    return ScenarioError(source, field_, message, line)
