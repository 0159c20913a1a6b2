"""``testbed companion``: the formation law, the leader estimator and the middle loop of a
scenario as a real-time MAVLink node driving vehicles by RC_CHANNELS_OVERRIDE.

Two shapes:

- one process per aircraft (``--agent ID``), as on the paper's Raspberry Pi: it drives its own
  vehicle (``--vehicle URL``), reads the leader (``--leader URL``), sends its own state to its
  graph neighbours' companions (``--peer ID=udpout:HOST:PORT``) and receives theirs
  (``--listen udpin:HOST:PORT``);
- one process for the whole formation (no ``--agent``), ground-station style: it drives every
  follower's vehicle and passes their states among them in-process, as the network's packets.

Defaults match ``testbed vehicles``: vehicle k (the leader k = 0, then the agents in scenario
order) at ``udpout:127.0.0.1:14550+10k``; agent k's companion listens on
``udpin:127.0.0.1:15550+10k`` (``--host``, ``--base-port``, ``--peer-base-port``).

Each control period (the scenario's control rate, on vehicle time: :mod:`.clock`) it reads every
link, dead-reckons each own vehicle's newest GLOBAL_POSITION_INT to now, broadcasts the own
states at the network rate (the lockstep run's StateCodec frames), steps the controller blocks
(:mod:`.companion_stack`) and sends one RC_CHANNELS_OVERRIDE per own vehicle from
``--sysid``/``--compid`` (default 255/190, the ground-station id ArduPlane accepts overrides
from) to the vehicle's own system id.

Exit: 0 when stopped by Ctrl-C / SIGTERM or at ``--duration`` (it stops sending overrides, so
each autopilot's RC_OVERRIDE_TIME returns control to its own sticks, and says so); 1 after a
safe stop in flight (an own vehicle's state older than the scenario's
``environment.network.max_age_s``); 2 for bad input (scenario, arguments, an endpoint that
cannot be opened, no HEARTBEAT within ``--timeout``, a vehicle that is not fixed-wing ArduPilot).
The figures (loop jitter and overruns, packets) are printed at the end.
"""

from __future__ import annotations

import contextlib
import json
import math
import select
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from testbed.autopilot.rc_override import (
    COMPANION_COMPONENT_ID,
    GCS_SYSTEM_ID,
    RcOverrideEncoder,
)
from testbed.environment.network import StateCodec
from testbed.errors import ScenarioError
from testbed.flightline.clock import Scheduler, VehicleClock
from testbed.flightline.companion_stack import ControllerStack
from testbed.flightline.mavio import LinkError, ListenLink, PeerLink, VehicleLink
from testbed.signals import handling

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
FBWA_MODE = 5  # ArduPlane custom_mode of FBWA
OWN_STALE_DEFAULT_S = 2.0  # environment.network.max_age_s's default, for scenarios without one


class CompanionError(Exception):
    """Bad input found before flight (one line)."""


@dataclass
class CompanionConfig:
    """The command line of ``testbed companion`` (README, "From testbed to flight line")."""

    scenario: str | None
    overrides: list[str] = field(default_factory=list)
    agent: str | None = None
    vehicles: list[str] = field(default_factory=list)  # "URL" (with --agent) or "ID=URL"
    leader: str | None = None
    peers: list[str] = field(default_factory=list)  # "ID=URL"
    listen: str | None = None
    host: str = "127.0.0.1"
    base_port: int = 14550
    peer_base_port: int = 15550
    speed: float = 1.0
    sysid: int = GCS_SYSTEM_ID  # 255: ArduPilot's SYSID_MYGCS default
    compid: int = COMPANION_COMPONENT_ID  # 190
    timeout_s: float = 10.0
    duration_s: float | None = None
    start_at_s: float | None = None
    report_every_s: float = 0.0
    stats_json: Path | None = None
    quiet: bool = False


def _say(text: str) -> None:
    print(f"companion: {text}", file=sys.stderr, flush=True)


