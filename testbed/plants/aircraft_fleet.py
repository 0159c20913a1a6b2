"""n JSBSim aircraft stepped in lockstep, as a plant of :mod:`testbed.sim`.

Each aircraft is its own FGFDMExec with its own property tree and seeds, so aircraft never share
state: stepping ten together gives the same trajectories as stepping each alone.

Bus keys: reads ``surface.commands`` (aileron, elevator, throttle arrays (n,), normalised) from
the Python FBWA, or ``rc.pwm`` ((n, 3) roll, pitch, throttle PWM, us) for aircraft flying the
FBWA system of :mod:`testbed.autopilot.fbwa_jsbsim` (written into the FDMs when the array
changes; the first one engages the autopilots); publishes ``aircraft`` (:class:`FleetState`,
arrays over aircraft, SI units, in E and the body frame). Faults act on it through the handle
``fleet`` (:meth:`AircraftFleet.freeze`, ``aircraft[k].set_failure``); its report names the
aircraft whose FDM ended the run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.arrays import use_kernels
from testbed.plants.jsbsim_aircraft import JSBSimAircraft
from testbed.sim import Bus, Report
from testbed.units import FT

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FleetState:
    """Arrays over aircraft: position_m, velocity_mps (n, 3) in E (NED); euler_rad (n, 3) roll,
    pitch, yaw; rates_rps (n, 3) body p, q, r; airspeed_mps, alpha_rad, beta_rad (n,)."""

    position_m: Array
    velocity_mps: Array
    euler_rad: Array
    rates_rps: Array
    airspeed_mps: Array
    alpha_rad: Array
    beta_rad: Array


# The properties read at every publish, in this order (JSBSimAircraft.READ keys).
_PUBLISH_KEYS = (
    "lat", "lon", "h", "vn", "ve", "vd", "phi", "theta", "psi", "p", "q", "r", "vt", "alpha",
    "beta", "h_agl", "wow",
)  # fmt: skip

_THETA_LIMIT = math.radians(85)  # as JSBSimAircraft.status
ORDERS = ("aircraft", "tick")
"""How :meth:`AircraftFleet.advance` steps the aircraft over a stretch between block ticks:
``aircraft`` (the default), each aircraft's steps back to back, or ``tick``, every aircraft one
step at a time. The results are the same (the FDMs share nothing, and the failure the stretch
ends on is found the same way), but one FDM's working set stays in the core's caches over its
own steps, while tick by tick over many FDMs it does not: a step of an engaged X8 cost 23.4 us
tick by tick against 22.5 us by aircraft at 3 aircraft, 40 against 27 at 30 and 50 against 27
at 100 (6-step stretches, AMD EPYC with 1 MB of L2 per core, the CI machine)."""


class AircraftFleet:
    """Plant adapter for a list of :class:`JSBSimAircraft` sharing one physics step.

    Publishing reads the 17 state properties of every aircraft through one flat list of bound
    getters and converts them with array operations (the same arithmetic, in the same order, as
    :meth:`JSBSimAircraft.state`, so the states are bit-identical to it), in one compiled call
    (:mod:`testbed.plants.fleet_kernel`) unless ``kernels="numpy"``: some forty numpy calls on
    (n, 3) arrays cost about 100 us a publish for three aircraft, the kernel about 10 us on top
    of the 51 property reads (benchmarks/plant_cost.py).
    """

    inputs = ()
    optional_inputs = (keys.SURFACE_COMMANDS, keys.RC_PWM)
    outputs = (keys.AIRCRAFT,)

    def __init__(
        self,
        aircraft: list[JSBSimAircraft],
        ids: Sequence[str] | None = None,
        pwm_properties: Sequence[str] = (),
        kernels: str | None = None,
        order: str = "aircraft",
    ) -> None:
        """``ids``: a name per aircraft for the report (default ``aircraft k``);
        ``pwm_properties``: the (engage, roll, pitch, throttle PWM) properties of an autopilot
        system flying inside the FDMs, which ``rc.pwm`` is written to (empty: none);
        ``kernels``: ``"kernel"`` or ``"numpy"`` (None: :data:`testbed.arrays.KERNELS`), how
        :meth:`publish` converts the states (the same bits either way); ``order``: how
        :meth:`advance` steps the aircraft, ``"tick"`` (all aircraft a step at a time) or
        ``"aircraft"`` (each aircraft's stretch back to back; the default), the same result
        either way (:data:`ORDERS`)."""
        if order not in ORDERS:
            raise ValueError(f"unknown order {order!r}: choose one of {', '.join(ORDERS)}")
        self.order = order
        self.aircraft = aircraft
        self.ids = list(ids) if ids is not None else [f"aircraft {k}" for k in range(len(aircraft))]
        self.failed: tuple[int, str] | None = None
        self.impact: dict[str, float] = {}  # how the failed aircraft met the ground, if it did
        self._getters = [a.getter(k) for a in aircraft for k in _PUBLISH_KEYS]
        self._setters = [s for a in aircraft for s in a.command_setters()]
        # (engaged, roll, pitch, throttle PWM) nodes, or None
        fbwa = [a.system_nodes(tuple(pwm_properties)) for a in aircraft]
        self._pwm_setters = [n.set_double_value for nodes in fbwa if nodes for n in nodes[1:]]
        self._engage = [nodes[0].set_double_value for nodes in fbwa if nodes]
        if self._engage and len(self._engage) != len(aircraft):
            raise ValueError("either every aircraft of a fleet flies the FBWA system or none")
        self._last_pwm = None
        origins = [a.origin for a in aircraft]
        radii = [o.radii() for o in origins]
        self._lat0 = np.array([o.lat_deg for o in origins])
        self._lon0 = np.array([o.lon_deg for o in origins])
        self._alt0 = np.array([o.alt_m for o in origins])
        self._m = np.array([r[0] for r in radii])
        self._n = np.array([r[1] for r in radii])
        self._cos_lat0 = np.array([math.cos(math.radians(o.lat_deg)) for o in origins])
        # the same per aircraft, as rows, for the publish kernel
        self._origin = np.array([self._lat0, self._lon0, self._alt0, self._m, self._n,
                                 self._cos_lat0]).reshape(6, len(aircraft))  # fmt: skip
        self._kernel: Callable | None = None
        if use_kernels(kernels):  # loaded (or compiled, once) now: not inside the first period
            from testbed.plants.fleet_kernel import publish_kernel  # numba: imported here

            self._kernel = publish_kernel
        self.frozen = np.zeros(len(aircraft), dtype=bool)  # lost aircraft: no longer flown
        self._step_live()

    def publish(self, t: float, bus: Bus) -> str | None:
        raw = np.array([g() for g in self._getters]).reshape(len(self.aircraft), -1)
        if self._kernel is not None:
            # the numpy code below in one compiled call (fleet_kernel.publish_kernel), with the
            # same arrays: euler, rates, alpha and beta are views of raw, the others new
            k = len(raw)
            position, velocity, airspeed = np.empty((k, 3)), np.empty((k, 3)), np.empty(k)
            every = self._kernel(raw, self._origin, self.frozen, position, velocity, airspeed)
            if every >= 0:
                bus[keys.AIRCRAFT] = FleetState(position, velocity, raw[:, 6:9], raw[:, 9:12],
                                                airspeed, raw[:, 13], raw[:, 14])  # fmt: skip
                return None if every else self._check()
        position = np.empty((len(raw), 3))
        position[:, 0] = np.radians(raw[:, 0] - self._lat0) * self._m
        position[:, 1] = np.radians(raw[:, 1] - self._lon0) * self._n * self._cos_lat0
        position[:, 2] = self._alt0 - raw[:, 2]
        bus[keys.AIRCRAFT] = FleetState(
            position_m=position,
            velocity_mps=FT * raw[:, 3:6],
            euler_rad=raw[:, 6:9],
            rates_rps=raw[:, 9:12],
            airspeed_mps=FT * raw[:, 12],
            alpha_rad=raw[:, 13],
            beta_rad=raw[:, 14],
        )
        # JSBSimAircraft.status on the values just read; the per-aircraft check names the first
        # failure only when something is wrong
        vt, theta, p_rate, h_agl, wow = raw[:, 12], raw[:, 7], raw[:, 9], raw[:, 15], raw[:, 16]
        finite = np.isfinite(raw[:, [0, 1, 2, 12, 6, 7, 9]]).all(axis=1)
        flying = (
            finite & (wow <= 0.5) & (h_agl > 0.0) & (FT * vt >= 3.0)
            & (np.abs(theta) <= _THETA_LIMIT) & (np.abs(p_rate) <= 20.0)
        )  # fmt: skip
        return None if (flying | self.frozen).all() else self._check()

    def advance(self, dt: float, steps: int, bus: Bus) -> tuple[int, str | None]:
        commands = bus.get(keys.SURFACE_COMMANDS)
        if commands is not None:
            ail, elev, thr = (np.asarray(c, dtype=float).tolist() for c in commands)
            for k, setter in enumerate(self._setters):  # per aircraft: aileron, elevator, thr
                setter((ail, elev, thr)[k % 3][k // 3])
        pwm = bus.get(keys.RC_PWM)
        if pwm is not None and pwm is not self._last_pwm and self._pwm_setters:
            if self._last_pwm is None:
                for engage in self._engage:
                    engage(1.0)
            self._last_pwm = pwm
            for setter, value in zip(self._pwm_setters, pwm.ravel().tolist(), strict=True):
                setter(value)
        if self.order == "aircraft":
            return self._advance_by_aircraft(steps)
        runs, checks = self._runs, self._checks
        for done in range(steps):
            for run in runs:
                run()
            # every step: ground contact or a NaN state (two reads per aircraft); the full status
            # (attitude and airspeed limits too) at the next publish, at most one block period on
            for h_agl, wow in checks:
                if not h_agl() > 0.0 or wow() > 0.5:
                    status = self._check()
                    if status is not None:
                        return done + 1, status
                    break
        return steps, None

    def _advance_by_aircraft(self, steps: int) -> tuple[int, str | None]:
        """:meth:`advance` with each aircraft's steps back to back: the same result.

        The aircraft go from the last to the first, each stepping at most up to the earliest
        per-step trigger (ground contact or a NaN state) met so far. The tick by tick order would
        stop at that step, S, and name the first aircraft, by index, whose status is not None
        then. Every aircraft before the lowest-indexed one that triggered at S was stepped after
        it, so exactly S steps, and that one's own status is not None (a trigger always gives a
        status: :func:`~testbed.plants.jsbsim_aircraft.flight_status`): the check reads only
        aircraft that stand at S. Aircraft after it may be a few steps ahead in their FDMs,
        which nothing reads again: the run ends there."""
        limit, triggered = steps, False
        for run, (h_agl, wow) in self._reversed:
            for done in range(limit):
                run()
                if not h_agl() > 0.0 or wow() > 0.5:
                    limit, triggered = done + 1, True
                    break
        if not triggered:
            return steps, None
        status = self._check()
        if status is None:  # cannot happen (see flight_status); never continue out of step
            raise RuntimeError("a per-step trigger without a failed aircraft")
        return limit, status

    def freeze(self, k: int) -> None:
        """Take aircraft k out of the simulation for good (a lost agent): it is no longer
        stepped or checked, and publishes the state it was lost in."""
        self.frozen[k] = True
        self._step_live()

    def _step_live(self) -> None:
        """The bound run() and per-step checks (height above ground, weight on wheels) of the
        aircraft still flown."""
        live = [a for a, frozen in zip(self.aircraft, self.frozen, strict=True) if not frozen]
        self._runs = [a.fdm.run for a in live]
        self._checks = [(a.getter("h_agl"), a.getter("wow")) for a in live]
        self._reversed = list(zip(self._runs, self._checks, strict=True))[::-1]

    def report(self, record) -> Report | None:
        """``failed``: the aircraft whose FDM ended the run and how (None when none did); after
        ground contact (``landed``, ``crashed``) also its sink rate (m/s), roll and pitch (deg)
        at contact."""
        if self.failed is None:
            return None
        index, status = self.failed
        return Report("failed", {"aircraft": self.ids[index], "status": status, **self.impact})

    def _check(self) -> str | None:
        """The first aircraft (by index) whose status is not None, and that status."""
        for k, a in enumerate(self.aircraft):
            if self.frozen[k]:
                continue
            status = a.status()
            if status is not None:
                self.failed = (k, status)
                if status in ("landed", "crashed"):
                    sink, roll, pitch = a.contact()
                    self.impact = {"sink_rate_mps": sink, "roll_deg": math.degrees(roll),
                                   "pitch_deg": math.degrees(pitch)}  # fmt: skip
                return status
        return None
