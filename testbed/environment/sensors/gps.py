"""GNSS receiver model and a simple GNSS-only state estimator, vectorised over agents.

Frames and units: positions and velocities are in E, the local NED frame (north, east, down), in
metres and m/s; times in seconds, ticks are physics ticks (t = tick / physics_hz).

Error model of a fix of agent k at GPS epoch j (per axis a in N, E, D):

    position = truth + s_a * (sqrt(1 - c) z_k,a(j) + sqrt(c) z_common,a(j)) + w_a * n1
    velocity = truth + v_a * n2

- z is a unit-variance first-order Gauss-Markov (GM) process with correlation time tau, stepped
  once per GPS epoch (period T) with the exact discretisation
  z <- exp(-T/tau) z + sqrt(1 - exp(-2T/tau)) n, and started from its stationary N(0, 1). The
  error statistics therefore do not depend on the GPS rate (environment_facts §4 item 4: step at
  the GNSS rate, not the simulation dt; SwarmLab's error grew with the step rate, §2.3).
- s_a = ``position_sigma_m`` (N, E) or ``vertical_sigma_m`` (D): the stationary sigma of the GM
  error. A fraction c = ``common_mode_fraction`` of its variance is shared by all receivers
  (z_common, one process from ``common_rng``): the inter-agent error correlation is c.
- w_a, v_a: white noise per fix (``white_sigma_m`` / ``white_vertical_sigma_m``,
  ``velocity_sigma_mps`` / ``vertical_velocity_sigma_mps``); n1, n2 are independent N(0, 1).

A fix measured at tick i becomes available at tick i + ``latency_ticks``.

Randomness: agent k's draws come only from ``rngs[k]``, in a fixed order (3 draws for the initial
GM state, then 9 per GPS epoch: 3 GM, 3 white position, 3 velocity, each N, E, D), whatever the
parameters (a zero sigma still consumes its draws, so changing one sigma leaves the other noise
unchanged), whatever the number of agents and whether the agent is in an outage. The common
process draws 3 + 3 per epoch from ``common_rng``, only when ``common_mode_fraction > 0``.
"""

from __future__ import annotations

import math
import numbers
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.arrays import frozen_from, use_kernels
from testbed.sim import period_in_ticks

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# Standard-normal draws per agent per GPS epoch: GM driving (3), white position (3), velocity (3).
_DRAWS_PER_EPOCH = 9


# ---------------------------------------------------------------------------------------------
# Shared helpers (also used by the airspeed sensor)


def check_generators(
    rngs: Sequence[np.random.Generator], n_agents: int
) -> list[np.random.Generator]:
    """Validate ``n_agents`` (an int >= 1) and one Generator per agent; return them as a list."""
    if isinstance(n_agents, bool) or not isinstance(n_agents, int | np.integer) or n_agents < 1:
        raise ValueError(f"n_agents must be an integer >= 1, got {n_agents!r}")
    rngs = list(rngs)
    if len(rngs) != n_agents:
        raise ValueError(f"rngs: need one generator per agent ({n_agents}), got {len(rngs)}")
    for k, r in enumerate(rngs):
        if not isinstance(r, np.random.Generator):
            raise ValueError(f"rngs[{k}] must be a numpy.random.Generator, got {type(r).__name__}")
    return rngs


