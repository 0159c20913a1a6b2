"""The controllers of the lockstep loop without its plant: sensing from MAVLink, the law, the
middle loop (``testbed companion``'s core; no I/O here).

The blocks are the lockstep run's own classes, built with the scenario's parameters the way
:mod:`testbed.assembly` builds them, and stepped in the same order on a bus of their own:

1. :class:`~testbed.environment.sensing.EnvironmentSensingBlock` (``sensing``): the same
   :class:`~testbed.environment.network.NeighbourTable` (newest sample per sender, reordered and
   duplicate packets dropped), the same age policy (neighbours older than
   ``environment.network.max_age_s`` drop their edge; the leader's stale policy
   ``leader_stale`` after ``leader_stale_after_s``), the same per-follower leader estimator bank
   (:class:`~testbed.leaders.estimator.LeaderEstimatorBank`, fed each follower's leader packets
   at their real spacing) and the same :class:`~testbed.environment.network.StateCodec` frames.
   What changes is where its two inputs come from: the packets (:class:`LinkNetwork`, filled by
   the companion from its links instead of the simulated radio) and each follower's own
   estimate (:class:`LinkStateSource`: the autopilot's GLOBAL_POSITION_INT dead-reckoned to now,
   as the lockstep run's INS estimate is the newest fix carried to now).
2. :class:`~testbed.formation.block.FormationControlBlock` (``control``): the law (6)-(14).
3. The scenario's middle loop (``middle_loop: paper`` or ``tecs``), built by
   :func:`testbed.assembly.aircraft.middle_loop_block` as in the lockstep run; its attitude and
   airspeed inputs come from ATTITUDE and VFR_HUD through a
   :class:`~testbed.plants.aircraft_fleet.FleetState`.

The blocks compute every follower of the formation (the law is vectorised over them); a process
that drives only some followers (one per aircraft) fills the others' own states with what it
last heard of them and sends nothing for them.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.environment.network import StateCodec
from testbed.environment.sensing import EnvironmentSensingBlock, Radio
from testbed.formation.block import FormationControlBlock
from testbed.plants.aircraft_fleet import FleetState

Array = NDArray[np.float64]


class LinkNetwork:
    """The network the sensing block reads: packets the companion received from its links (or
    made for its own followers), delivered at the next control step. Same interface as
    :class:`testbed.environment.network.Network` where the sensing block uses it."""

    def __init__(self, links: list[tuple[int, int]]) -> None:
        """``links``: (sender node, receiver node) pairs: graph edges both ways and the leader
        (node n) to every follower, as :func:`testbed.assembly.environment.environment_sensing`
        wires them."""
        self.links = links
        self._pending: list[tuple[int, int, bytes]] = []
        self.posted = 0

    def post(self, receiver: int, sender: int, payload: bytes) -> None:
        """Queue ``payload`` (one broadcast) from node ``sender`` for follower ``receiver``."""
        self._pending.append((receiver, sender, payload))
        self.posted += 1

    def deliver(self, tick: int) -> list[tuple[int, int, bytes]]:
        """Everything queued since the last call (what the sensing block takes at a step)."""
        out, self._pending = self._pending, []
        return out

    def stats(self) -> list:
        return []


class LinkStateSource:
    """Each node's own estimate at a step, as :class:`~testbed.environment.sensing.StateSource`
    gives it in the lockstep run: set by the companion before each step."""

    def __init__(self, n_nodes: int) -> None:
        self.truth = SimpleNamespace(key=keys.AIRCRAFT)  # what the sensing block declares
        self.position = np.zeros((n_nodes, 3))
        self.velocity = np.zeros((n_nodes, 3))
        self.euler = np.zeros((n_nodes, 3))

    def at(self, tick: int, t: float, bus: dict) -> tuple[Array, Array, Array, Array, Array]:
        """(estimated pos, vel, euler, "true" pos, vel): the companion knows no truth; the
        sensing block's estimate-error column is then zero."""
        return self.position, self.velocity, self.euler, self.position, self.velocity


def sensing_links(graph: Any) -> list[tuple[int, int]]:
    """(sender, receiver) node pairs of the state broadcast (the lockstep run's links)."""
    n = graph.n
    links = [(int(j), int(i)) for i, j in zip(graph.receiver, graph.neighbour, strict=True)]
    return links + [(n, i) for i in range(n)]


def load_kernels() -> None:
    """Load (or compile) now the kernels the stack's blocks would load on their first use: the
    law's and the velocity frames' (the others load when their blocks are built). Inside the
    first control period a cold numba cache (a fresh install) compiles for seconds, the
    vehicles' stamps queue unread meanwhile and the companion stops safe ("sent no state")."""
    from testbed import so_m
    from testbed.formation import law_kernel

    law_kernel.KERNEL_SET.attribute("evaluate_kernel")
    so_m.load_kernel()