def _split_named(flag: str, text: str) -> tuple[str, str]:
    name, sep, url = text.partition("=")
    if not sep or not name or not url:
        raise CompanionError(f"{flag} {text}: expected ID=URL")
    return name, url


@dataclass
class Plan:
    """Who is where: the own followers (indices), their vehicle URLs, the leader's, the peers'."""

    own: list[int]
    vehicle_urls: dict[int, str]
    leader_url: str | None
    peer_urls: dict[int, str]
    listen_url: str | None


def make_plan(cfg: CompanionConfig, built: Any) -> Plan:
    """The links of ``cfg`` for scenario ``built``; CompanionError for unknown ids, missing or
    contradictory endpoints."""
    sc = built.scenario
    ids = [a.id for a in sc.agents]
    index = {a: k for k, a in enumerate(ids)}
    flying = sc.leader.kind == "aircraft"

    def default_vehicle(k: int) -> str:  # testbed vehicles: the flying leader 0, then agents
        return f"udpout:{cfg.host}:{cfg.base_port + 10 * (k + flying)}"

    def agent_index(flag: str, name: str) -> int:
        if name not in index:
            raise CompanionError(
                f"{flag} {name}: no such agent in scenario '{sc.name}' (agents: {', '.join(ids)})"
            )
        return index[name]

    if cfg.agent is not None:
        own = [agent_index("--agent", cfg.agent)]
        if len(cfg.vehicles) > 1:
            raise CompanionError("--vehicle: give one with --agent (the own vehicle's URL)")
        url = cfg.vehicles[0] if cfg.vehicles else default_vehicle(own[0])
        name, sep, rest = url.partition("=")
        if sep and name in index:  # ID=URL: it must name the agent itself
            if name != cfg.agent:
                raise CompanionError(
                    f"--vehicle {url}: with --agent {cfg.agent} the vehicle is {cfg.agent}'s own"
                )
            url = rest
        vehicles = {own[0]: url}
    else:
        own = list(range(len(ids)))
        vehicles = {k: default_vehicle(k) for k in own}
        for text in cfg.vehicles:
            name, url = _split_named("--vehicle", text)
            vehicles[agent_index("--vehicle", name)] = url
        if cfg.peers or cfg.listen:
            raise CompanionError(
                "--peer and --listen need --agent (one process per aircraft); "
                "without it every follower is driven here"
            )
    leader_url = None
    if flying:
        leader_url = cfg.leader or f"udpout:{cfg.host}:{cfg.base_port}"
        if leader_url == "peer":  # the leader's samples come relayed by a peer companion
            if cfg.agent is None:
                raise CompanionError(
                    "--leader peer needs --agent (a peer companion relays the leader's samples)"
                )
            leader_url = None
    elif cfg.leader:
        raise CompanionError(
            f"--leader {cfg.leader}: scenario '{sc.name}' has a virtual "
            "leader (leader.kind: virtual), computed here from its path"
        )
    peers: dict[int, str] = {}
    listen = None
    if cfg.agent is not None:
        i = own[0]
        graph = built.graph
        neighbours = sorted(
            {int(j) for r, j in zip(graph.receiver, graph.neighbour, strict=True) if r == i}
        )
        for text in cfg.peers:
            name, url = _split_named("--peer", text)
            j = agent_index("--peer", name)
            if j not in neighbours:
                raise CompanionError(
                    f"--peer {text}: {name} is not a neighbour of {cfg.agent} in formation.edges"
                )
            peers[j] = url
        for j in neighbours:
            peers.setdefault(j, f"udpout:{cfg.host}:{cfg.peer_base_port + 10 * (j + 1)}")
        if neighbours:
            listen = cfg.listen or f"udpin:{cfg.host}:{cfg.peer_base_port + 10 * (i + 1)}"
    return Plan(own, vehicles, leader_url, peers, listen)


