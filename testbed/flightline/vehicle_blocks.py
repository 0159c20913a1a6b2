"""The blocks ``testbed vehicles`` puts in the lockstep loop in place of the in-process control:
the wall-clock pacing with the MAVLink I/O, and the FBWA of every vehicle fed by what arrives.

Firing order per I/O tick (the autopilot rate): ... gps, leader guidance, **vehicles** (sleep to
the wall time of t, read every datagram, send the streams due with the state at t, write
``rc.pwm``), recorder, **fbwa** (one :class:`~testbed.autopilot.fbwa.FBWA` per aircraft on that
PWM). The simulated clock stays integer ticks and the physics is the lockstep loop's: the
pacing only waits, so ``--speed`` never changes what is computed, only when (the inputs that
arrive do depend on the wall clock: that is the point).

Bus entries (:mod:`testbed.bus`): reads ``aircraft``, ``rc.frames.leader`` (the leader's own
guidance); writes ``rc.pwm`` (N, 3) us for every aircraft
(followers 0..n-1 from their MAVLink RC input, the leader from its guidance).
"""

from __future__ import annotations

import math
import select
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from testbed import bus as keys
from testbed.autopilot.fbwa import FBWA, FBWAParams
from testbed.flightline.vehicle import MODE_AUTO, TelemetryState, Vehicle
from testbed.sim import Bus

STOPPED = "stopped"
"""The run status when the server was asked to stop (Ctrl-C, SIGTERM) before the end."""


@dataclass
class PaceStats:
    """The pacing as it went (wall clock, s): how late each I/O tick started against its
    deadline start + t / speed, the overruns (ticks that started more than one I/O period late)
    and the time spent waiting (the rest is the loop's work)."""

    ticks: int = 0
    overruns: int = 0
    resyncs: int = 0
    lateness_s: list[float] = field(default_factory=list)
    idle_s: float = 0.0
    wall_s: float = 0.0

    def figures(self) -> dict:
        """Counts and p50 / p99 / max lateness (ms), the loop's busy share of the wall time."""
        late = sorted(self.lateness_s)

        def q(p: float) -> float | None:
            if not late:
                return None
            return 1000.0 * late[min(len(late) - 1, max(0, math.ceil(p * len(late)) - 1))]

        return {"ticks": self.ticks, "overruns": self.overruns, "resyncs": self.resyncs,
                "lateness_p50_ms": q(0.5), "lateness_p99_ms": q(0.99),
                "lateness_max_ms": q(1.0), "busy_share": self.busy_share()}  # fmt: skip

    def busy_share(self) -> float | None:
        """The share of the wall time spent not waiting (None before the second tick)."""
        return None if self.wall_s <= 0 else max(0.0, 1.0 - self.idle_s / self.wall_s)


