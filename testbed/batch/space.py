"""Search spaces: the axes ``testbed falsify`` searches, read from a space file and checked
against the scenario before anything runs.

A space file is YAML in the sweep-file syntax (:mod:`testbed.batch.sweep`: its ``random``
parameters' paths and distributions), with bounded axes only::

    name: paper_link_wind           # optional; default the file stem
    description: what it searches   # optional
    space:                          # scenario path -> one bounded axis
      environment.network.latency_ms: {uniform: [0, 3000]}    # low, high (floats, low < high)
      environment.network.loss: {uniform: [0.0, 0.9]}
      environment.network.burst: {uniform: [1, 10]}
      environment.wind.speed_mps: {uniform: [0, 10]}
      environment.wind.from_deg: {uniform: [0, 360]}
      faults.0.start_s: {uniform: [20, 60]}                   # a fault's start time
      agents.uav1.initial.position_m.0: {uniform: [-400, -360]}  # an initial position (north)
      environment.network.duplicate_lag_ticks: {integer: [1, 5]}  # low, high, both included
      environment.wind.turbulence: {choice: [none, light, moderate]}
      seed: {integer: [1, 1000]}                              # the run seed

Paths are ``--set`` paths (mapping keys, list indices, agent ids), checked as a sweep's are
(:meth:`testbed.batch.sweep.SweepParser.path`: well formed, given once, none inside another); only
here ``seed`` may be an axis (an ``integer`` one, within 0 .. 2^63 - 1). ``uniform`` draws a
float in [low, high], ``integer`` a whole number in [low, high], ``choice`` one of at least two
distinct values; ``normal`` (a sweep's) has no bounds, so it is refused here. A path into a list
entry (``faults.0.start_s``, ``environment.wind.gusts.0.speed_mps``) needs the entry in the
scenario, or given with ``--set``.

:func:`check_space` builds the scenario with each axis at its low and its high end (every value
of a ``choice``), the scenario's own validators deciding what is valid (a loss of 1.5, a negative
latency, a fault that starts after the run ends): an end passes when some point accepts it, the
other axes as the scenario has them, at their low ends, their high ends or their middles (a loss
of 0.9 is valid with the burst axis's long bursts, not with the scenario's own bursts of 2). The
error names the space file, the axis and the end. A combination inside the space that the
scenario still refuses is skipped by the search (testbed.batch.falsify). :func:`point_spec`
turns one point (a value per axis) into a validated
:class:`testbed.batch.sweep.RunSpec`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from testbed.batch.sweep import (
    MAX_SEED,
    BaseScenario,
    RunSpec,
    SweepParser,
    check_base_overrides,
    format_override,
    format_value,
    run_id_of,
    show_value,
)
from testbed.build import build
from testbed.errors import ScenarioError
from testbed.scenario import (
    apply_override,
    check_fields,
    line_of,
    load_yaml,
    shipped_scenarios,
    validate_data,
)

SECTIONS = ("name", "description", "space")
KINDS = ("uniform", "integer", "choice")
#: The most axes a space may have (a search over more is not one this budget can cover).
MAX_AXES = 64
SEED = "seed"
_USAGE = "{uniform: [low, high]}, {integer: [low, high]} or {choice: [values...]}"


@dataclass(frozen=True)
class SpaceAxis:
    """One bounded axis: ``path`` varies over ``uniform`` [low, high] (floats), ``integer``
    [low, high] (whole numbers, both ends included) or ``choice`` (``args`` the values).
    ``field`` and ``line`` say where in the space file it is (for errors)."""

    path: str
    kind: str
    args: tuple[Any, ...]
    field: str
    line: int | None = None

    def distribution(self) -> Any:
        """The axis as an Optuna distribution (a choice is over the indices of its values, so
        any YAML value can be a choice)."""
        from optuna.distributions import (
            CategoricalDistribution,
            FloatDistribution,
            IntDistribution,
        )

        if self.kind == "uniform":
            return FloatDistribution(float(self.args[0]), float(self.args[1]))
        if self.kind == "integer":
            return IntDistribution(int(self.args[0]), int(self.args[1]))
        return CategoricalDistribution(list(range(len(self.args))))

    def value(self, param: Any) -> Any:
        """The scenario value of the optimiser's parameter ``param`` (a float, an int, or the
        index of a choice)."""
        if self.kind == "uniform":
            return float(param)
        if self.kind == "integer":
            return int(param)
        return copy.deepcopy(self.args[int(param)])

    def ends(self) -> list[tuple[str, Any]]:
        """(label, value) of the values :func:`check_space` builds: low and high, or each
        choice."""
        if self.kind == "choice":
            return [(f"choice {k}", v) for k, v in enumerate(self.args)]
        return [("the low end", self.args[0]), ("the high end", self.args[1])]

    def describe(self) -> str:
        """``uniform [0, 3000]``, ``integer [1, 5]``, ``choice [none, light]``."""
        if self.kind == "choice":
            return f"choice [{', '.join(format_value(v) for v in self.args)}]"
        return f"{self.kind} [{self.args[0]:g}, {self.args[1]:g}]"

    def as_dict(self) -> dict[str, Any]:
        """For ``falsify.json``."""
        return {"path": self.path, "kind": self.kind, "args": list(self.args)}


@dataclass(frozen=True)
class Space:
    """A parsed, checked space file (see the module docstring)."""

    source: str
    name: str
    description: str
    axes: tuple[SpaceAxis, ...]

    @property
    def paths(self) -> tuple[str, ...]:
        return tuple(a.path for a in self.axes)

    def distributions(self) -> dict[str, Any]:
        """The Optuna distributions, by path (the parameter names of the search)."""
        return {a.path: a.distribution() for a in self.axes}

    def values(self, params: dict[str, Any]) -> dict[str, Any]:
        """The scenario values of the optimiser's parameters, by path (file order)."""
        return {a.path: a.value(params[a.path]) for a in self.axes}