class Companion:
    """The running node: links, clock, scheduler and controllers (module docstring)."""

    def __init__(self, cfg: CompanionConfig, built: Any, plan: Plan) -> None:
        self.cfg = cfg
        self.built = built
        self.plan = plan
        sc = built.scenario
        self.ids = [a.id for a in sc.agents]
        self.n = len(self.ids)
        self.stack = ControllerStack(built)
        self.stack.own(plan.own)
        # the time may lead the newest stamp by half a period (the states come at twice the
        # control rate): a vehicle that cannot keep its pace holds the control periods
        self.clock = VehicleClock(cfg.speed, lead_s=0.5 * self.stack.period_s)
        self.codec = StateCodec(self.stack.origin)  # our own broadcasts (sequence per sender)
        self.router = StateCodec(self.stack.origin)  # reads the peers' datagrams' senders
        self.vehicles: dict[int, VehicleLink] = {}
        self.leader: VehicleLink | None = None
        self.peers: dict[int, PeerLink] = {}
        self.listen: ListenLink | None = None
        self.encoders: dict[int, RcOverrideEncoder] = {}
        self.hears = {}  # sender node -> own followers that hear it
        for s, r in self.stack.links:
            if r in plan.own:
                self.hears.setdefault(s, []).append(r)
        net = sc.environment.network
        self.own_limit_s = OWN_STALE_DEFAULT_S if net is None else float(net.max_age_s)
        self.stop_reason: str | None = None
        self.signals_seen: list[int] = []  # SIGINT / SIGTERM while flying (:meth:`on_signal`)
        self.overrides_sent = 0
        self.broadcasts = 0
        self.leader_samples = 0
        self.leader_relayed = 0
        self.virtual_leader = sc.leader.kind != "aircraft"
        self.peer_datagrams = 0
        self._next_broadcast = -math.inf
        self._mode_warned: set[int] = set()
        self._bad_reported: dict[str, int] = {}
        self._last_bad_note = -math.inf

    # -- start-up -------------------------------------------------------------------------

    def open(self) -> None:
        """Open every link (LinkError on the first that cannot be)."""
        cfg, plan = self.cfg, self.plan
        first = plan.own[0]
        for k in plan.own:
            on_time = self.clock.observe if k == first else None  # the time base: one vehicle
            self.vehicles[k] = VehicleLink(
                self.ids[k],
                plan.vehicle_urls[k],
                self.stack.origin,
                cfg.sysid,
                cfg.compid,
                on_time=on_time,
            )
        if plan.leader_url is not None:
            self.leader = VehicleLink(
                "leader",
                plan.leader_url,
                self.stack.origin,
                cfg.sysid,
                cfg.compid,
                on_state=self._leader_state,
            )
        for j, url in plan.peer_urls.items():
            self.peers[j] = PeerLink(self.ids[j], url)
        if plan.listen_url is not None:
            self.listen = ListenLink(plan.listen_url)

    def links(self) -> list[VehicleLink]:
        return [*self.vehicles.values(), *([self.leader] if self.leader else [])]

    def wait_for_vehicles(self) -> None:
        """Heartbeats of every vehicle, of the right type, then their first complete states,
        each within ``--timeout`` wall seconds; LinkError otherwise."""
        timeout = self.cfg.timeout_s
        start = time.monotonic()
        links = self.links()
        while any(link.heartbeat is None for link in links):
            if time.monotonic() - start > timeout:
                missing = [link for link in links if link.heartbeat is None]
                names = ", ".join(f"{link.name} ({link.url})" for link in missing)
                raise LinkError(
                    f"no HEARTBEAT from {names} within {timeout:g} s: is the vehicle "
                    "running and reachable?"
                )
            self._idle(0.05)
        for link in links:
            link.check_vehicle()
        control_hz = 1.0 / self.stack.period_s
        own_rates = {
            "GLOBAL_POSITION_INT": 2 * control_hz,
            "ATTITUDE": 2 * control_hz,
            "VFR_HUD": control_hz,
        }
        for link in self.vehicles.values():
            link.request_streams(own_rates)
            hb = link.heartbeat
            self.encoders[self._index(link)] = RcOverrideEncoder(
                hb.system_id, source_system=self.cfg.sysid, source_component=self.cfg.compid
            )
        if self.leader is not None:
            net_hz = 1.0 / self.stack.network_period_s
            self.leader.request_streams({"GLOBAL_POSITION_INT": net_hz, "ATTITUDE": net_hz})
        start = time.monotonic()
        while True:
            waiting = [v for v in self.vehicles.values() if not v.state.complete]
            if self.leader is not None and self.leader.state.position_m is None:
                waiting.append(self.leader)
            if not waiting:
                break
            if time.monotonic() - start > timeout:
                names = ", ".join(f"{link.name} ({link.url})" for link in waiting)
                raise LinkError(
                    f"no GLOBAL_POSITION_INT, ATTITUDE and VFR_HUD from {names} "
                    f"within {timeout:g} s of asking for them"
                )
            self._idle(0.05)

    def _index(self, link: VehicleLink) -> int:
        return next(k for k, v in self.vehicles.items() if v is link)

    # -- links --------------------------------------------------------------------------------

    def _idle(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for input on any link, then read every link."""
        fds = [f for f in (link.fileno() for link in self.links()) if f is not None]
        if self.listen is not None:
            fds.append(self.listen.fileno())
        wait = max(0.0, min(timeout_s, 0.05))
        if fds:
            try:
                select.select(fds, [], [], wait)
            except (OSError, ValueError):
                time.sleep(wait)
        else:
            time.sleep(wait)
        self._poll()

    def _poll(self) -> None:
        wall = time.monotonic()
        for link in self.links():
            link.heartbeat_due(wall)
            link.poll(wall)
        if self.listen is not None:
            for data in self.listen.poll():
                self._peer_datagram(data)

    def _peer_datagram(self, data: bytes) -> None:
        """A peer companion's broadcast: to every own follower that hears its sender (a datagram
        that does not decode is counted by the router codec and dropped)."""
        self.peer_datagrams += 1
        samples = self.router.decode(data)
        senders = {s.sender - 1 for s in samples}
        for sender in senders:
            if sender in self.plan.own:
                continue  # our own (looped back): never from a peer
            for r in self.hears.get(sender, ()):
                self.stack.network.post(r, sender, data)

    def _leader_state(self, link: VehicleLink) -> None:
        """A new leader GLOBAL_POSITION_INT: its state as the leader's broadcast (node n)."""
        st = link.state
        euler = st.euler_rad if st.euler_rad is not None else _level(st.velocity_mps)
        try:
            payload = self.codec.encode_fields(
                self.n + 1,
                st.t_pos_s,
                st.position_m.tolist(),
                st.velocity_mps.tolist(),
                euler.tolist(),
            )
        except ValueError:  # a time or position the frames cannot carry
            return
        self.leader_samples += 1
        for r in self.hears.get(self.n, ()):
            self.stack.network.post(r, self.n, payload)
        for peer in self.peers.values():  # relayed, as the leader broadcasts to every follower
            peer.send(payload)
            self.leader_relayed += 1

    # -- flight -------------------------------------------------------------------------------

    def _broadcast(self, t: float, pos: np.ndarray, vel: np.ndarray, euler: np.ndarray) -> None:
        """Every own follower's state to the followers that hear it (in-process or a peer), and
        a virtual leader's sample, at the network rate."""
        if t < self._next_broadcast - 1e-9:
            return
        period = self.stack.network_period_s
        self._next_broadcast = (math.floor(t / period + 1e-9) + 1) * period
        for k in self.plan.own:
            payload = self.codec.encode_fields(
                k + 1, t, pos[k].tolist(), vel[k].tolist(), euler[k].tolist()
            )
            self.broadcasts += 1
            for r in self.hears.get(k, ()):
                self.stack.network.post(r, k, payload)
            for j, peer in self.peers.items():
                if any(s == k and r == j for s, r in self.stack.links):
                    peer.send(payload)
        if self.virtual_leader:  # its path, sampled now
            s = self.built.leader.sample(t)
            q, v = s.q_g[0], s.q_g_dot[0]
            payload = self.codec.encode_fields(
                self.n + 1, t, q.tolist(), v.tolist(), _level(v).tolist()
            )
            self.leader_samples += 1
            for r in self.hears.get(self.n, ()):
                self.stack.network.post(r, self.n, payload)

    def _own_states(self, t: float) -> tuple[np.ndarray, ...] | None:
        """(position, velocity, euler (n, 3), airspeed (n,)) at t: own vehicles dead-reckoned
        from their newest GLOBAL_POSITION_INT, the others from what the first own follower
        holds of them; None (and ``stop_reason``) when an own state is too old."""
        n = self.n
        pos, vel, euler = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        air = np.zeros(n)
        for k, link in self.vehicles.items():
            st = link.state
            age = t - st.t_pos_s
            if not age <= self.own_limit_s:
                self.stop_reason = (
                    f"{link.name}'s state is {age:.2f} s old (limit "
                    f"environment.network.max_age_s = {self.own_limit_s:g} s)"
                )
                return None
            pos[k] = st.position_m + st.velocity_mps * max(age, 0.0)
            vel[k], euler[k], air[k] = st.velocity_mps, st.euler_rad, st.airspeed_mps
        first = self.plan.own[0]
        for k in range(n):
            if k in self.vehicles:
                continue
            held = self.stack.held(first, k, t)
            if held is None:
                pos[k], vel[k], euler[k], air[k] = pos[first], vel[first], euler[first], air[first]
            else:
                pos[k], vel[k] = held
                euler[k], air[k] = _level(held[1]), float(np.linalg.norm(held[1]))
        return pos, vel, euler, air

    def _send_overrides(self, pwm: np.ndarray) -> None:
        for k, link in self.vehicles.items():
            row = pwm[k]
            if not np.isfinite(row).all():
                continue  # the law gave no finite command: send nothing (the FBWA holds)
            link.write(self.encoders[k].encode(*(round(x) for x in row)))
            self.overrides_sent += 1
            hb = link.heartbeat
            if hb is not None and hb.custom_mode != FBWA_MODE and k not in self._mode_warned:
                self._mode_warned.add(k)
                _say(
                    f"warning: {link.name} is in mode {hb.custom_mode}, not FBWA ({FBWA_MODE}): "
                    "the overrides are stick inputs of that mode"
                )

    def _note_bad_frames(self, wall: float) -> None:
        """A line when malformed frames have arrived since the last note (at most every 5 s)."""
        if wall - self._last_bad_note < 5.0:
            return
        for link in self.links():
            bad = link.bad_frames
            if bad > self._bad_reported.get(link.name, 0):
                _say(f"warning: {link.name} ({link.url}): {bad} malformed frame(s) so far, skipped")
                self._bad_reported[link.name] = bad
                self._last_bad_note = wall

    def on_signal(self, signum: int, _frame: object) -> None:
        """The SIGINT / SIGTERM handler while flying (:func:`run_companion` installs it): the
        loop stops at its next wait (async-signal-safe: only appends)."""
        self.signals_seen.append(signum)

    def fly(self) -> int:
        """The control loop until a signal (:meth:`on_signal`), ``--duration`` or a safe stop;
        the exit code."""
        stack = self.stack
        period = stack.period_s
        t0 = math.ceil(self.clock.now() / period) * period
        if self.cfg.start_at_s is not None:  # connected, streaming, but hands off until then
            t0 = max(t0, math.ceil(self.cfg.start_at_s / period - 1e-9) * period)
        sched = Scheduler(self.clock, period, t0)
        self.scheduler = sched
        t_end = None if self.cfg.duration_s is None else t0 + self.cfg.duration_s
        stop = self.signals_seen
        code = EXIT_OK
        next_report = time.monotonic() + self.cfg.report_every_s
        self.t_first, self.t_last = t0, t0
        self.wall_first = time.monotonic()

        def idle(timeout: float) -> None:
            if stop:
                raise _InterruptError
            silence = self.clock.silence_s()
            if silence > self.own_limit_s:  # the time base went quiet: it holds our clock
                first = self.vehicles[self.plan.own[0]]
                raise LinkError(
                    f"{first.name} has sent no state for {silence:.2f} s of vehicle "
                    f"time (limit environment.network.max_age_s = "
                    f"{self.own_limit_s:g} s)"
                )
            self._idle(timeout)

        try:
            while not stop:
                if t_end is not None and sched.next_time >= t_end - 1e-9:
                    self.stop_reason = f"--duration {self.cfg.duration_s:g} s reached"
                    break
                try:
                    _, t = sched.wait(idle)
                except _InterruptError:
                    break
                self._poll()
                states = self._own_states(t)
                if states is None:
                    code = EXIT_FAILED
                    break
                pos, vel, euler, air = states
                self._broadcast(t, pos, vel, euler)
                tick = round(t * stack.physics_hz)
                out = stack.step(tick, t, pos, vel, euler, air)
                self._send_overrides(np.asarray(out.pwm, dtype=float))
                self.t_last = t
                wall = time.monotonic()
                self._note_bad_frames(wall)
                if self.cfg.report_every_s > 0 and wall >= next_report:
                    next_report = wall + self.cfg.report_every_s
                    _say(self.status_line())
        except LinkError as exc:
            self.stop_reason = str(exc)
            code = EXIT_FAILED
        if stop:
            name = signal.Signals(stop[0]).name
            self.stop_reason = f"stopped by {name}"
        self.wall_last = time.monotonic()
        verb = "safe stop: " if code == EXIT_FAILED else ""
        _say(
            f"{verb}{self.stop_reason or 'stopped'}; no more RC overrides are sent: each "
            "autopilot returns to its own sticks after its RC_OVERRIDE_TIME (ArduPlane: 3 s)"
        )
        return code

    # -- figures ------------------------------------------------------------------------------

    def figures(self) -> dict:
        """Loop jitter and overruns, packets sent, received, stale and malformed."""
        sched = getattr(self, "scheduler", None)
        loop = sched.stats.figures() if sched else {}
        counters = self.stack.table_counters()
        vehicles = {}
        for link in self.links():
            vehicles[link.name] = {
                "url": link.url,
                "sent": link.sent,
                "received": dict(link.received),
                "malformed": link.bad_frames,
            }
        peers = {
            self.ids[j]: {"url": p.url, "sent": p.sent, "send_errors": p.send_errors}
            for j, p in self.peers.items()
        }
        wall = getattr(self, "wall_last", time.monotonic()) - getattr(self, "wall_first", 0.0)
        return {
            "schema": "testbed.companion/1",
            "scenario": self.built.scenario.name,
            "agents": [self.ids[k] for k in self.plan.own],
            "speed": self.cfg.speed,
            "sysid": self.cfg.sysid,
            "compid": self.cfg.compid,
            "vehicle_time_s": [getattr(self, "t_first", None), getattr(self, "t_last", None)],
            "wall_time_s": wall if sched else None,
            "control_period_s": self.stack.period_s,
            "loop": loop,
            "packets": {
                "overrides_sent": self.overrides_sent,
                "states_broadcast": self.broadcasts,
                "leader_samples": self.leader_samples,
                "leader_samples_relayed": self.leader_relayed,
                "peer_datagrams_received": self.peer_datagrams,
                "peer_datagrams_malformed": self.router.counters.bad,
                "samples_accepted": counters.accepted,
                "samples_reordered": counters.stale,
                "samples_duplicate": counters.duplicate,
                "stale_edge_steps": self.stack.stale_edge_steps,
                "stale_leader_steps": self.stack.stale_leader_steps,
                "malformed_frames": sum(link.bad_frames for link in self.links()),
            },
            "vehicles": vehicles,
            "peers": peers,
            "stop": self.stop_reason,
        }

    def status_line(self) -> str:
        f = self.figures()
        loop, p = f["loop"], f["packets"]
        err = loop.get("period_error", {})
        return (
            f"t = {self.t_last:.1f} s, {loop.get('periods', 0)} periods, "
            f"{loop.get('overruns', 0)} overruns, period error p99 "
            f"{_ms(err.get('p99_ms'))}; {p['overrides_sent']} overrides, "
            f"{p['samples_accepted']} samples, {p['stale_edge_steps']} stale edge-steps, "
            f"{p['malformed_frames']} malformed"
        )

    def close(self) -> None:
        for link in self.links():
            link.close()
        for peer in self.peers.values():
            peer.close()
        if self.listen is not None:
            self.listen.close()


