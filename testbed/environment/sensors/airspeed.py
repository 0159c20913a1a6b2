"""Pitot-static airspeed sensor (MS4525DO-class differential pressure), vectorised over agents.

Model, per agent k and per call (units: Pa, m/s, kg/m^3):

    q = 0.5 rho V^2 + offset_k + sigma_q n,        n ~ N(0, 1) white, one draw per call
    V_meas = sign(q) sqrt(2 |q| / rho), clipped at 0  (= sqrt(2 max(q, 0) / rho))

``offset_k`` is a constant drawn once per run per agent, N(0, offset_sigma_pa^2). The clip is
what a reading of a negative differential pressure means for a forward-facing pitot (zero
airspeed); it only matters near V = 0, far below the 15-25 m/s envelope (q ~ 138-383 Pa).

Sensitivity (environment_facts §2.4): dV ~ dq / (rho V), so 1.5 Pa gives ~0.06 m/s at 20 m/s
and rho = 1.225 kg/m^3.

Randomness: agent k's draws come only from ``rngs[k]``: first its offset draw (always made, even
when offset_sigma_pa is 0, so the noise sequence does not depend on the offset setting), then one
noise draw per :meth:`AirspeedSensor.measure` call.

For a few sensors (n <= :data:`SCALAR_SENSORS`) and an array of densities, :meth:`AirspeedSensor.
measure` computes in Python floats: the same IEEE operations in the same order (``sqrt`` is
correctly rounded), so the same bits as its numpy form, without a dozen numpy calls.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.environment.sensors.gps import NormalStream, check_generators, check_nonnegative

Array = NDArray[np.float64]

SCALAR_SENSORS = 8
"""Up to this many sensors, :meth:`AirspeedSensor.measure` computes in Python floats."""


@dataclass(frozen=True)
class AirspeedParams:
    """Airspeed-sensor error parameters (environment_facts §2.4 and §4 item 6).

    Attributes:
        diff_pressure_sigma_pa: white differential-pressure noise sigma per reading, Pa. Facts
            §4.6: 1-2 Pa (PX4 Gazebo plugin 1 Pa, SwarmLab 2 Pa, ArduPilot SITL +-2 Pa); 1.5 Pa
            is the middle.
        offset_sigma_pa: sigma of the constant differential-pressure offset drawn per run per
            agent, Pa. Its magnitude is unsourced (facts §4.6: MS4525 offsets and temperature
            drift are reported, not quantified); 1 Pa (~0.04 m/s at 20 m/s) is a placeholder of
            the same order as the noise, i.e. a sensor zeroed at power-up. Sweep it.
    """

    diff_pressure_sigma_pa: float = 1.5
    offset_sigma_pa: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            check_nonnegative(f.name, getattr(self, f.name))

    @classmethod
    def ideal(cls) -> AirspeedParams:
        """No noise and no offset: readings equal the truth bit for bit."""
        return cls(diff_pressure_sigma_pa=0.0, offset_sigma_pa=0.0)


class AirspeedSensor:
    """n airspeed sensors; each :meth:`measure` call is one reading of every sensor."""

    def __init__(
        self, params: AirspeedParams, n_agents: int, rngs: Sequence[np.random.Generator]
    ) -> None:
        """Set up n_agents sensors and draw their offsets.

        Args:
            params: error parameters.
            n_agents: number of sensors (agents), >= 1.
            rngs: one generator per agent (``testbed.seeds.generators(seed, "airspeed", n)``).
        """
        self.params = params
        self._rngs = check_generators(rngs, n_agents)
        self.n_agents = int(n_agents)
        unit = np.array([r.standard_normal() for r in self._rngs])
        self._offset_pa: Array = params.offset_sigma_pa * unit
        self._offset_list: list[float] = self._offset_pa.tolist()  # the same, as floats
        self._stream = NormalStream(self._rngs, 1)

    @property
    def offset_pa(self) -> Array:
        """(n,) the constant differential-pressure offsets of this run, Pa (a copy)."""
        return self._offset_pa.copy()

    def measure(self, true_airspeed: ArrayLike, rho: ArrayLike) -> Array:
        """One reading per agent.

        Args:
            true_airspeed: (n,) true airspeed (magnitude), m/s.
            rho: air density, kg/m^3, > 0: a float or an (n,) array.

        Returns:
            (n,) measured airspeed, m/s, >= 0. Where the pressure error is exactly 0 (ideal
            parameters) the truth is returned unchanged, bit for bit.
        """
        v = np.asarray(true_airspeed, dtype=float)
        if v.shape != (self.n_agents,):
            raise ValueError(f"true_airspeed must have shape ({self.n_agents},), got {v.shape}")
        if (self.n_agents <= SCALAR_SENSORS and isinstance(rho, np.ndarray)
                and rho.dtype == np.float64 and rho.shape == v.shape):  # fmt: skip
            return self._measure_scalars(v, rho)
        rho_a = np.broadcast_to(np.asarray(rho, dtype=float), v.shape)
        if not np.all(np.isfinite(rho_a) & (rho_a > 0.0)):
            raise ValueError(f"rho must be finite and > 0 kg/m^3, got {rho!r}")
        dq = self._offset_pa + self.params.diff_pressure_sigma_pa * self._stream.next()[:, 0]
        q = 0.5 * rho_a * v * v + dq
        v_meas = np.sqrt(2.0 * np.maximum(q, 0.0) / rho_a)
        return np.where(dq != 0.0, v_meas, v)

    def _measure_scalars(self, v: Array, rho: Array) -> Array:
        """:meth:`measure` in Python floats (the same operations in the same order)."""
        return self.measure_floats(v.tolist(), rho.tolist())

    def measure_floats(self, true_airspeed: list[float], rho: list[float]) -> Array:
        """:meth:`measure` of n Python floats each (true airspeed m/s, density kg/m^3), in
        Python floats: the same operations in the same order, so the same bits (for a caller
        that has the values as floats already)."""
        if len(true_airspeed) != self.n_agents or len(rho) != self.n_agents:
            raise ValueError(f"true_airspeed and rho must hold {self.n_agents} values each")
        for r in rho:
            if not 0.0 < r < math.inf:
                raise ValueError(f"rho must be finite and > 0 kg/m^3, got {rho!r}")
        sigma = self.params.diff_pressure_sigma_pa
        draws = self._stream.next()[:, 0].tolist()
        out = []
        for vk, r, offset, z in zip(true_airspeed, rho, self._offset_list, draws,
                                    strict=True):  # fmt: skip
            dq = offset + sigma * z
            if dq != 0.0:
                q = 0.5 * r * vk * vk + dq
                q = q if (q != q or q > 0.0) else 0.0  # np.maximum(q, 0.0)
                vk = math.sqrt(2.0 * q / r)
            out.append(vk)
        return np.array(out)
