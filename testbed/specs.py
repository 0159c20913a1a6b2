"""Specifications: requirements written as bounds on summary fields, checked after each run.

A spec is one line ``FIELD OP BOUND``::

    rms_position_error_steady_m <= 6          # every agent (agents.*.rms_position_error_steady_m)
    safety.min_separation_m >= 5              # the closest two aircraft came
    status == completed
    faults.*.recovery_s <= 30                 # every fault of the scenario
    agents.uav2.rms_position_error_m < 12.5   # one agent

``FIELD`` is a path into the run's ``summary.json`` with dots (the names the batch table's
columns have, :func:`testbed.batch.runner.flatten`): a top-level field (``status``,
``sim_time_s``), a section's (``formation.X``, ``safety.X``, ``network.X``), every element of a
list (``agents.*.X``, ``faults.*.X``, ``safety.pairs.*.X``) or one element (``agents.ID.X``,
``faults.N.X``, ``safety.pairs.N.X``); named RMS windows are ``...rms_position_error_windows_m.
NAME``. A bare name (no dot) is resolved in this order, the first table that has it winning:
top-level fields, then ``safety``, then ``agents.*``, then the one of ``formation``,
``network`` and ``faults.*`` that has it (a name in more than one of these is an error naming
the full paths). So ``min_separation_m`` is ``safety.min_separation_m`` and
``rms_position_error_steady_m`` is ``agents.*.rms_position_error_steady_m``.

``OP`` is one of ``<= < >= > == !=``; an ordering op needs a finite number, ``==`` and ``!=``
take a number or a word (``completed``, or quoted: ``'lost_control'``), whichever the field
holds. ``status`` accepts only the statuses a run can end with (:data:`STATUSES`).

The margin (robustness) of a result is in the field's unit, positive inside the bound, negative
outside: ``bound - value`` for ``<=`` and ``<``, ``value - bound`` for ``>=`` and ``>``,
``-|value - bound|`` for ``==`` and ``|value - bound|`` for ``!=`` on numbers, None for ``==`` and
``!=`` on words. At the bound itself the margin is 0 and ``passed`` says which side it is on
(``<=`` passes, ``<`` fails). Over several elements (``agents.*``) the element with the
smallest margin decides (a failing one before a passing one for words); the result names it
(``where``). A value that is null or missing (the RMS of a run too short for its steady
window, ``converged_at_s`` of an agent that never converged, a section the run does not have),
or not finite, fails the spec with margin None: :func:`worst_margin` counts it as -inf.

Nothing here imports the scenario model, JSBSim or numpy: the command line parses ``--spec``
with it at start-up cost only, and :mod:`testbed.scenario` validates its ``specs:`` section
with it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from testbed.errors import ScenarioError, show

OPS = ("<=", "<", ">=", ">", "==", "!=")
"""The comparison operators, longest first where one is a prefix of another."""
ORDERING_OPS = ("<=", "<", ">=", ">")
STATUSES = ("completed", "landed", "crashed", "diverged", "lost_control")
"""The statuses a run ends with (testbed.sim, the plants' ``status``): ``status == ...`` must
name one of them, so a misspelt status is refused instead of failing every run."""
MAX_SPECS = 100
"""The most specs a scenario (``specs:``) or a command line (``--spec``) may give."""
MAX_SPEC_CHARS = 300
"""The longest spec text."""

NUM, TEXT = "number", "word"

TOP: dict[str, str] = {
    "scenario": TEXT, "seed": NUM, "status": TEXT, "plant": TEXT, "dimension": NUM,
    "n_agents": NUM, "sim_time_s": NUM, "duration_s": NUM, "wall_time_s": NUM,
    "real_time_factor": NUM, "testbed_version": TEXT,
}  # fmt: skip
"""Top-level summary fields (testbed.runner.summarise) and what they hold."""

AGENT: dict[str, str] = {
    "rms_position_error_m": NUM, "rms_position_error_formed_m": NUM,
    "rms_position_error_steady_m": NUM, "final_position_error_m": NUM, "converged_at_s": NUM,
    "first_within_threshold_s": NUM, "min_speed_mps": NUM, "max_speed_mps": NUM,
    "speed_limit_violations": NUM, "a1_violated_at_s": NUM, "final_speed_error_mps": NUM,
    "final_pointing_error": NUM,
    # the network's report (testbed.environment.sensing)
    "packets_sent": NUM, "packets_received": NUM, "rms_estimate_error_m": NUM,
    "leader_age_mean_s": NUM,
    # an agent_lost fault's (testbed.faults)
    "lost_at_s": NUM,
    # safety (testbed.metrics, runner.summarise)
    "min_separation_m": NUM, "min_separation_to": TEXT, "min_leader_distance_m": NUM,
    "min_leader_distance_at_s": NUM,
}  # fmt: skip
"""Per-agent fields (``agents[i]``), besides ``rms_position_error_windows_m.NAME``."""

FORMATION: dict[str, str] = {
    "rms_position_error_m": NUM, "formed_at_s": NUM, "rms_position_error_formed_m": NUM,
    "rms_position_error_steady_m": NUM, "rms_interagent_error_m": NUM,
}  # fmt: skip
"""``formation`` fields, besides ``rms_position_error_windows_m.NAME``."""

SAFETY: dict[str, str] = {
    "min_separation_m": NUM, "min_separation_at_s": NUM, "separation_threshold_m": NUM,
    "time_below_separation_threshold_s": NUM, "min_leader_distance_m": NUM,
    "min_leader_distance_agent": TEXT, "min_leader_distance_at_s": NUM,
}  # fmt: skip
"""``safety`` fields (the closest approach of any two aircraft and of a follower to the
leader)."""

PAIR: dict[str, str] = {
    "min_separation_m": NUM, "at_s": NUM, "time_below_separation_threshold_s": NUM,
}  # fmt: skip
"""Per-pair fields (``safety.pairs[k]``, each with ``pair: [id, id]``)."""

NETWORK: dict[str, str] = {
    "links": NUM, "packets_broadcast": NUM, "link_packets_sent": NUM,
    "link_packets_delivered": NUM, "link_packets_lost": NUM, "loss_fraction": NUM,
    "duplicates": NUM, "delay_mean_ms": NUM, "delay_p95_ms": NUM, "stale_dropped": NUM,
}  # fmt: skip
"""``network`` fields (runs with ``environment.network``)."""

FAULT: dict[str, str] = {
    "kind": TEXT, "start_s": NUM, "end_s": NUM, "recovery_s": NUM, "peak_error_m": NUM,
}  # fmt: skip
"""Per-fault fields (``faults[k]``, testbed.faults.fault_report)."""

FAILED: dict[str, str] = {
    "block": TEXT, "aircraft": TEXT, "status": TEXT, "at_s": NUM, "sink_rate_mps": NUM,
    "roll_deg": NUM, "pitch_deg": NUM,
}  # fmt: skip
"""``failed`` fields (only in a run that ended early)."""

WINDOWS = "rms_position_error_windows_m"
"""The per-agent and formation mapping of named RMS windows (metrics.windows)."""
_WINDOW_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_SECTIONS: dict[str, dict[str, str]] = {
    "formation": FORMATION, "safety": SAFETY, "network": NETWORK, "failed": FAILED,
}  # fmt: skip
_LISTS: dict[str, dict[str, str]] = {"agents": AGENT, "faults": FAULT, "safety.pairs": PAIR}
_ELEMENT = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]*|\*")

_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")
_SPEC = re.compile(r"\s*(?P<field>[^<>=!\s]+)\s*(?P<op><=|>=|==|!=|<|>)\s*(?P<bound>.*?)\s*")


@dataclass(frozen=True)
class Spec:
    """One requirement: ``field op bound``.

    ``text``: as written; ``field``: the full summary path it was resolved to
    (``agents.*.rms_position_error_steady_m``); ``op``: one of :data:`OPS`; ``bound``: a float
    for an ordering op, a float or a str for ``==`` / ``!=``."""

    text: str
    field: str
    op: str
    bound: float | str


@dataclass(frozen=True)
class SpecResult:
    """A spec checked against one summary.

    ``margin``: the robustness in the field's unit (module docstring; None for words, and for a
    null or missing value); ``value``: the value that decided (the worst element's), None when
    null or missing; ``where``: the element that decided (an agent id, ``faults[2] gust``, a pair
    ``uav1-uav2``), None for a field that is not in a list."""

    spec: Spec
    passed: bool
    margin: float | None
    value: Any
    where: str | None

    def as_dict(self) -> dict[str, Any]:
        """The summary's ``specs`` entry: spec (its text), field, passed, margin, value, where."""
        return {"spec": self.spec.text, "field": self.spec.field, "passed": self.passed,
                "margin": self.margin, "value": self.value, "where": self.where}  # fmt: skip


class SpecError(ValueError):
    """A spec that does not read (the message says why; the caller names where it came from)."""


# ---------------------------------------------------------------------------------------------
# Parsing


def parse_spec(text: str, source: str = "--spec", field: str | None = None) -> Spec:
    """Read one spec; :class:`ScenarioError` (``source``, ``field`` or the quoted text) when its
    syntax, field or bound is wrong."""
    try:
        return read_spec(text)
    except SpecError as exc:
        raise ScenarioError(source, field or show(text), str(exc)) from None


def parse_specs(items: Sequence[str], source: str) -> tuple[Spec, ...]:
    """Read several specs; an error names ``specs[k]`` (or, from ``--spec``, the text)."""
    if len(items) > MAX_SPECS:
        raise ScenarioError(source, None, f"{len(items)} specs, at most {MAX_SPECS}")
    return tuple(
        parse_spec(t, source, None if source == "--spec" else f"specs[{k}]")
        for k, t in enumerate(items)
    )


def read_spec(text: Any) -> Spec:
    """Read one spec; :class:`SpecError` (a ValueError, for pydantic validators) when bad."""
    if not isinstance(text, str):
        raise SpecError(f"expected a spec 'FIELD OP BOUND' (a string), got {show(text, 40)}")
    if len(text) > MAX_SPEC_CHARS:
        raise SpecError(f"a spec is at most {MAX_SPEC_CHARS} characters, got {len(text)}")
    match = _SPEC.fullmatch(text)
    if match is None:
        raise SpecError(
            f"{show(text, 60)} is not 'FIELD OP BOUND' with OP one of {' '.join(OPS)} "
            "(e.g. 'rms_position_error_steady_m <= 6')"
        )
    path, op, bound_text = match["field"], match["op"], match["bound"]
    full, kind = resolve_field(path)
    bound = _bound(bound_text, op, full, kind)
    return Spec(text=" ".join(text.split()), field=full, op=op, bound=bound)


def _bound(text: str, op: str, field: str, kind: str) -> float | str:
    if not text:
        raise SpecError(f"no bound after {op}")
    if _NUMBER.fullmatch(text):
        value = float(text)
        if not math.isfinite(value):
            raise SpecError(f"bound {text}: too large (a finite number is needed)")
        if kind == TEXT:
            raise SpecError(f"{field} holds a word, not a number: {op} {text} cannot hold")
        return value
    if op in ORDERING_OPS:
        raise SpecError(f"{op} needs a number as its bound, got {show(text, 40)}")
    if kind == NUM:
        raise SpecError(f"{field} holds a number: the bound must be a number, got "
                        f"{show(text, 40)}")  # fmt: skip
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        word = text[1:-1]
    elif _WORD.fullmatch(text):
        word = text
    else:
        raise SpecError(f"bound {show(text, 40)}: expected a number or a word (quote a word "
                        "with spaces or symbols)")  # fmt: skip
    if field in ("status", "failed.status") and word not in STATUSES:
        raise SpecError(f"{show(word, 40)} is not a run status (one of {', '.join(STATUSES)})")
    return word


def resolve_field(path: str) -> tuple[str, str]:
    """(the full summary path, what it holds: ``number`` or ``word``) of a spec's field, a
    short form resolved (module docstring); :class:`SpecError` when it is not a summary field
    or a short form that is ambiguous."""
    if "." not in path:
        return _resolve_short(path)
    kind = _field_kind(path)
    if kind is None:
        raise SpecError(f"{show(path, 60)} is not a summary field ({_hint(path)})")
    return path, kind


def known_field(path: str) -> bool:
    """Whether ``path`` (a full path, or a short form that resolves) is a field summaries have;
    element names (agent ids, fault indices) are not checked against any scenario."""
    try:
        resolve_field(path)
    except SpecError:
        return False
    return True


def _field_kind(path: str) -> str | None:
    """What a full path holds, or None when summaries have no such field."""
    parts = path.split(".")
    if len(parts) == 1:
        return TOP.get(parts[0])
    for prefix, table in _LISTS.items():
        head = prefix.split(".")
        if parts[: len(head)] == head and len(parts) > len(head) + 1:
            element, rest = parts[len(head)], parts[len(head) + 1 :]
            if not _ELEMENT.fullmatch(element):
                return None
            if (
                prefix != "agents"
                and element != "*"
                and not (element.isdigit() and str(int(element)) == element)
            ):
                return None  # faults and pairs are named by their index
            return _in_table(rest, table, windows=prefix == "agents")
    table = _SECTIONS.get(parts[0])
    if table is None:
        return None
    return _in_table(parts[1:], table, windows=parts[0] == "formation")


def _in_table(rest: list[str], table: dict[str, str], windows: bool) -> str | None:
    if len(rest) == 1:
        return table.get(rest[0])
    if windows and len(rest) == 2 and rest[0] == WINDOWS and _WINDOW_NAME.fullmatch(rest[1]):
        return NUM
    return None


def _resolve_short(name: str) -> tuple[str, str]:
    if name in TOP:
        return name, TOP[name]
    if name in SAFETY:
        return f"safety.{name}", SAFETY[name]
    if name in AGENT:
        return f"agents.*.{name}", AGENT[name]
    rest = [(f"{p}.{name}", t[name]) for p, t in (("formation", FORMATION),
            ("network", NETWORK), ("faults.*", FAULT)) if name in t]  # fmt: skip
    if len(rest) == 1:
        return rest[0]
    if len(rest) > 1:
        paths = " or ".join(p for p, _ in rest)
        raise SpecError(f"{show(name, 60)} is ambiguous: write {paths}")
    raise SpecError(f"{show(name, 60)} is not a summary field ({_hint(name)})")


def _hint(path: str) -> str:
    """A close known name, or the list of sections."""
    import difflib

    last = path.split(".")[-1]
    names = sorted({*TOP, *AGENT, *FORMATION, *SAFETY, *PAIR, *NETWORK, *FAULT})
    close = difflib.get_close_matches(last, names, n=1, cutoff=0.75)
    also = f"did you mean {close[0]}? " if close and close[0] != last else ""
    return (f"{also}fields: a top-level one, formation.X, safety.X, network.X, agents.*.X or "
            "agents.ID.X, faults.*.X or faults.N.X, safety.pairs.*.X; docs/scenarios.md, "
            "'Specifications'")  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Checks against a scenario


def scenario_problems(specs: Sequence[Spec], scenario: Any) -> list[tuple[int, str]]:
    """(index, message) for each spec that cannot apply to ``scenario`` (a
    :class:`testbed.scenario.Scenario`): an agent id it does not have, a fault index past its
    ``faults``, ``faults.*`` with no faults, a named RMS window ``metrics.windows`` does not
    name."""
    ids = [a.id for a in scenario.agents]
    n_faults = len(scenario.faults)
    windows = set(scenario.metrics.windows)
    out: list[tuple[int, str]] = []
    for k, spec in enumerate(specs):
        parts = spec.field.split(".")
        if parts[0] == "agents" and parts[1] != "*" and parts[1] not in ids:
            out.append(
                (
                    k,
                    f"{spec.field}: the scenario has no agent {show(parts[1], 40)} "
                    f"(agents: {', '.join(ids[:8])}{', ...' if len(ids) > 8 else ''})",
                )
            )
        elif parts[0] == "faults" and n_faults == 0:
            out.append((k, f"{spec.field}: the scenario has no faults, so the spec checks "
                           "nothing"))  # fmt: skip
        elif parts[0] == "faults" and parts[1] != "*" and int(parts[1]) >= n_faults:
            out.append((k, f"{spec.field}: the scenario has {n_faults} fault(s), faults[0] to "
                           f"faults[{n_faults - 1}]"))  # fmt: skip
        elif WINDOWS in parts[:-1] and parts[-1] not in windows:
            named = ", ".join(sorted(windows)) or "none"
            out.append((k, f"{spec.field}: metrics.windows has no window {show(parts[-1], 40)} "
                           f"(it names {named})"))  # fmt: skip
    return out


def check_scenario_specs(scenario: Any, fail: Callable[[tuple[Any, ...], str], Any]) -> None:
    """The ``specs:`` section against the rest of the scenario (:func:`scenario_problems`);
    ``fail(loc, message)`` raises (testbed.scenario.check_fields's)."""
    specs = tuple(read_spec(t) for t in scenario.specs)
    for k, message in scenario_problems(specs, scenario)[:1]:
        fail(("specs", k), message)


# ---------------------------------------------------------------------------------------------
# Evaluation


def evaluate(specs: Sequence[Spec], summary: dict[str, Any]) -> list[SpecResult]:
    """Each spec checked against a run's ``summary`` (a ``summary.json`` dictionary)."""
    return [_evaluate(spec, summary) for spec in specs]


def _evaluate(spec: Spec, summary: dict[str, Any]) -> SpecResult:
    elements = list(_values(spec.field, summary))
    if not elements:
        return SpecResult(spec, False, None, None, _nothing(spec.field))
    results = [_check(spec, value, where) for where, value in elements]
    return min(results, key=_rank)


def _rank(result: SpecResult) -> tuple[bool, float]:
    """Failing before passing; then the smallest margin (a failing null first, a passing word
    last: of equals, the first element decides)."""
    if result.margin is not None:
        return (result.passed, result.margin)
    return (result.passed, math.inf if result.passed else -math.inf)


def _check(spec: Spec, value: Any, where: str | None) -> SpecResult:
    value = _plain_number(value)
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return SpecResult(spec, False, None, None, where)
    bound = spec.bound
    if isinstance(bound, str) or isinstance(value, str):
        if not (isinstance(bound, str) and isinstance(value, str)):
            return SpecResult(spec, False, None, value, where)  # a word where a number is due
        ok = (value == bound) if spec.op == "==" else (value != bound)
        return SpecResult(spec, ok, None, value, where)
    if not isinstance(value, float):  # a list or mapping where a scalar is due
        return SpecResult(spec, False, None, value, where)
    op = spec.op
    if op in ("<=", "<"):
        margin = bound - value
        ok = value <= bound if op == "<=" else value < bound
    elif op in (">=", ">"):
        margin = value - bound
        ok = value >= bound if op == ">=" else value > bound
    elif op == "==":
        margin = -abs(value - bound)
        ok = value == bound
    else:
        margin = abs(value - bound)
        ok = value != bound
    return SpecResult(spec, ok, float(margin), value, where)


def _plain_number(value: Any) -> Any:
    """Ints and floats (numpy's too) as float; bools, words and the rest as they are."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int | float):
        return float(value)
    item = getattr(value, "item", None)  # a numpy scalar
    if callable(item) and type(value).__module__ == "numpy":
        return _plain_number(item())
    return value


def _values(field: str, summary: dict[str, Any]):
    """(where, value) of every element a path names in ``summary`` (missing entries give
    value None)."""
    parts = field.split(".")
    for prefix in _LISTS:
        head = prefix.split(".")
        if parts[: len(head)] == head:
            items = _get(summary, head)
            if not isinstance(items, list):
                return
            element, rest = parts[len(head)], parts[len(head) + 1 :]
            for k, item in enumerate(items):
                name = _element_name(prefix, k, item)
                if element == "*" or element == _element_key(prefix, k, item):
                    yield name, _get(item, rest)
            return
    yield None, _get(summary, parts)


def _element_key(prefix: str, k: int, item: Any) -> str:
    if prefix == "agents" and isinstance(item, dict):
        return str(item.get("id"))
    return str(k)


def _element_name(prefix: str, k: int, item: Any) -> str:
    """How a result names the element that decided: the agent id, ``faults[k] KIND``, the pair
    ``a-b``."""
    item = item if isinstance(item, dict) else {}
    if prefix == "agents":
        return str(item.get("id", f"agents[{k}]"))
    if prefix == "faults":
        return f"faults[{k}] {item.get('kind', '?')}"
    pair = item.get("pair")
    if isinstance(pair, list | tuple) and len(pair) == 2:
        return f"{pair[0]}-{pair[1]}"
    return f"safety.pairs[{k}]"


def _nothing(field: str) -> str:
    """``where`` of a spec no element of the summary answers."""
    parts = field.split(".")
    if parts[0] == "agents" and parts[1] != "*":
        return f"no agent {parts[1]} in the summary"
    if parts[0] == "faults" and parts[1] != "*":
        return f"no faults[{parts[1]}] in the summary"
    return f"no {'.'.join(parts[:2]) if parts[0] == 'safety' else parts[0]} in the summary"


def _get(data: Any, parts: Sequence[str]) -> Any:
    for part in parts:
        if not isinstance(data, dict):
            return None
        data = data.get(part)
    return data


def worst_margin(results: Sequence[SpecResult]) -> float:
    """The smallest margin over results; a failed spec with no numeric margin (a status spec, a
    missing value, a crashed run's null RMS) counts as -inf; all passing with no numeric margin
    -> +inf."""
    worst = math.inf
    for r in results:
        if r.margin is None:
            if not r.passed:
                return -math.inf
            continue
        worst = min(worst, r.margin)
    return worst


# ---------------------------------------------------------------------------------------------
# The summary, the run's lines, the batch's columns


def add_spec_results(summary: dict[str, Any], texts: Sequence[str]) -> None:
    """``summary["specs"]`` (each spec's :meth:`SpecResult.as_dict`, in order) and
    ``summary["specs_passed"]`` (whether all passed; None with no specs)."""
    results = evaluate(tuple(read_spec(t) for t in texts), summary)
    summary["specs"] = [r.as_dict() for r in results]
    summary["specs_passed"] = all(r.passed for r in results) if results else None


def with_specs(built: Any, texts: Sequence[str]) -> Any:
    """``built`` (a :class:`testbed.build.Built`) whose scenario's ``specs`` gain ``texts`` (the
    run's ``--spec``), after those of the file: the run directory's ``scenario.yaml`` carries
    them all, so running it again checks them again. :class:`SpecError` for a text that does not
    read (callers parse them first, :func:`parse_specs`, to name ``--spec`` in the error)."""
    if not texts:
        return built
    for text in texts:  # refused before the run rather than after it
        read_spec(text)
    sc = built.scenario
    scenario = sc.model_copy(update={"specs": [*sc.specs, *texts]})
    return replace(built, scenario=scenario)


def check_cli_specs(texts: Sequence[str], scenario: Any) -> None:
    """``--spec`` texts against one scenario (:func:`scenario_problems`); ScenarioError
    (``--spec``) for the first that cannot apply."""
    specs = parse_specs(texts, "--spec")
    for k, message in scenario_problems(specs, scenario)[:1]:
        raise ScenarioError("--spec", show(texts[k]), message)


def apply_cli_specs(built: Any, texts: Sequence[str]) -> Any:
    """``testbed run`` and ``validate``'s ``--spec``: parsed, checked against the built scenario
    (:func:`check_cli_specs`) and added to it (:func:`with_specs`); ScenarioError
    (``--spec``) for the first that is bad."""
    check_cli_specs(texts, built.scenario)
    return with_specs(built, texts)


def batch_specs(
    texts: Sequence[str], scenarios: Sequence[str], overrides: Sequence[str] = ()
) -> tuple[str, ...]:
    """``testbed batch``'s ``--spec``: each parsed and checked against each scenario (a path or
    a shipped name, with the batch's ``--set`` ``overrides``; what a sweep changes is not seen
    here: a run whose agents or faults a sweep changed reports the spec failed); returns the
    texts. ScenarioError (``--spec``)."""
    if not texts:
        return ()
    parse_specs(texts, "--spec")
    from testbed.scenario import load_scenario, resolve_scenario_path

    for name in scenarios:
        check_cli_specs(texts, load_scenario(resolve_scenario_path(name), list(overrides)))
    return tuple(texts)


def _number_text(value: float) -> str:
    return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.6g}"


def format_result(result: SpecResult | dict[str, Any]) -> str:
    """One line for ``testbed run``: PASS or FAIL, the spec, the value that decided (and where),
    the bound and the margin."""
    if isinstance(result, dict):
        text, passed, margin = result["spec"], result["passed"], result["margin"]
        value, where, field = result["value"], result["where"], result.get("field", "")
    else:
        text, passed, margin = result.spec.text, result.passed, result.margin
        value, where, field = result.value, result.where, result.spec.field
    shown = "null or missing" if value is None else (
        _number_text(value) if isinstance(value, float | int) else str(value))  # fmt: skip
    at = f" ({where})" if where else ""
    full = f" [{field}]" if field and field != text.split()[0] else ""
    m = "-" if margin is None else f"{margin:+.4g}"
    return f"spec {'PASS' if passed else 'FAIL'}  {text}{full}: value {shown}{at}, margin {m}"


def spec_columns(summary: dict[str, Any]) -> dict[str, Any]:
    """The batch table's spec columns of one run: ``spec.K.text``, ``spec.K.passed``,
    ``spec.K.margin``, ``spec.K.value``, ``spec.K.where`` for the K-th entry of the summary's
    ``specs`` (the scenario's specs, then ``--spec``'s). Values that are neither numbers nor
    words are written as text (the table stays parquet-safe)."""
    out: dict[str, Any] = {}
    for k, r in enumerate(summary.get("specs") or []):
        if not isinstance(r, dict):
            continue
        value = r.get("value")
        if not (value is None or isinstance(value, bool | int | float | str)):
            value = str(value)
        out[f"spec.{k}.text"] = r.get("spec")
        out[f"spec.{k}.passed"] = r.get("passed")
        out[f"spec.{k}.margin"] = r.get("margin")
        out[f"spec.{k}.value"] = value
        out[f"spec.{k}.where"] = r.get("where")
    return out


def spec_table(rows: Sequence[dict[str, Any]]) -> str:
    """The batch's closing lines on specs: per spec text, the runs that checked it, how many
    failed, and the smallest margin with its run id (a failure with no margin, a null figure or
    a word, counts as -inf, as in :func:`worst_margin`); then how many runs failed any. ''
    when no row has specs."""
    stats: dict[str, dict[str, Any]] = {}
    for row in rows:
        k = 0
        while f"spec.{k}.text" in row:
            text = row[f"spec.{k}.text"]
            k += 1
            if not isinstance(text, str):
                continue
            s = stats.setdefault(text, {"runs": 0, "failed": 0, "worst": None, "run": None,
                                        "no_margin": 0})  # fmt: skip
            s["runs"] += 1
            passed = row.get(f"spec.{k - 1}.passed") is True
            margin = row.get(f"spec.{k - 1}.margin")
            s["failed"] += not passed
            if not isinstance(margin, int | float) or not math.isfinite(margin):
                if passed:
                    continue
                s["no_margin"] += 1
                margin = -math.inf
            if s["worst"] is None or margin < s["worst"]:
                s["worst"], s["run"] = float(margin), row.get("run_id")
    if not stats:
        return ""
    width = min(max(len(t) for t in stats), 60)
    lines = [f"{'spec':<{width}} {'runs':>5} {'failed':>6}  smallest margin (run)"]
    for text, s in stats.items():
        if s["worst"] is None:
            worst = "-"
        elif s["worst"] == -math.inf:
            worst = (f"-inf ({s['run']}; {s['no_margin']} run(s) failed with no margin: a null "
                     "figure or a word)")  # fmt: skip
        else:
            worst = f"{s['worst']:+.4g} ({s['run']})"
        lines.append(f"{text:<{width}} {s['runs']:>5} {s['failed']:>6}  {worst}")
    checked = [r for r in rows if r.get("specs_passed") is not None]
    bad = sum(1 for r in checked if r.get("specs_passed") is False)
    lines.append(f"specs: {bad} of {len(checked)} run(s) failed at least one")
    return "\n".join(lines)