class _InterruptError(Exception):
    pass


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f} ms"


def _level(velocity: Any) -> np.ndarray:
    """Zero roll and pitch, yaw along ``velocity`` (rad): attitude where none was received."""
    v = np.asarray(velocity, dtype=float)
    return np.array([0.0, 0.0, math.atan2(v[1], v[0])])


def print_figures(fig: dict) -> None:
    """The closing figures, a few lines on stdout."""
    loop, p = fig["loop"], fig["packets"]
    t0, t1 = fig["vehicle_time_s"]
    span = (t1 - t0) if t0 is not None and t1 is not None else 0.0
    wall = fig["wall_time_s"] or 0.0
    print(
        f"companion {', '.join(fig['agents'])}: {loop.get('periods', 0)} control periods of "
        f"{fig['control_period_s']:g} s over {span:.1f} s of vehicle time ({wall:.1f} s wall, "
        f"speed {fig['speed']:g}), ids {fig['sysid']}/{fig['compid']}"
    )
    err, late = loop.get("period_error", {}), loop.get("lateness", {})
    print(
        f"loop: period error p50 {_ms(err.get('p50_ms'))}, p99 {_ms(err.get('p99_ms'))}, max "
        f"{_ms(err.get('max_ms'))} (wall); wake-up lateness p50 {_ms(late.get('p50_ms'))}, "
        f"p99 {_ms(late.get('p99_ms'))}, max {_ms(late.get('max_ms'))}; overruns "
        f"{loop.get('overruns', 0)}"
    )
    print(
        f"packets: {p['overrides_sent']} RC overrides and {p['states_broadcast']} state "
        f"broadcasts sent; {p['leader_samples']} leader samples "
        f"({p['leader_samples_relayed']} relayed), "
        f"{p['peer_datagrams_received']} peer datagrams received; {p['samples_accepted']} "
        f"samples kept, {p['samples_reordered']} reordered and {p['samples_duplicate']} "
        f"duplicates dropped; stale: {p['stale_edge_steps']} edge-steps, "
        f"{p['stale_leader_steps']} leader-steps; malformed: {p['malformed_frames']} frames, "
        f"{p['peer_datagrams_malformed']} peer datagrams"
    )
    for name, v in fig["vehicles"].items():
        got = v["received"]
        print(
            f"  {name} ({v['url']}): sent {v['sent']}, received "
            f"{sum(c for k, c in got.items() if k != 'BAD_DATA')} "
            f"(GLOBAL_POSITION_INT {got.get('GLOBAL_POSITION_INT', 0)}, ATTITUDE "
            f"{got.get('ATTITUDE', 0)}, VFR_HUD {got.get('VFR_HUD', 0)}, HEARTBEAT "
            f"{got.get('HEARTBEAT', 0)}), malformed {v['malformed']}"
        )