class Pacer:
    """Simulated time t runs at ``speed`` x the monotonic wall clock, from the first tick.

    A tick found late is run at once (the loop catches up, no tick is skipped: the physics
    never changes); more than ``resync_s`` behind, the schedule restarts from now (counted),
    so a long stall does not end in a burst."""

    def __init__(self, speed: float, io_period_s: float, resync_s: float = 1.0,
                 monotonic: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = float(speed)
        self.io_wall_s = io_period_s / self.speed
        self.resync_s = resync_s
        self.monotonic = monotonic
        self.start: float | None = None  # wall time of t = 0
        self.first: float | None = None
        self.stop_requested = False
        self.stats = PaceStats()

    def wait(self, t: float, idle: Callable[[float], None]) -> None:
        """Return at the wall time of simulated time t, calling ``idle(timeout_s)`` meanwhile."""
        now = self.monotonic()
        if self.start is None:
            self.start = self.first = now - t / self.speed
        deadline = self.start + t / self.speed
        while not self.stop_requested:
            remaining = deadline - self.monotonic()
            if remaining <= 0:
                break
            before = self.monotonic()
            idle(remaining)
            self.stats.idle_s += self.monotonic() - before
        now = self.monotonic()
        late = max(0.0, now - deadline)
        st = self.stats
        st.ticks += 1
        st.lateness_s.append(late)
        if late > self.io_wall_s:
            st.overruns += 1
        if late > self.resync_s:
            self.start = now - t / self.speed
            st.resyncs += 1
        st.wall_s = now - self.first


class VehicleIOBlock:
    """The wall-clock pacing and every vehicle's MAVLink I/O, at the I/O rate.

    ``vehicles`` in server order (the leader first); ``fleet_index[k]``: vehicle k's row in the
    fleet state; ``estimate(tick, t, bus)`` -> (positions, velocities) (N, 3) of every aircraft
    as its own navigation knows it (fleet order); ``gps(tick)`` -> (fix times, positions,
    velocities, valid) of every aircraft's newest GNSS fix, or None for the truth."""

    name = "vehicles"
    at_end = False
    inputs = (keys.AIRCRAFT,)
    optional_inputs = (keys.RC_FRAMES_LEADER,)
    outputs = (keys.RC_PWM,)
    checked = (keys.RC_PWM,)

    def __init__(
        self,
        vehicles: Sequence[Vehicle],
        fleet_index: Sequence[int],
        pacer: Pacer,
        period_ticks: int,
        estimate: Callable[[int, float, Bus], tuple[np.ndarray, np.ndarray]],
        gps: Callable[[int], tuple] | None,
        gps_sigma: tuple[float, float, float],
        leader_decoder=None,
        leader_index: int | None = None,
        initial_pwm: tuple[float, float, float] = (1500.0, 1500.0, 1000.0),
        servos: Callable[[], tuple | None] = lambda: None,
        airspeed: Callable[[object], np.ndarray] | None = None,
    ) -> None:
        """``servos()``: the FBWA's latest (aileron, elevator, throttle) arrays or None (the
        FBWA block fires after this one, so its outputs are read through this handle, as the
        servos show them now, rather than from the bus). ``airspeed(fleet_state)``: every
        aircraft's airspeed as its pitot reads it (m/s, fleet order; default the truth)."""
        self.vehicles = list(vehicles)
        self.fleet_index = list(fleet_index)
        self.pacer = pacer
        self.period_ticks = period_ticks
        self.estimate = estimate
        self.gps = gps
        self.gps_sigma = gps_sigma
        self.leader_decoder = leader_decoder
        self.leader_index = leader_index
        self.leader_pwm = list(initial_pwm)
        self.servos = servos
        self.airspeed = airspeed or (lambda st: st.airspeed_mps)
        self._socks = [v.sock for v in self.vehicles]
        self._by_fd = {v.sock.fileno(): v for v in self.vehicles}
        self._t = 0.0
        self._last_leader_frames = None

    def _idle(self, timeout: float) -> None:
        """Wait for datagrams up to ``timeout`` s and handle those that come."""
        try:
            ready, _, _ = select.select(self._socks, [], [], max(0.0, min(timeout, 0.05)))
        except (OSError, ValueError):
            time.sleep(max(0.0, min(timeout, 0.05)))
            return
        for s in ready:
            self._by_fd[s.fileno()].poll(self._t)

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        if self.pacer.stop_requested:
            return STOPPED
        self._t = t
        self.pacer.wait(t, self._idle)
        for v in self.vehicles:
            v.poll(t)
        st = bus[keys.AIRCRAFT]
        est_pos, est_vel = self.estimate(tick, t, bus)
        fix = self.gps(tick) if self.gps is not None else None
        surfaces = self.servos()
        self._leader_frames(bus)
        n_rows = len(st.airspeed_mps)
        pwm = np.empty((n_rows, 3))
        airspeed = self.airspeed(st)
        busy = self.pacer.stats.busy_share()
        for v, i in zip(self.vehicles, self.fleet_index, strict=True):
            if fix is None:
                gps = (t, st.position_m[i], st.velocity_mps[i], True)
            else:
                gps = (float(fix[0][i]), fix[1][i], fix[2][i], bool(fix[3][i]))
            out = (0.0, 0.0, 0.0) if surfaces is None else tuple(float(x[i]) for x in surfaces)
            v.load_permille = 0 if busy is None else round(1000 * busy)
            v.service(TelemetryState(
                t, est_pos[i], est_vel[i], st.euler_rad[i], st.rates_rps[i],
                float(airspeed[i]), out, gps, self.gps_sigma,
            ))  # fmt: skip
            if v.mode == MODE_AUTO and i == self.leader_index:
                pwm[i] = self.leader_pwm
            else:
                pwm[i] = v.fbwa_pwm(t)
        bus[keys.RC_PWM] = pwm
        return STOPPED if self.pacer.stop_requested else None

    def _leader_frames(self, bus: Bus) -> None:
        """The leader's PWM from its guidance's newest override frame (decoded once)."""
        frames = bus.get(keys.RC_FRAMES_LEADER)
        if self.leader_decoder is None or frames is None or frames is self._last_leader_frames:
            return
        self._last_leader_frames = frames
        from testbed.autopilot.rc_override import MalformedFrameError

        if frames[0] is None:
            return
        try:
            msg = self.leader_decoder.decode(frames[0])
        except MalformedFrameError:
            return
        for c, value in enumerate((msg.roll_pwm, msg.pitch_pwm, msg.throttle_pwm)):
            if value is not None:
                self.leader_pwm[c] = float(value)


class VehicleFBWABlock:
    """The Python FBWA of every aircraft on ``rc.pwm``, each with its vehicle's parameters: a
    PARAM_SET replaces the parameters object the vehicle holds, and the next firing flies with
    it (gains, limits and filters; the controller's states carry over, as ArduPilot's do).

    Aircraft flying the same parameters object share one vectorised :class:`FBWA` (the same
    arithmetic per row); an aircraft whose parameters change leaves its group for one of its
    own, its controller states copied over."""

    name = "fbwa"
    at_end = False
    inputs = (keys.RC_PWM, keys.AIRCRAFT)
    outputs = (keys.SURFACE_COMMANDS, keys.FBWA_TARGETS)
    checked = (keys.SURFACE_COMMANDS,)

    def __init__(self, params_of: Sequence[Callable[[], FBWAParams]], period_ticks: int,
                 rate_hz: float) -> None:  # fmt: skip
        """``params_of[i]``: the parameters aircraft i (fleet order) flies with now."""
        self.params_of = list(params_of)
        self.period_ticks = period_ticks
        self.rate_hz = rate_hz
        self.groups: list[tuple[np.ndarray, FBWA]] = []
        by_params: dict[int, list[int]] = {}
        for i, get in enumerate(self.params_of):
            by_params.setdefault(id(get()), []).append(i)
        for rows in by_params.values():
            self.groups.append((np.array(rows), FBWA(len(rows), rate_hz,
                                                     self.params_of[rows[0]]())))  # fmt: skip
        self.retunes = 0
        self.last: tuple | None = None  # the latest (aileron, elevator, throttle) arrays

    def _regroup(self) -> None:
        """Move every aircraft whose parameters are no longer its group's into a group of its
        own (states copied)."""
        groups = []
        for rows, fbwa in self.groups:
            moved = [k for k, i in enumerate(rows) if self.params_of[i]() is not fbwa.params]
            if not moved:
                groups.append((rows, fbwa))
                continue
            self.retunes += len(moved)
            kept = [k for k in range(len(rows)) if k not in moved]
            if kept:
                groups.append((rows[kept], take_rows(fbwa, kept, fbwa.params, self.rate_hz)))
            for k in moved:
                params = self.params_of[rows[k]]()
                groups.append((rows[[k]], take_rows(fbwa, [k], params, self.rate_hz)))
        self.groups = groups

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        pwm = bus[keys.RC_PWM]
        st = bus[keys.AIRCRAFT]
        if any(self.params_of[i]() is not f.params for rows, f in self.groups for i in rows):
            self._regroup()
        n = len(self.params_of)
        out = np.zeros((5, n))
        for rows, fbwa in self.groups:
            r = fbwa.step(
                pwm[rows, 0], pwm[rows, 1], pwm[rows, 2], st.euler_rad[rows, 0],
                st.euler_rad[rows, 1], st.rates_rps[rows, 0], st.rates_rps[rows, 1],
                st.airspeed_mps[rows],
            )  # fmt: skip
            out[:, rows] = (r.aileron, r.elevator, r.throttle, r.roll_target_rad,
                            r.pitch_target_rad)  # fmt: skip
        bus[keys.SURFACE_COMMANDS] = self.last = (out[0], out[1], out[2])
        bus[keys.FBWA_TARGETS] = (out[3], out[4])
        return None


_LOOP_STATE = ("target", "integ", "err", "deriv", "last_deg")


def take_rows(fbwa: FBWA, rows: Sequence[int], params: FBWAParams, rate_hz: float) -> FBWA:
    """A new FBWA for rows ``rows`` of ``fbwa`` flying ``params``, with those rows' controller
    states (rate-loop targets, integrators, filters, last outputs) carried over."""
    new = FBWA(len(rows), rate_hz, params)
    idx = list(rows)
    for attr in ("roll", "pitch"):
        old_loop, new_loop = getattr(fbwa, attr), getattr(new, attr)
        for name in _LOOP_STATE:
            setattr(new_loop, name, np.array(getattr(old_loop, name))[idx].copy())
        new_loop.started = old_loop.started
    return new