def shipped_spaces() -> Path:
    """The folder of space files installed with the package (``scenarios/spaces``)."""
    return shipped_scenarios() / "spaces"


def resolve_space_path(name_or_path: str | Path) -> Path:
    """A path as given, or the name of a shipped space file (``paper_link_wind``)."""
    path = Path(name_or_path)
    if path.is_file() or path.suffix in (".yaml", ".yml") or "/" in str(name_or_path):
        return path
    shipped = shipped_spaces() / f"{name_or_path}.yaml"
    return shipped if shipped.exists() else path


def load_space(path: str | Path) -> Space:
    """Read and check a space file, a path or a shipped one's name (its own checks;
    :func:`check_space` checks it against a scenario). Raises :class:`ScenarioError` naming
    the file, the field and the line."""
    path = resolve_space_path(path)
    source = str(path)
    data, node = load_yaml(path)
    return _SpaceParser(source, node).space(data, path.stem)


class _SpaceParser(SweepParser):
    """The sweep parser's checks (paths, values, whole numbers, errors with lines), with the
    ``space`` section and its bounded distributions."""

    def space(self, data: Any, stem: str) -> Space:
        if not isinstance(data, dict):
            raise self.fail((), None, "a space file must be a YAML mapping with a space section")
        for key in data:
            if key not in SECTIONS:
                hint = (" (a sweep section: a search space has only 'space')"
                        if key in ("grid", "zip", "random", "seeds") else "")  # fmt: skip
                raise self.fail(
                    (key,), str(key), f"unknown field (expected one of {', '.join(SECTIONS)}){hint}"
                )
        name = data.get("name", stem)
        if "name" in data and not (isinstance(name, str) and 0 < len(name) <= 100):
            raise self.fail(("name",), "name", f"expected 1-100 characters, got {show_value(name)}")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise self.fail(("description",), "description", "expected text")
        section = data.get("space")
        if not isinstance(section, dict) or not section:
            raise self.fail(
                ("space",) if "space" in data else (), "space",
                "expected a mapping of scenario paths to bounded axes, e.g. "
                "environment.network.loss: {uniform: [0, 0.9]}",
            )  # fmt: skip
        if len(section) > MAX_AXES:
            raise self.fail(("space",), "space", f"{len(section)} axes, at most {MAX_AXES}")
        axes = tuple(self.axis(p, spec) for p, spec in section.items())
        return Space(self.source, str(name), description, axes)

    def axis(self, path: Any, spec: Any) -> SpaceAxis:
        loc = ("space", path)
        where = f"space.{path}"
        if path == SEED:
            if SEED in self.seen:
                raise self.fail(loc, where, "duplicate path")
            self.seen[SEED] = where
        else:
            self.path(path, loc, where)
        line = line_of(self.node, loc)
        if not isinstance(spec, dict) or len(spec) != 1:
            raise self.fail(loc, where, f"expected one axis: {_USAGE}, got {show_value(spec)}")
        ((kind, args),) = spec.items()
        if kind == "normal":
            raise self.fail(loc, where, "a search axis needs bounds: normal has none (use "
                            "uniform: [low, high])")  # fmt: skip
        if kind not in KINDS:
            raise self.fail(loc, where, f"unknown axis {show_value(kind)} (expected {_USAGE})")
        if path == SEED and kind != "integer":
            raise self.fail(loc, where, "the run seed is an integer axis: {integer: [low, high]}")
        if kind == "choice":
            items = self.choices(path, args, (*loc, kind), where)
            if len(items) < 2:
                raise self.fail(loc, where, "a choice needs at least two values (a fixed value "
                                "is --set PATH=VALUE)")  # fmt: skip
            return SpaceAxis(path, kind, tuple(items), where, line)
        shape = f"{kind} needs [low, high]"
        self.pair(args, loc, where, shape)
        if kind == "integer":
            if not all(isinstance(v, int) for v in args):
                raise self.fail(loc, where, f"{shape} (whole numbers), got {show_value(args)}")
            low, high = int(args[0]), int(args[1])
            if path == SEED:
                low = self.whole(low, loc, where, 0, MAX_SEED)
                high = self.whole(high, loc, where, 0, MAX_SEED)
            elif max(abs(low), abs(high)) > 2**63 - 1:
                raise self.fail(loc, where, f"{shape}: values too large")
            if not low < high:
                raise self.fail(loc, where, f"{shape} with low < high, got [{low}, {high}]")
            return SpaceAxis(path, kind, (low, high), where, line)
        a, b = float(args[0]), float(args[1])
        if not a < b:
            raise self.fail(loc, where, f"{shape} with low < high, got [{a:g}, {b:g}]")
        if max(abs(a), abs(b)) > 1e300 or not math.isfinite(b - a):
            raise self.fail(loc, where, f"{shape}: values too large")
        return SpaceAxis(path, kind, (a, b), where, line)