def check_config(cfg: CompanionConfig) -> None:
    """CompanionError for arguments out of range."""
    if not (math.isfinite(cfg.speed) and cfg.speed > 0):
        raise CompanionError(
            f"--speed {cfg.speed:g}: must be > 0 (vehicle seconds per wall "
            "second, as the vehicle server's --speed)"
        )
    for flag, value in (("--sysid", cfg.sysid), ("--compid", cfg.compid)):
        if not 1 <= value <= 255:
            raise CompanionError(f"{flag} {value}: must be a MAVLink id 1..255")
    if not (math.isfinite(cfg.timeout_s) and cfg.timeout_s > 0):
        raise CompanionError(f"--timeout {cfg.timeout_s:g}: must be > 0 s")
    if cfg.duration_s is not None and not (math.isfinite(cfg.duration_s) and cfg.duration_s > 0):
        raise CompanionError(f"--duration {cfg.duration_s:g}: must be > 0 s")
    if cfg.start_at_s is not None and not (math.isfinite(cfg.start_at_s) and cfg.start_at_s >= 0):
        raise CompanionError(f"--start-at {cfg.start_at_s:g}: must be >= 0 s (vehicle time)")
    if not (math.isfinite(cfg.report_every_s) and cfg.report_every_s >= 0):
        raise CompanionError(f"--report-every {cfg.report_every_s:g}: must be >= 0 s")
    for flag, port in (("--base-port", cfg.base_port), ("--peer-base-port", cfg.peer_base_port)):
        if not 1 <= port <= 65535 - 1000:
            raise CompanionError(f"{flag} {port}: must be 1..{65535 - 1000}")


