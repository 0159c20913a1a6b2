"""Faults injected on purpose: the scenario's ``faults:`` list, in time windows.

Each fault has a window [start_s, end_s) of simulated time (end_s left out: to the end of the
run). :class:`FaultBlock` fires first in every control tick, so a window takes effect at the first
control tick at or after start_s and ends at the first one at or after end_s. What each kind does:

==================  ============================================================================
``gps_outage``      the agents' GNSS receivers give no fix (``GpsReceiver.set_outage``); the
                    INS estimate keeps the last fix's error, the network carries on
``link_blackout``   every packet on the links between two agents (both ways), or on every link
                    of the network when ``between`` is left out, is lost (``Network.set_down``)
``leader_link_loss``  the leader's packets to the agents are lost
``agent_silent``    the agents' outgoing links are down: they fly and receive, nobody hears them
``agent_lost``      for good: the agents' aircraft leave the simulation (no longer stepped, see
                    ``AircraftFleet.freeze``) and their links both ways are down; their metrics
                    stop at the loss
``elevon_stuck``    one elevon actuator of each agent holds where it is (JSBSim fail_stuck)
``motor_failure``   the throttle actuator fails to zero (JSBSim fail_zero): no power
``gust``            a 1-cosine gust over the window on the whole wind field (wired into the
                    wind model by the assembly, testbed.assembly.environment)
``nan``             the named block's outputs become NaN from start_s (:class:`NanInjector`); the
                    loop's finite check ends the run ``diverged`` on that tick
==================  ============================================================================

Every kind is one row of :data:`FAULT_KINDS`: what it needs of the scenario (checked when the
scenario is read, :func:`check_fault`) and which model it acts on (the handle the assembly hands
to :class:`FaultBlock`, or the wind model and the block wrapper the assembly builds). Adding a
kind is a spec model in :mod:`testbed.scenario`, a row here and, if it acts on something new, its
branch in :meth:`FaultBlock.step`.

Random streams are untouched by a fault: receivers in an outage and links in a blackout draw as
usual, so a run's noise after a fault is the noise of the same run without it.

:func:`fault_report` measures, per fault, the recovery time: from the end of the window (the
start, for a fault that lasts to the end) to the first sample from which every agent still in the
simulation stays within ``metrics.convergence_threshold_m`` for ``metrics.recovery_hold_s``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.sim import Bus, Report, nan_like

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FaultKind:
    """One fault kind: the models it acts on and what it needs of the scenario.

    ``acts_on``: the handles of :class:`FaultBlock` it switches (``gps.receiver``, ``network``,
    ``fleet``), or ``wind`` (a gust, built into the wind model) or ``block`` (``nan``, a wrapper
    of the named block). ``needs``: ``jsbsim`` (aircraft), ``wind``, ``gps`` or ``network``
    sections. ``lasting``: True when the fault lasts for good (no ``end_s``), False when it
    needs an ``end_s``, None when either works."""

    acts_on: tuple[str, ...]
    needs: tuple[str, ...] = ()
    lasting: bool | None = None
    silences: bool = False  # its agents stop talking: the summary lists the graph left


FAULT_KINDS: dict[str, FaultKind] = {
    "gps_outage": FaultKind(("gps.receiver",), needs=("gps",)),
    "link_blackout": FaultKind(("network",), needs=("network",)),
    "leader_link_loss": FaultKind(("network",), needs=("network",)),
    "agent_silent": FaultKind(("network",), needs=("network",), silences=True),
    "agent_lost": FaultKind(
        ("network", "fleet"), needs=("jsbsim", "network"), lasting=True, silences=True
    ),
    "elevon_stuck": FaultKind(("fleet",), needs=("jsbsim",)),
    "motor_failure": FaultKind(("fleet",), needs=("jsbsim",)),
    "gust": FaultKind(("wind",), needs=("jsbsim", "wind"), lasting=False),
    "nan": FaultKind(("block",)),
}
"""Every fault kind (the scenario's ``faults[].kind``)."""

RADIO_KINDS = tuple(k for k, v in FAULT_KINDS.items() if "network" in v.acts_on)
AIRCRAFT_KINDS = tuple(k for k, v in FAULT_KINDS.items() if "fleet" in v.acts_on)
_SWITCHED = tuple(
    k for k, v in FAULT_KINDS.items() if set(v.acts_on) & {"gps.receiver", "network", "fleet"}
)
_NEEDS_TEXT = {
    "jsbsim": "{kind} needs plant jsbsim",
    "wind": "a {kind} acts on the wind: add an environment.wind section",
    "gps": "{kind} needs an environment.gps section",
    "network": "{kind} acts on the radio links, which ideal sensing does not have: add an "
    "environment.network section",
}


def fault_problems(kind: str, has: set[str], lasting: bool) -> list[tuple[str, str]]:
    """What a fault of ``kind`` lacks: (field, message) pairs, given what the scenario ``has``
    (``jsbsim``, ``wind``, ``gps``, ``network``) and whether the fault is ``lasting`` (no end_s).
    The field is ``kind`` or ``end_s``."""
    spec = FAULT_KINDS[kind]
    out: list[tuple[str, str]] = []
    if spec.lasting is True and not lasting:
        out.append(("end_s", "an agent lost is lost for good: leave end_s out"))
    if spec.lasting is False and lasting:
        out.append(("end_s", f"a {kind} needs end_s (the 1-cosine spans the window)"))
    out.extend(("kind", _NEEDS_TEXT[need].format(kind=kind)) for need in spec.needs
               if need not in has)  # fmt: skip
    return out


@dataclass(frozen=True)
class Window:
    """One fault of the scenario with its window in physics ticks (end None: never ends)."""

    index: int
    spec: Any  # a testbed.scenario fault model
    start_tick: int
    end_tick: int | None

    def active(self, tick: int) -> bool:
        return self.start_tick <= tick and (self.end_tick is None or tick < self.end_tick)


def windows(faults: Sequence[Any], physics_hz: float, period_ticks: int) -> list[Window]:
    """The faults' windows, their ends rounded up to whole periods of the fault block."""

    def to_tick(t_s: float) -> int:
        return math.ceil(t_s * physics_hz / period_ticks - 1e-9) * period_ticks

    return [
        Window(k, f, to_tick(f.start_s), None if f.end_s is None else to_tick(f.end_s))
        for k, f in enumerate(faults)
    ]


def fault_agents(spec: Any, ids: Sequence[str]) -> list[int]:
    """Agent indices a fault names (``agents`` left out: all of them)."""
    names = getattr(spec, "agents", None)
    return list(range(len(ids))) if names is None else [list(ids).index(a) for a in names]


def down_links(spec: Any, links: Sequence[tuple[int, int]], ids: Sequence[str]) -> NDArray:
    """(n_links,) bool: the network links (sender, receiver node; the leader is node n) that a
    radio fault takes down."""
    n = len(ids)
    senders = np.array([s for s, _ in links], dtype=int)
    receivers = np.array([r for _, r in links], dtype=int)
    kind = spec.kind
    if kind == "link_blackout":
        if spec.between is None:
            return np.ones(len(links), dtype=bool)
        a, b = (list(ids).index(x) for x in spec.between)
        return ((senders == a) & (receivers == b)) | ((senders == b) & (receivers == a))
    agents = np.array(fault_agents(spec, ids), dtype=int)
    if kind == "leader_link_loss":
        return (senders == n) & np.isin(receivers, agents)
    if kind == "agent_silent":
        return np.isin(senders, agents)
    if kind == "agent_lost":
        return np.isin(senders, agents) | np.isin(receivers, agents)
    raise ValueError(f"{kind} is not a radio fault")


class FaultBlock:
    """Switches the faults of the scenario on and off at the control rate (fires first)."""

    name = "faults"
    at_end = False
    inputs = ()
    outputs = ()
    handles = ()
    optional_handles = ("gps.receiver", "network", "fleet")  # the ones the run has

    def __init__(
        self,
        faults: Sequence[Any],
        ids: Sequence[str],
        period_ticks: int,
        physics_hz: float,
        receiver=None,
        network=None,
        fleet=None,
        scenario: Any = None,
    ) -> None:
        """``receiver`` (GpsReceiver), ``network`` (Network) and ``fleet`` (AircraftFleet) are
        the handles the faults act on; each is needed only by the kinds that use it.
        ``scenario`` is for :meth:`report`."""
        self.scenario = scenario
        self.period_ticks = period_ticks
        self.physics_hz = physics_hz
        self.ids = list(ids)
        self.receiver = receiver
        self.network = network
        self.fleet = fleet
        self.windows = [
            w for w in windows(faults, physics_hz, period_ticks) if w.spec.kind in _SWITCHED
        ]
        self._links = network.links if network is not None else []
        self._masks = {
            w.index: down_links(w.spec, self._links, self.ids)
            for w in self.windows
            if w.spec.kind in RADIO_KINDS
        }
        self._active: frozenset[int] = frozenset()
        self._failures: dict[tuple[int, str], bool] = {}
        self.events: list[dict[str, Any]] = []  # (fault, what, t) as they happened
        self.lost_at_s: dict[int, float] = {}  # agent index -> time lost
        # with agent_lost faults, when each agent was lost (inf: flying), for the recorder
        self._lost_at = (
            np.full(len(self.ids), np.inf)
            if any(w.spec.kind == "agent_lost" for w in self.windows)
            else None
        )
        self.outputs = () if self._lost_at is None else (keys.RECORD_LOST_AT,)

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        if self._lost_at is not None and keys.RECORD_LOST_AT not in bus:
            bus[keys.RECORD_LOST_AT] = self._lost_at.copy()
        active = frozenset(w.index for w in self.windows if w.active(tick))
        if active == self._active:
            return None
        for w in self.windows:
            was, now = w.index in self._active, w.index in active
            if was != now:
                self.events.append({"fault": w.index, "kind": w.spec.kind,
                                    "event": "start" if now else "end", "t_s": t})  # fmt: skip
        self._active = active
        on = [w for w in self.windows if w.index in active]
        if self.receiver is not None:
            mask = np.zeros(self.receiver.n_agents, dtype=bool)
            for w in on:
                if w.spec.kind == "gps_outage":
                    mask[fault_agents(w.spec, self.ids)] = True
            self.receiver.set_outage(mask)
        if self.network is not None:
            down = np.zeros(len(self._links), dtype=bool)
            for w in on:
                if w.index in self._masks:
                    down |= self._masks[w.index]
            self.network.set_down(down)
        if self.fleet is not None:
            wanted: dict[tuple[int, str], bool] = dict.fromkeys(self._failures, False)
            for w in on:
                for k in fault_agents(w.spec, self.ids):
                    if w.spec.kind == "elevon_stuck":
                        wanted[(k, f"elevon_{w.spec.side}_stuck")] = True
                    elif w.spec.kind == "motor_failure":
                        wanted[(k, "motor")] = True
                    elif w.spec.kind == "agent_lost" and k not in self.lost_at_s:
                        self.lost_at_s[k] = t
                        self.fleet.freeze(k)
                        if self._lost_at is not None:
                            self._lost_at[k] = t
                            bus[keys.RECORD_LOST_AT] = self._lost_at.copy()
            for (k, failure), value in wanted.items():
                if self._failures.get((k, failure)) != value:
                    self.fleet.aircraft[k].set_failure(failure, value)
            self._failures = wanted
        return None

    def report(self, record) -> Report:
        """``faults``: each fault's window, peak error and recovery (:func:`fault_report`); a
        lost agent's row gains ``lost_at_s`` (its metrics stop there: the recorder's
        ``lost_at_s``, :func:`testbed.runner.summarise`)."""
        agents = {i: {"lost_at_s": lost_s} for i, lost_s in sorted(self.lost_at_s.items())}
        return Report("faults", fault_report(self.scenario, record, self), agents)


class NanInjector:
    """Wraps a block: from ``start_tick`` on, its checked outputs on the bus are replaced by NaN
    after it fires (a numerical fault of that block). Same name, rate, contract and report as the
    block."""

    def __init__(self, block, start_tick: int) -> None:
        self.block = block
        self.start_tick = start_tick
        self.name = block.name
        self.period_ticks = block.period_ticks
        self.at_end = block.at_end
        self.inputs = tuple(block.inputs)
        self.optional_inputs = tuple(getattr(block, "optional_inputs", ()))
        self.outputs = tuple(block.outputs)
        self.checked = tuple(getattr(block, "checked", ()))
        self.handles = tuple(getattr(block, "handles", ()))
        self.optional_handles = tuple(getattr(block, "optional_handles", ()))
        if callable(getattr(block, "report", None)):
            self.report = block.report

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        stop = self.block.step(tick, t, bus)
        if tick >= self.start_tick:
            for key in self.checked:
                if key in bus:
                    bus[key] = nan_like(bus[key])
        return stop


def recovery_time(
    t: Array, zeta_norm: Array, t_from: float, threshold_m: float, hold_s: float
) -> float | None:
    """Seconds from ``t_from`` to the first sample at or after it from which ``zeta_norm``
    (K, n_live) stays within ``threshold_m`` for every agent for ``hold_s`` (or to the end of the
    run, if that is sooner and at least one sample is left); None if that never happens."""
    inside = np.all(zeta_norm <= threshold_m, axis=1)
    k0 = int(np.searchsorted(t, t_from - 1e-9))
    K = len(t)
    # next_out[k]: the first index >= k that is outside (K if none)
    next_out = np.full(K + 1, K)
    for k in range(K - 1, -1, -1):
        next_out[k] = next_out[k + 1] if inside[k] else k
    for k in range(k0, K):
        if not inside[k]:
            continue
        end = next_out[k]
        if end == K or t[end - 1] - t[k] >= hold_s - 1e-9:
            return float(t[k] - t_from)
    return None


def live_components(sc, lost: set[int], silent: set[int]) -> list[dict[str, Any]]:
    """The connected components of the formation graph among agents not lost, using edges
    whose both ends still talk (an edge with a silent agent carries nothing from it; it is
    counted when one direction still works). ``informed``: whether a member measures the leader
    (alpha > 0); members of an uninformed component have nothing that pulls them to their
    slots (Proposition 1 needs a path to an informed agent)."""
    ids = [a.id for a in sc.agents]
    n = len(ids)
    alive = [k for k in range(n) if k not in lost]
    parent = {k: k for k in alive}

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for a, b in sc.formation.edges:
        i, j = ids.index(a), ids.index(b)
        if i in lost or j in lost or (i in silent and j in silent):
            continue
        parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for k in alive:
        groups.setdefault(find(k), []).append(k)
    return [
        {"agents": [ids[k] for k in members],
         "informed": any(max(sc.agents[k].alpha) > 0 for k in members)}
        for members in groups.values()
    ]  # fmt: skip


def fault_report(sc, rec, block: FaultBlock | None) -> list[dict[str, Any]]:
    """The summary's ``faults`` list: per fault its window as applied, the peak formation error
    from its start to its recovery, the recovery time and, for faults that silence or lose
    agents, the components of the graph that is left."""
    if not sc.faults:
        return []
    k = rec.count
    t = rec.t[:k]
    zeta = rec.zeta_norm[:k]
    physics = sc.rates_hz.physics
    period = sc.period_ticks(sc.rates_hz.control)
    lost_at = block.lost_at_s if block is not None else {}
    thr, hold = sc.metrics.convergence_threshold_m, sc.metrics.recovery_hold_s
    ids = [a.id for a in sc.agents]
    out = []
    for w in windows(sc.faults, physics, period):
        f = w.spec
        start = w.start_tick / physics
        end = None if w.end_tick is None else min(w.end_tick / physics, sc.duration_s)
        row: dict[str, Any] = {"kind": f.kind, "start_s": start, "end_s": end}
        if hasattr(f, "agents"):
            row["agents"] = [ids[i] for i in fault_agents(f, ids)]
        if getattr(f, "between", None) is not None:
            row["between"] = list(f.between)
        t_from = start if end is None else end
        live = [i for i in range(len(ids)) if not (i in lost_at and lost_at[i] <= t_from)]
        sel = t >= start - 1e-9
        recovery = None
        if live and t_from <= t[-1]:
            recovery = recovery_time(t, zeta[:, live], t_from, thr, hold)
        row["recovery_s"] = None if recovery is None else round(recovery, 6)  # sample times
        until = t_from + (recovery if recovery is not None else math.inf)
        window = sel & (t <= until + 1e-9)
        row["peak_error_m"] = float(zeta[window][:, live].max()) if window.any() and live else None
        if f.kind in ("agent_silent", "agent_lost"):
            lost = {i for i in fault_agents(f, ids)} if f.kind == "agent_lost" else set()
            silent = set(fault_agents(f, ids)) if f.kind == "agent_silent" else set()
            row["components"] = live_components(sc, lost, silent)
        out.append(row)
    return out
