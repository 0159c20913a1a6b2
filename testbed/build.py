"""Scenario -> runtime objects: graph, gains, offsets, leader, initial states, warnings.

The checks here need the built objects: the graph (undirected, connected, beta_ij = beta_ji > 0
exactly on edges), and Proposition 1, which needs the leader's speed envelope. Errors name the
scenario field; warnings are returned for the CLI to print.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from testbed.assembly.registry import plant_kind
from testbed.environment.turbulence import (
    LEVELS,
    MilSpecParams,
    coherent_grid_sizes,
    milspec_low_altitude,
)
from testbed.errors import ScenarioError
from testbed.formation import FormationLaw, Gains, Graph, GraphError, build_graph
from testbed.formation.proposition1 import A1Check, check_proposition1
from testbed.leaders import (
    Circle,
    FigureEight,
    RoundedRectangle,
    StraightLine,
    VirtualLeader,
    Waypoints,
)
from testbed.scenario import (
    CirclePath,
    FigureEightPath,
    Formation,
    LinePath,
    Scenario,
    WaypointsPath,
    format_loc,
    line_of,
    read_scenario,
    resolve_scenario_path,
)
from testbed.so_m import planar_rotation

Array = NDArray[np.float64]
ETA_DEFAULT = Formation.model_fields["eta"].default  # formation.eta when left out (s/m^2)


@dataclass(frozen=True)
class Built:
    """Everything a run needs, derived once from a scenario."""

    scenario: Scenario
    graph: Graph
    d: Array
    gains: Gains
    leader: VirtualLeader
    q0: Array
    s0: Array
    R0: Array
    v: Array
    a1_checks: list[A1Check] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    source: str = ""
    """The scenario file (relative aircraft_dirs are resolved against its folder)."""

    def law(self) -> FormationLaw:
        """A fresh formation law for these gains."""
        return FormationLaw(self.graph, self.d, self.gains)


def _axes(values: tuple[float, ...], m: int) -> Array:
    """A scalar gain on every axis, or the per-axis diagonal as given."""
    return np.full(m, values[0]) if len(values) == 1 else np.asarray(values, dtype=float)


def initial_rotation(heading_deg: float, pitch_deg: float, m: int) -> Array:
    """R_i(0) with R_i(0) e1 pointing along heading (in the e1-e2 plane) and pitch (towards -e3).

    For m = 3 (NED) this is the 3-2-1 yaw-pitch rotation with zero roll.
    """
    R = planar_rotation(math.radians(heading_deg), m)
    if m >= 3 and pitch_deg:
        t = math.radians(pitch_deg)
        P = np.eye(m)
        P[0, 0], P[0, 2], P[2, 0], P[2, 2] = math.cos(t), math.sin(t), -math.sin(t), math.cos(t)
        R = R @ P
    return R


def build(scenario: Scenario, source: str, node: yaml.Node | None = None) -> Built:
    """Build the runtime objects; raise ScenarioError naming the field on any inconsistency."""

    def fail(loc: tuple, message: str) -> ScenarioError:
        return ScenarioError(source, format_loc(loc), message, line_of(node, loc))

    m = scenario.dimension
    agents = scenario.agents
    n = len(agents)
    ids = [a.id for a in agents]
    form = scenario.formation
    beta_of_edge = _edge_betas(scenario, fail)
    try:
        graph = build_graph(ids, list(form.edges), beta_of_edge, m)
    except GraphError as exc:
        loc: tuple = ("formation", *_split_loc(exc.field))
        if exc.field.startswith("agents"):
            loc = _split_loc(exc.field)
        raise fail(loc, exc.message) from None

    d = np.array([a.offset_m for a in agents], dtype=float)
    alpha = np.array([_axes(a.alpha, m) for a in agents])
    inf = math.inf
    lows = np.array([a.speed_limits_mps[0] if a.speed_limits_mps else -inf for a in agents])
    highs = np.array([a.speed_limits_mps[1] if a.speed_limits_mps else inf for a in agents])
    gains = Gains(
        alpha=alpha,
        gamma=np.array([a.gamma or form.gamma for a in agents], dtype=float),
        eta=np.array([a.eta or form.eta for a in agents], dtype=float),
        nu1=float(form.nu1),
        nu2=float(form.nu2),
        s_low=lows,
        s_high=highs,
        f_per_s=np.full(n, form.speed_model.f_per_s),
        g_per_s=np.full(n, form.speed_model.g_per_s),
    )
    check_aircraft(scenario, source, fail)
    try:
        turbulence = turbulence_setup(scenario)
        wind = scenario.environment.wind
        if turbulence is not None and wind is not None and wind.turbulence.model == "coherent":
            coherent_grid_sizes(turbulence[1], wind.turbulence.grid_extent_m,
                                wind.turbulence.grid_spacing_m)  # fmt: skip
    except ValueError as exc:
        raise fail(("environment", "wind", "turbulence"), str(exc)) from None
    try:
        leader = make_leader(scenario)
    except ValueError as exc:  # geometry that the field checks cannot see (waypoint spacing)
        raise fail(("leader", "path"), str(exc)) from None
    q0 = np.array([a.initial.position_m for a in agents], dtype=float)
    s0 = np.array([a.initial.speed_mps for a in agents], dtype=float)
    R0 = np.array([initial_rotation(a.initial.heading_deg, a.initial.pitch_deg, m) for a in agents])
    v = np.zeros((n, m))
    v[:, 0] = 1.0

    found: list[tuple[str, str]] = []  # (id of scenario.WARNING_IDS, message)
    env = scenario.environment
    unused = [k for k in ("wind", "airspeed") if getattr(env, k) is not None]
    air = plant_kind(scenario.plant).aircraft
    if unused and not air:
        found.append(("unused_environment",
            f"environment.{' and environment.'.join(unused)} ignored: the unicycle plant has no "
            "air (its speed is the law's speed model)",
        ))  # fmt: skip
    if scenario.leader.kind == "aircraft" and not air:
        found.append(("virtual_leader",
            "leader.kind is aircraft but the plant is unicycle: the leader flies its path as a "
            "virtual leader (analytic motion)",
        ))  # fmt: skip
    eta = unused_eta_warning(scenario)
    if eta is not None:
        found.append(("unused_eta", eta))
    if not np.any(alpha > 0):
        found.append(("no_leader_gain",
            "every alpha_i is 0: no agent measures the leader's position, so only (O1) and (O2) "
            "can hold; the shape forms but its offset from the leader is not controlled (O3)",
        ))  # fmt: skip
    env_lo, env_hi = leader.speed_envelope(d, scenario.duration_s)
    checks = check_proposition1(graph, alpha, gains.nu2, lows, highs, env_lo, env_hi)
    prop1 = proposition1_warning(checks)
    if prop1 is not None:
        found.append(("proposition1", prop1))
    ignore = set(scenario.warnings.ignore)
    warnings = [message for wid, message in found if wid not in ignore]
    return Built(scenario, graph, d, gains, leader, q0, s0, R0, v, checks, warnings, source)


def _agents(checks: list[A1Check], limit: int = 6) -> str:
    """'uav1, uav2' (at most ``limit`` names, then 'and N more')."""
    names = [c.agent for c in checks]
    if len(names) <= limit:
        return ", ".join(names)
    return f"{', '.join(names[:limit])} and {len(names) - limit} more"


def _span(values: list[float]) -> str:
    """'155' when all are equal (to 4 digits), else '14.84 to 18'."""
    lo, hi = f"{min(values):.4g}", f"{max(values):.4g}"
    return lo if lo == hi else f"{lo} to {hi}"


def unused_eta_warning(scenario: Scenario) -> str | None:
    """One line naming the eta fields an aircraft run sets to no effect, or None.

    On a plant that flies aircraft the middle loop (Sec. VI, and the TECS loop alike) steers by
    the course of p_d and never reads the angular velocity Omega_i of (14), the one place the law
    uses eta_i: any eta gives the same run, byte for byte. Named are the eta fields set to a value
    other than what leaving them out gives (``formation.eta`` other than its default, the
    paper's 0.0003; any ``agents[].eta``), so the shipped scenarios, which write the paper's
    value, and a run directory's ``scenario.yaml``, which writes every field, stay silent.
    """
    if not plant_kind(scenario.plant).aircraft:
        return None
    names = [] if scenario.formation.eta == ETA_DEFAULT else ["formation.eta"]
    names += [f"agents.{a.id}.eta" for a in scenario.agents if a.eta is not None]
    if not names:
        return None
    shown = names if len(names) <= 6 else [*names[:6], f"{len(names) - 6} more"]
    fields = shown[0] if len(shown) == 1 else f"{', '.join(shown[:-1])} and {shown[-1]}"
    verb = "has" if len(names) == 1 else "have"
    return (
        f"{fields} {verb} no effect on plant {scenario.plant}: the Sec. VI middle loop steers by "
        "course, so Omega of eq. (14) is not used (docs/scenarios.md; warnings: "
        "{ignore: [unused_eta]} silences this)"
    )


def proposition1_warning(checks: list[A1Check]) -> str | None:
    """One line for every agent Proposition 1 cannot guarantee (A1) for, or None.

    Agents whose feedback bound (||alpha_i|| + sum_j ||beta_ij||) sup||rho|| reaches the margin
    kappa_i are summarised by the ranges of both; agents whose leader-induced speed leaves the
    speed limits (kappa_i <= 0) by the envelope. Per-agent figures: ``Built.a1_checks``.
    """
    bad = [c for c in checks if not c.guaranteed]
    if not bad:
        return None
    gains = [c for c in bad if c.kappa_mps > 0]
    outside = [c for c in bad if c.kappa_mps <= 0]
    parts = []
    if gains:
        parts.append(
            ("" if not outside else f"for {_agents(gains)}, ")
            + "(||alpha|| + sum ||beta||) sup||rho|| = "
            f"{_span([c.gain_bound_mps for c in gains])} m/s >= kappa = "
            f"{_span([c.kappa_mps for c in gains])} m/s"
        )
    if outside:
        lo = min(c.envelope_mps[0] for c in outside)
        hi = max(c.envelope_mps[1] for c in outside)
        parts.append(
            f"for {_agents(outside)}, the leader-induced speed ||q_g_dot + R_g_dot d_i|| spans "
            f"[{lo:.3g}, {hi:.3g}] m/s, not inside the speed limits"
        )
    return (
        f"Proposition 1 does not guarantee (A1) for {_agents(bad)}: {'; '.join(parts)} "
        "(sufficient, not necessary; warnings: {ignore: [proposition1]} silences this)"
    )


def load_and_build(
    name_or_path: str | None,
    overrides: list[str] | None = None,
    seed: int | None = None,
    duration_s: float | None = None,
) -> Built:
    """Resolve, read, validate and build a scenario (a path, a shipped name, or the default)."""
    path = resolve_scenario_path(name_or_path)
    scenario, node = read_scenario(path, overrides, seed, duration_s)
    return build(scenario, str(path), node)


def aircraft_dirs(scenario: Scenario, source: str) -> tuple[Path, ...]:
    """``aircraft_dirs`` of the scenario, relative to the scenario file's folder."""
    base = Path(source).parent
    return tuple(
        (base / d) if not Path(d).is_absolute() else Path(d) for d in scenario.aircraft_dirs
    )


_LOADED: dict[tuple[str, tuple[Path, ...]], str | None] = {}


def check_aircraft(scenario: Scenario, source: str, fail) -> None:
    """Every agent's aircraft and an aircraft leader's must exist and load in JSBSim (checked
    once per name and folder).

    The check runs for every plant, so a scenario can switch to the aircraft plant with --set.
    """
    from testbed.plants.jsbsim_aircraft import AircraftError, check_loads

    dirs = aircraft_dirs(scenario, source)
    named = [(("agents", k, "aircraft"), a.aircraft) for k, a in enumerate(scenario.agents)]
    if scenario.leader.kind == "aircraft":
        named.append((("leader", "aircraft"), scenario.leader.aircraft))
    for loc, name in named:
        key = (name, dirs)
        if key not in _LOADED:
            try:
                check_loads(name, dirs)  # JSBSim not even imported for a model known to load
                _LOADED[key] = None
            except AircraftError as exc:
                _LOADED[key] = str(exc)
        if _LOADED[key] is not None:
            raise fail(loc, _LOADED[key])


def turbulence_setup(scenario: Scenario) -> tuple[float, MilSpecParams, float] | None:
    """(W20 m/s, MIL-F-8785C intensities and scales, height m AGL) of ``environment.wind``'s
    turbulence, or None without any. The height is the leader path's (the formation flies
    there), or the followers' mean starting height for a virtual leader on a line."""
    wind = scenario.environment.wind
    if wind is None or wind.turbulence.level == "none":
        return None
    turb = wind.turbulence
    w20 = turb.w20_mps if turb.w20_mps is not None else LEVELS[turb.level]
    height = getattr(scenario.leader.path, "altitude_m", None)
    if height is None:
        height = float(np.mean([-a.initial.position_m[2] for a in scenario.agents]))
    return w20, milspec_low_altitude(max(height, 3.0), w20), height


def make_leader(scenario: Scenario) -> VirtualLeader:
    """The virtual leader of the scenario's ``leader.path``."""
    m = scenario.dimension
    path = scenario.leader.path
    if isinstance(path, LinePath):
        start = np.zeros(m) if path.start_m is None else np.asarray(path.start_m, dtype=float)
        direction = np.eye(m)[0] if path.direction is None else np.asarray(path.direction)
        return StraightLine(m, path.speed_mps, start, direction)
    if isinstance(path, CirclePath):
        return Circle(
            m, path.speed_mps, path.radius_m, path.center_m, path.altitude_m, path.clockwise
        )
    if isinstance(path, FigureEightPath):
        return FigureEight(
            m, path.speed_mps, path.radius_m, path.separation_m, path.center_m, path.altitude_m,
            path.axis_deg,
        )  # fmt: skip
    if isinstance(path, WaypointsPath):
        return Waypoints(m, path.speed_mps, path.points_m, path.corner_radius_m, path.altitude_m)
    return RoundedRectangle(
        m,
        path.speed_mps,
        path.length_m,
        path.width_m,
        path.corner_radius_m,
        path.center_m,
        path.altitude_m,
        path.clockwise,
    )


def _split_loc(text: str) -> tuple:
    """'edges[2]' -> ('edges', 2); 'agents[1].id' -> ('agents', 1, 'id')."""
    out: list = []
    for part in text.replace("]", "").split("."):
        name, *idx = part.split("[")
        if name:
            out.append(name)
        out.extend(int(i) for i in idx)
    return tuple(out)


def _edge_betas(scenario: Scenario, fail) -> list[Array]:
    """Per-axis beta of each edge; a per-edge map must be symmetric and cover exactly the edges."""
    m = scenario.dimension
    form = scenario.formation
    if isinstance(form.beta, tuple):
        return [_axes(form.beta, m) for _ in form.edges]
    table = form.beta
    edge_keys = {frozenset(e) for e in form.edges}
    for i, row in table.items():
        for j, value in row.items():
            loc = ("formation", "beta", i, j)
            if frozenset((i, j)) not in edge_keys:
                raise fail(loc, f"beta is given for {i}-{j}, which is not an edge of the graph")
            if len(value) not in (1, m):
                raise fail(loc, f"has {len(value)} entries; give 1 or {m}")
            back = table.get(j, {}).get(i)
            if back is not None and not np.array_equal(_axes(back, m), _axes(value, m)):
                raise fail(
                    loc,
                    f"beta_{i},{j} = {list(value)} but beta_{j},{i} = {list(back)}: "
                    "the law needs beta_ij = beta_ji",
                )
    out = []
    for k, (a, b) in enumerate(form.edges):
        value = table.get(a, {}).get(b) or table.get(b, {}).get(a)
        if value is None:
            raise fail(("formation", "edges", k), f"edge {a}-{b} has no beta in formation.beta")
        out.append(_axes(value, m))
    return out