def run_companion(cfg: CompanionConfig) -> int:
    """``testbed companion``: build, connect, fly, report; the exit code (module docstring)."""
    from testbed.assembly.registry import plant_kind
    from testbed.build import load_and_build

    try:
        check_config(cfg)
        built = load_and_build(cfg.scenario, cfg.overrides)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CompanionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    sc = built.scenario
    if not plant_kind(sc.plant).aircraft:
        print(
            f"error: {built.source}: plant: {sc.plant} has no aircraft to drive; the companion "
            "flies a scenario with plant: jsbsim",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    try:
        plan = make_plan(cfg, built)
    except CompanionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    node = Companion(cfg, built, plan)
    with contextlib.ExitStack() as flight:  # the stop handlers, from the flight to its figures
        try:
            try:
                node.open()
                if not cfg.quiet:
                    _say(_plan_text(node))
                node.wait_for_vehicles()
            except LinkError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return EXIT_BAD_INPUT
            except KeyboardInterrupt:
                _say("stopped by SIGINT before flight; no RC override was sent")
                return EXIT_OK
            if not cfg.quiet:
                if cfg.start_at_s is not None:
                    _say(
                        f"connected at vehicle time {node.clock.now():.1f} s; no override before "
                        f"{cfg.start_at_s:g} s (--start-at)"
                    )
                _say(
                    f"flying {', '.join(node.ids[k] for k in plan.own)}: RC overrides at "
                    f"{1 / node.stack.period_s:g} Hz from {cfg.sysid}/{cfg.compid}"
                )
            flight.enter_context(handling((signal.SIGINT, signal.SIGTERM), node.on_signal))
            code = node.fly()
        finally:
            node.close()
        fig = node.figures()
        print_figures(fig)
    if cfg.stats_json is not None:
        try:
            cfg.stats_json.write_text(json.dumps(fig, indent=1) + "\n", encoding="utf-8")
        except OSError as exc:
            print(f"error: --stats-json {cfg.stats_json}: {exc.strerror or exc}", file=sys.stderr)
            return EXIT_FAILED
    return code


def _plan_text(node: Companion) -> str:
    plan = node.plan
    parts = [f"{node.ids[k]} -> {plan.vehicle_urls[k]}" for k in plan.own]
    if plan.leader_url:
        parts.append(f"leader <- {plan.leader_url}")
    elif node.virtual_leader:
        parts.append("leader: virtual (its path, computed here)")
    else:
        parts.append("leader: relayed by a peer (--leader peer)")
    parts += [f"peer {node.ids[j]} <- our state -> {url}" for j, url in plan.peer_urls.items()]
    if plan.listen_url:
        parts.append(f"peers' states <- {plan.listen_url}")
    return "; ".join(parts)