class ControllerStack:
    """Sensing, law and middle loop for every follower of a built scenario (module doc)."""

    def __init__(self, built: Any) -> None:
        from testbed.assembly.aircraft import middle_loop_block
        from testbed.assembly.params import fbwa_params
        from testbed.assembly.params import origin as origin_of
        from testbed.scenario import AircraftLeaderSpec

        sc = built.scenario
        self.built = built
        self.n = n = built.graph.n
        self.physics_hz = float(sc.rates_hz.physics)
        self.control_ticks = sc.period_ticks(sc.rates_hz.control)
        self.period_s = 1.0 / sc.rates_hz.control
        self.network_period_s = 1.0 / sc.network_hz if sc.environment.network else self.period_s
        self.origin = origin_of(sc.origin)
        self.fbwa = fbwa_params(sc.autopilot.params)
        self.links = sensing_links(built.graph)
        self.network = LinkNetwork(self.links)
        self.source = LinkStateSource(n + 1)
        net = sc.environment.network
        # as environment_sensing: a virtual leader's followers filter with the aircraft default
        tau = getattr(
            sc.leader, "estimator_tau_s", AircraftLeaderSpec.model_fields["estimator_tau_s"].default
        )
        self.max_age_s = math.inf if net is None else float(net.max_age_s)
        radio = Radio(self.network, StateCodec(self.origin), False, np.zeros(n + 1, np.int64))
        self.sensing = EnvironmentSensingBlock(
            built.graph,
            built.d,
            radio,
            self.source,
            None,
            self.control_ticks,
            self.period_s,
            tau,
            self.physics_hz,
            extrapolate=True if net is None else net.extrapolate,
            max_age_s=self.max_age_s,
            use_velocity_frames=True,
            origin_alt_m=sc.origin.alt_m,
            leader_truth=False,
            **(
                {}
                if net is None
                else {
                    "leader_stale": net.leader_stale,
                    "leader_stale_after_s": net.leader_stale_after_s,
                    "leader_decay_s": net.leader_decay_s,
                }
            ),
        )
        self.control = FormationControlBlock(built.law(), self.control_ticks)
        self.middle_loop = middle_loop_block(sc, n, self.fbwa, self.control_ticks)
        self.blocks = (self.sensing, self.control, self.middle_loop)
        self.bus: dict[str, Any] = {}
        self.stale_edge_steps = 0  # (step, edge) pairs whose neighbour data was too old
        self.stale_leader_steps = 0  # (step, follower) pairs with leader data past stale_after
        self._leader_stale_after = math.inf if net is None else float(net.leader_stale_after_s)
        self.own(range(n))
        load_kernels()

    def own(self, followers: Any) -> None:
        """The followers this process drives (the counts of stale data cover only them)."""
        self.owned = np.array(sorted(followers), dtype=np.int64)
        self.owned_edges = np.flatnonzero(np.isin(self.built.graph.receiver, self.owned))

    def step(
        self, tick: int, t: float, position: Array, velocity: Array, euler: Array, airspeed: Array
    ) -> Any:
        """One control period at tick ``tick``, time ``t`` (s) with every follower's own state
        (n, 3) position (m), velocity (m/s) in E, euler (rad) and (n,) airspeed (m/s); returns
        the middle loop's output (``pwm`` (n, 3) us, roll, pitch, throttle)."""
        n = self.n
        src = self.source
        src.position[:n], src.velocity[:n], src.euler[:n] = position, velocity, euler
        bus = self.bus
        nan = np.full(n, np.nan)
        bus[keys.AIRCRAFT] = FleetState(
            position_m=src.position[:n].copy(),
            velocity_mps=src.velocity[:n].copy(),
            euler_rad=src.euler[:n].copy(),
            rates_rps=np.zeros((n, 3)),
            airspeed_mps=np.asarray(airspeed, dtype=float),
            alpha_rad=nan,
            beta_rad=nan.copy(),
        )
        for block in self.blocks:
            block.step(tick, t, bus)
        mine = self.owned_edges
        ages = self.sensing.edge_age[mine] if len(self.sensing.edge_age) else np.zeros(0)
        self.stale_edge_steps += int(np.count_nonzero(~(ages <= self.max_age_s)))
        leader_age = self.sensing.leader_age[self.owned]
        self.stale_leader_steps += int(np.count_nonzero(~(leader_age <= self._leader_stale_after)))
        return bus[keys.MIDDLE_LOOP]

    def held(self, receiver: int, sender: int, t: float) -> tuple[Array, Array] | None:
        """What follower ``receiver`` holds from node ``sender`` (position dead-reckoned to t, and
        velocity), or None if nothing."""
        sample, age = self.sensing.table.latest(receiver, sender, t)
        if sample is None:
            return None
        return sample.position_ned_m + sample.velocity_ned_mps * age, sample.velocity_ned_mps

    def table_counters(self) -> Any:
        return self.sensing.table.counters