# ---------------------------------------------------------------------------------------------
# Against the scenario


def read_base(given: str, base_overrides: list[str]) -> BaseScenario:
    """The scenario as given, read and built once with the search's ``--set`` overrides
    (its errors are the scenario's own)."""
    return BaseScenario.read(given, base_overrides)


def check_space(space: Space, base: BaseScenario, base_overrides: list[str]) -> None:
    """Build the scenario at each end of each axis (every value of a choice): an end is valid
    when the scenario accepts it with the other axes as the scenario has them, or at their low
    ends, their high ends or their middles (so coupled fields, a loss and the burst length that
    allows it, are judged together). The first end no such point accepts is a
    :class:`ScenarioError` naming the space file, the axis and the end, with the scenario's own
    error (the others as the scenario has them)."""
    check_base_overrides(base_overrides, {a.path: a.field for a in space.axes},
                         f"an axis of {space.source}")  # fmt: skip
    for axis in space.axes:
        others = [a for a in space.axes if a is not axis]
        contexts = [{}] + [{a.path: pick(a) for a in others} for pick in (_low, _high, _middle)]
        for label, value in axis.ends():
            first: ScenarioError | None = None
            for context in contexts if others else contexts[:1]:
                try:
                    scenario_of(base, {**context, axis.path: value})
                except ScenarioError as exc:
                    first = first or exc
                    continue
                first = None
                break
            if first is not None:
                raise _end_error(space, base, axis, f"{label} {format_value(value)}", first)


def _low(axis: SpaceAxis) -> Any:
    return axis.ends()[0][1]


def _high(axis: SpaceAxis) -> Any:
    return axis.ends()[-1][1]


def _middle(axis: SpaceAxis) -> Any:
    if axis.kind == "uniform":
        return 0.5 * (axis.args[0] + axis.args[1])
    if axis.kind == "integer":
        return (axis.args[0] + axis.args[1]) // 2
    return axis.args[len(axis.args) // 2]


def _end_error(space: Space, base: BaseScenario, axis: SpaceAxis, what: str,
               exc: ScenarioError) -> ScenarioError:  # fmt: skip
    parts = axis.path.split(".")
    lists = [".".join(parts[:k]) for k, part in enumerate(parts) if part.isdigit() and k]
    if exc.source == "--set":
        message = f"not a scenario field ({base.source}: {exc.field}: {exc.message})"
    elif exc.field in lists:
        message = (f"{base.given} has no {exc.field} list to index (a path into a list entry "
                   "needs the entry: give it in the scenario or with --set)")  # fmt: skip
    else:
        message = f"{what} is not valid for {base.given} ({exc})"
    return ScenarioError(space.source, axis.field, message, axis.line)


def scenario_of(base: BaseScenario, values: dict[str, Any]) -> Any:
    """The validated, built scenario of one point (``seed`` sets the run seed); ScenarioError
    when the scenario refuses it (``--set`` as the source when a path is not in the
    scenario)."""
    data = copy.deepcopy(base.data)
    for path, value in values.items():
        if path == SEED:
            data[SEED] = value
        else:
            apply_override(data, format_override(path, value))
    scenario = validate_data(data, base.source, base.node)
    check_fields(scenario, base.source, base.node)
    build(scenario, base.source, base.node)
    return scenario


def point_spec(base: BaseScenario, values: dict[str, Any], base_overrides: list[str],
               index: int) -> RunSpec:  # fmt: skip
    """The run of one point (a value per axis path): validated and built like a batch run, its
    run id the resolved scenario's. ``index`` is its evaluation number. ScenarioError when the
    scenario refuses the point."""
    scenario = scenario_of(base, values)
    texts = tuple(format_override(p, v) for p, v in values.items() if p != SEED)
    return RunSpec(
        run_id=run_id_of(scenario),
        scenario=base.given,
        scenario_name=scenario.name,
        seed=scenario.seed,
        overrides=(*base_overrides, *texts),
        swept={p: _plain(v) for p, v in values.items()},
        index=index,
    )


def _plain(value: Any) -> Any:
    """A copy that JSON and YAML write as they read it."""
    return yaml.safe_load(yaml.safe_dump(value)) if isinstance(value, list | dict) else value