class NormalStream:
    """Successive standard-normal draws of shape (n_agents, width); row k from ``rngs[k]`` only.

    The draws are taken in chunks for speed. ``Generator.standard_normal`` keeps no state between
    calls, so a (chunk, width) draw is the same sequence as ``chunk`` draws of ``width``: chunking
    does not change the values. The default chunk holds at most 256 rows and about 2**18 numbers
    (2 MiB) in all.
    """

    def __init__(
        self, rngs: Sequence[np.random.Generator], width: int, chunk: int | None = None
    ) -> None:
        self._rngs = list(rngs)
        self._width = int(width)
        if chunk is None:
            chunk = min(256, max(1, 2**18 // (len(self._rngs) * self._width)))
        self._chunk = int(chunk)
        self._buf: Array = np.empty((len(self._rngs), 0, self._width))
        self._i = 0

    def next(self) -> Array:
        """The next (n_agents, width) block of N(0, 1) draws (a view; do not modify)."""
        if self._i >= self._buf.shape[1]:
            self._buf = np.stack(
                [r.standard_normal((self._chunk, self._width)) for r in self._rngs]
            )
            self._i = 0
        out = self._buf[:, self._i, :]
        self._i += 1
        return out


def check_nonnegative(name: str, value: float) -> None:
    """ValueError naming ``name`` unless ``value`` is a finite real >= 0."""
    if not (isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def add_error(truth: Array, error: Array) -> Array:
    """truth + error, but exactly ``truth`` (bit for bit, even -0.0) where the error is 0."""
    return np.where(error != 0.0, truth + error, truth)


# ---------------------------------------------------------------------------------------------
# Parameters

GNSS_VERTICAL_RATIO = 2.0
"""Vertical over horizontal GNSS position error (both the Gauss-Markov and the white sigmas).
GNSS vertical error is about twice the horizontal: SwarmLab's GPS model (lis-epfl/swarmlab)
uses 0.4 m vertical against 0.21 m per horizontal axis (1.9), and a Pixhawk with a u-blox NEO-M8N
is described as about 2.5 m CEP horizontal and 5 m vertical."""

_WHITE_SIGMA_M = 0.3  # the default white_sigma_m (its vertical counterpart scales it)


@dataclass(frozen=True)
class GpsParams:
    """GNSS error parameters (non-RTK u-blox M8/M9 class). Defaults: environment_facts §4 item 4.

    Attributes:
        position_sigma_m: stationary sigma of the horizontal GM error, per axis (N and E), m.
            Facts §4.4: 1.3-2.1 m per axis (M9N ~1.5 m CEP to M8 2.5 m CEP, CEP = 1.1774 sigma).
        vertical_sigma_m: stationary sigma of the vertical (D) GM error, m. Facts §4.4:
            sigma_v ~ 2 sigma_h (SwarmLab ratio 0.4/0.21; "~5 m vertical" for the M8N [U]).
        correlation_time_s: tau of the GM error, s; > 0. ``math.inf`` is allowed and gives a
            random constant bias per run (drawn from N(0, sigma^2), never changing). Facts §4.4:
            60 s (PX4) to 1100 s (SwarmLab, Beard & McLain); 300 s is the suggested middle [U].
        white_sigma_m: white position noise per fix, horizontal, per axis, m. Not sourced [U]:
            0.3 m is a small fix-to-fix jitter on top of the slowly wandering GM error; at the
            default sigma_h it adds 4 % to the error variance (total 1.53 m per axis), so the
            total stays in the §4.4 range, and it gives a differentiated position a realistic
            (non-smooth) high-frequency content.
        white_vertical_sigma_m: white position noise per fix, vertical, m; the same
            vertical/horizontal ratio as the GM sigmas, :data:`GNSS_VERTICAL_RATIO` [U] (the
            scenario's ``environment.gps`` applies it to a ``white_sigma_m`` it is given).
        velocity_sigma_mps: white velocity noise per fix, horizontal, per axis, m/s. Facts §4.4:
            0.05 m/s (u-blox M8 datasheet; SwarmLab).
        vertical_velocity_sigma_mps: white velocity noise per fix, vertical, m/s. Facts §4.4:
            0.1 m/s [U].
        latency_s: delay from the measurement epoch to the fix being available, s; rounded to the
            nearest whole physics tick (0.12 s at 120 Hz is 14 ticks = 0.1167 s). Facts §2.1,
            §4.4: 120 ms (ArduPilot u-blox M8 lag; PX4 SITL 0.12 s; PX4 EKF2 110 ms).
        common_mode_fraction: fraction in [0, 1] of the GM error variance shared by all receivers
            (common ionosphere/ephemeris error). Facts §4.4: unsourced, default 0, sweep it.
    """

    position_sigma_m: float = 1.5
    vertical_sigma_m: float = 3.0
    correlation_time_s: float = 300.0
    white_sigma_m: float = _WHITE_SIGMA_M
    white_vertical_sigma_m: float = GNSS_VERTICAL_RATIO * _WHITE_SIGMA_M
    velocity_sigma_mps: float = 0.05
    vertical_velocity_sigma_mps: float = 0.1
    latency_s: float = 0.12
    common_mode_fraction: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name != "correlation_time_s":
                check_nonnegative(f.name, getattr(self, f.name))
        tau = self.correlation_time_s
        if not (isinstance(tau, numbers.Real) and tau > 0.0 and not math.isnan(tau)):
            raise ValueError(f"correlation_time_s must be > 0 (math.inf allowed), got {tau!r}")
        if self.common_mode_fraction > 1.0:
            raise ValueError(
                f"common_mode_fraction must be in [0, 1], got {self.common_mode_fraction!r}"
            )

    @classmethod
    def ideal(cls) -> GpsParams:
        """No error and no latency: fixes equal the truth bit for bit."""
        return cls(
            position_sigma_m=0.0,
            vertical_sigma_m=0.0,
            white_sigma_m=0.0,
            white_vertical_sigma_m=0.0,
            velocity_sigma_mps=0.0,
            vertical_velocity_sigma_mps=0.0,
            latency_s=0.0,
        )


# ---------------------------------------------------------------------------------------------
# Fixes and the receiver


@dataclass(frozen=True)
class GpsFix:
    """The newest fix of each agent (:meth:`GpsReceiver.latest` hands out copies, owned by this
    object; :meth:`GpsReceiver.latest_shared` the receiver's own arrays, to be read at once).

    Attributes:
        t_fix_s: (n,) measurement time of the fix, s (the fix describes the state at this time,
            not at the time it became available); NaN where ``valid`` is False.
        position: (n, 3) measured position in E (N, E, D), m; NaN where not valid.
        velocity: (n, 3) measured velocity in E, m/s; NaN where not valid.
        valid: (n,) True once the agent has had at least one fix available.
    """

    t_fix_s: Array
    position: Array
    velocity: Array
    valid: BoolArray

    def age_s(self, t: float) -> Array:
        """(n,) age of each fix at time t, s (t - t_fix_s; NaN where not valid)."""
        return t - self.t_fix_s


@dataclass(frozen=True)
class _Pending:
    available_tick: int
    t_fix_s: float
    position: Array
    velocity: Array
    produced: BoolArray


class GpsReceiver:
    """n GNSS receivers sampled at ``rate_hz`` on the physics tick grid.

    Call :meth:`measure` on every GPS tick (multiples of :attr:`period_ticks`; skipped epochs are
    stepped over, consuming their draws, so the errors depend only on time) and :meth:`latest`
    on any tick (non-decreasing) to read the newest available fix. Within a tick, call
    ``measure`` before ``latest`` so that a zero latency fix is seen on its own tick.

    Outages: :meth:`set_outage` marks agents whose receivers produce no fix; their ``latest``
    keeps the last fix produced before the outage. The outage is applied at the measurement
    epoch (a fix measured before the outage started is still delivered after its latency), and
    the GM error keeps evolving through an outage (its draws are consumed as usual), so the
    errors after an outage are those of a run without it.
    """

    def __init__(
        self,
        params: GpsParams,
        n_agents: int,
        rngs: Sequence[np.random.Generator],
        common_rng: np.random.Generator | None,
        rate_hz: float,
        physics_hz: float,
        kernels: str | None = None,
    ) -> None:
        """Set up n_agents receivers.

        Args:
            params: error parameters.
            n_agents: number of receivers (agents), >= 1.
            rngs: one generator per agent (``testbed.seeds.generators(seed, "gps", n)``).
            common_rng: the generator of the common-mode process
                (``testbed.seeds.generator(seed, "gps")``); required when
                ``params.common_mode_fraction > 0``, unused otherwise.
            rate_hz: GPS rate, Hz; must divide ``physics_hz`` into whole ticks.
            physics_hz: physics tick rate, Hz.
            kernels: ``"kernel"`` (a compiled epoch, :func:`testbed.loop_kernels.
                gps_fix_kernel`, the same bits) or ``"numpy"``; None: the default
                :data:`testbed.arrays.KERNELS`.
        """
        self._kernel = None
        if use_kernels(kernels):  # loaded (or compiled, once) now, not in the first epoch
            from testbed.loop_kernels import gps_fix_kernel  # numba: imported here

            self._kernel = gps_fix_kernel
        self.params = params
        self._rngs = check_generators(rngs, n_agents)
        self.n_agents = int(n_agents)
        c = params.common_mode_fraction
        if c > 0.0 and not isinstance(common_rng, np.random.Generator):
            raise ValueError(
                "common_rng: a numpy.random.Generator is required when "
                f"common_mode_fraction > 0 (got {c:g})"
            )
        if not (math.isfinite(physics_hz) and physics_hz > 0):
            raise ValueError(f"physics_hz must be a finite number > 0, got {physics_hz!r}")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
        self.physics_hz = float(physics_hz)
        self.rate_hz = float(rate_hz)
        self.period_ticks: int = period_in_ticks(self.physics_hz, self.rate_hz)
        self.latency_ticks: int = math.floor(params.latency_s * self.physics_hz + 0.5)

        T = self.period_ticks / self.physics_hz  # GPS period, s
        tau = params.correlation_time_s
        self._phi = math.exp(-T / tau)  # 1 for tau = inf
        self._drive = math.sqrt(-math.expm1(-2.0 * T / tau))  # 0 for tau = inf
        self._w_ind = math.sqrt(1.0 - c)
        self._w_com = math.sqrt(c)
        self._gm_sigma = np.array([params.position_sigma_m] * 2 + [params.vertical_sigma_m])
        self._white_sigma = np.array([params.white_sigma_m] * 2 + [params.white_vertical_sigma_m])
        self._vel_sigma = np.array(
            [params.velocity_sigma_mps] * 2 + [params.vertical_velocity_sigma_mps]
        )

        # Unit-variance GM states, stationary: the state one GPS period before the first epoch.
        self._z = np.stack([r.standard_normal(3) for r in self._rngs])
        self._common_rng = common_rng if c > 0.0 else None
        self._z_common = (
            self._common_rng.standard_normal(3) if self._common_rng is not None else np.zeros(3)
        )
        self._stream = NormalStream(self._rngs, _DRAWS_PER_EPOCH)

        self._outage = np.zeros(self.n_agents, dtype=bool)
        self._last_measure_tick: int | None = None
        self._last_latest_tick: int | None = None
        self._pending: deque[_Pending] = deque()
        self._t_fix = np.full(self.n_agents, np.nan)
        self._pos = np.full((self.n_agents, 3), np.nan)
        self._vel = np.full((self.n_agents, 3), np.nan)
        self._valid = np.zeros(self.n_agents, dtype=bool)

    # -- outages ------------------------------------------------------------------------------

    def set_outage(self, agent_mask: ArrayLike | None) -> None:
        """Set which agents are in a GNSS outage: (n,) bool, True = no fix; None clears all."""
        if agent_mask is None:
            self._outage = np.zeros(self.n_agents, dtype=bool)
            return
        mask = np.asarray(agent_mask)
        if mask.shape != (self.n_agents,) or mask.dtype != np.bool_:
            raise ValueError(
                f"agent_mask must be a bool array of shape ({self.n_agents},), "
                f"got {mask.dtype} {mask.shape}"
            )
        self._outage = mask.copy()

    @property
    def outage(self) -> BoolArray:
        """(n,) bool: agents currently in an outage (a copy)."""
        return self._outage.copy()

    # -- sampling -----------------------------------------------------------------------------

    def _step_epoch(self) -> tuple[Array, Array]:
        """Advance the GM states one GPS epoch; return (GM error (n, 3) m, draws (n, 9))."""
        w = self._stream.next()
        self._z = self._phi * self._z + self._drive * w[:, 0:3]
        if self._common_rng is not None:
            self._z_common = self._phi * self._z_common + self._drive * (
                self._common_rng.standard_normal(3)
            )
        gm = self._gm_sigma * (self._w_ind * self._z + self._w_com * self._z_common)
        return gm, w

    def measure(self, tick: int, true_pos: ArrayLike, true_vel: ArrayLike) -> None:
        """Take the fix of GPS epoch ``tick`` from the true state; it is available at
        ``tick + latency_ticks``.

        Args:
            tick: physics tick, a multiple of ``period_ticks``, later than the previous call.
            true_pos: (n, 3) true positions in E (N, E, D), m.
            true_vel: (n, 3) true velocities in E, m/s.
        """
        tick = int(tick)
        if tick < 0 or tick % self.period_ticks:
            raise ValueError(
                f"tick {tick} is not a GPS tick (a multiple of {self.period_ticks} physics ticks)"
            )
        last = self._last_measure_tick
        if last is not None and tick <= last:
            raise ValueError(f"tick {tick} is not after the previous GPS tick {last}")
        pos = np.asarray(true_pos, dtype=float)
        vel = np.asarray(true_vel, dtype=float)
        shape = (self.n_agents, 3)
        if pos.shape != shape or vel.shape != shape:
            raise ValueError(
                f"true_pos and true_vel must have shape {shape}, got {pos.shape} and {vel.shape}"
            )
        epochs = 1 if last is None else (tick - last) // self.period_ticks
        for _ in range(epochs - 1):  # skipped epochs: evolve the error, consume the draws
            self._step_epoch()
        self._last_measure_tick = tick
        produced = ~self._outage
        if self._kernel is not None:  # the last epoch and the fix in one compiled call
            w = self._stream.next()
            if self._common_rng is not None:
                self._z_common = self._phi * self._z_common + self._drive * (
                    self._common_rng.standard_normal(3)
                )
            position, velocity = np.empty(shape), np.empty(shape)
            if self._kernel(
                self._z, w, self._z_common, self._phi, self._drive, self._w_ind, self._w_com,
                self._gm_sigma, self._white_sigma, self._vel_sigma, pos, vel, position, velocity,
            ):  # fmt: skip
                raise RuntimeError("GNSS epoch: the kernel's shapes do not fit")
        else:
            gm, w = self._step_epoch()
            position = add_error(pos, gm + self._white_sigma * w[:, 3:6])
            velocity = add_error(vel, self._vel_sigma * w[:, 6:9])
        fix = frozen_from(
            _Pending,
            available_tick=tick + self.latency_ticks,
            t_fix_s=tick / self.physics_hz,
            position=position,
            velocity=velocity,
            produced=produced,
        )
        self._pending.append(fix)

    def latest(self, tick: int) -> GpsFix:
        """The newest fix of each agent available at ``tick`` (non-decreasing over calls)."""
        self._take(tick)
        return GpsFix(self._t_fix.copy(), self._pos.copy(), self._vel.copy(), self._valid.copy())

    def latest_shared(self, tick: int) -> GpsFix:
        """:meth:`latest` without the copies: the fix holds the receiver's own arrays, which
        later calls overwrite, so the caller reads it at once and neither keeps nor writes it
        (the per-tick state estimate does that)."""
        self._take(tick)
        return GpsFix(self._t_fix, self._pos, self._vel, self._valid)

    def _take(self, tick: int) -> None:
        """Take the fixes available at ``tick`` (non-decreasing over calls) as the newest."""
        tick = int(tick)
        if self._last_latest_tick is not None and tick < self._last_latest_tick:
            raise ValueError(f"tick {tick} is before the previous latest() tick")
        self._last_latest_tick = tick
        while self._pending and self._pending[0].available_tick <= tick:
            fix = self._pending.popleft()
            m = fix.produced
            if m.all():  # the usual case; the popped fix's arrays are ours to keep
                self._t_fix.fill(fix.t_fix_s)
                self._pos, self._vel = fix.position, fix.velocity
                self._valid.fill(True)
            else:
                self._t_fix[m] = fix.t_fix_s
                np.copyto(self._pos, fix.position, where=m[:, None])
                np.copyto(self._vel, fix.velocity, where=m[:, None])
                self._valid |= m


# ---------------------------------------------------------------------------------------------
# Estimator


class StateEstimator:
    """A stand-in for a GNSS/INS EKF: what the controllers use instead of the true state.

    position(t) = fix position + fix velocity * (t - t_fix) and velocity(t) = fix velocity, per
    agent, from the newest available fix (which is at least ``latency`` old). It dead-reckons
    over the fix age at constant velocity.

    What it omits against a real EKF (ArduPilot EKF3 / PX4 EKF2): no IMU propagation between
    fixes (so no acceleration over the fix age), no blending or smoothing of fixes (each fix is
    taken as is, so the white fix noise passes straight through), no covariance, gating or fusion
    of baro/airspeed/magnetometer, no attitude estimate. Its error is therefore the GNSS error
    (GM bias + white noise) plus the fix velocity error times the age, plus the truth's
    acceleration a times age^2 / 2: with 0.12 s latency at 5 Hz the age is 0.12-0.32 s, so a
    30 deg bank turn at 20 m/s (a ~ 5.7 m/s^2) adds up to ~0.3 m.

    Agents without a valid fix get NaN estimates. Stateless, so one instance can serve any
    number of receivers.
    """

    def estimate(self, t: float, fix: GpsFix) -> tuple[Array, Array]:
        """Estimate (position (n, 3) m, velocity (n, 3) m/s) in E at time t (s).

        Compute ``t`` as ``tick / physics_hz`` like the receiver does, so a fix taken this tick
        (zero latency) has age exactly 0 and the estimate is the fix itself, bit for bit.
        """
        age = t - fix.t_fix_s
        if np.any(age[fix.valid] < 0.0):
            raise ValueError(f"t = {t!r} s is before the time of a fix (fix from the future)")
        dr = fix.velocity * age[:, None]
        position = np.where((age != 0.0)[:, None], fix.position + dr, fix.position)
        return position, fix.velocity.copy()
