"""PID with feedforward, output limits, anti-windup and a filtered derivative (Sec. VI).

    output = clamp(ff + kp e + ki integral(e) + kd d_f(e), lo, hi)

Anti-windup as Sec. VI describes it: the integrator is held when the output is saturated and the
error would drive it further into saturation (integrating in the other direction is allowed). The
derivative is a backward-Euler difference of the error through a first-order low-pass filter of
time constant ``tau_d`` (s). Vectorised over any number of independent loops (arrays of shape
(n,)); ``dt`` is the controller period (s). Units follow the loop (e.g. rad in, rad out).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PIDGains:
    """Gains and limits; ``lo`` < ``hi`` bound the output, ``tau_d`` filters the derivative."""

    kp: float
    ki: float
    kd: float
    lo: float
    hi: float
    tau_d: float = 0.1


class PID:
    """n independent PID loops sharing one set of gains."""

    def __init__(self, n: int, gains: PIDGains, dt: float) -> None:
        if not gains.lo < gains.hi:
            raise ValueError(f"PID output limits must satisfy lo < hi, got {gains.lo}, {gains.hi}")
        self.g = gains
        self.dt = float(dt)
        self.integral = np.zeros(n)
        self.deriv = np.zeros(n)
        self.prev_error: Array | None = None
        self.alpha_d = self.dt / (self.dt + gains.tau_d)  # backward-Euler low-pass coefficient

    def reset(self) -> None:
        """Zero the integrator, the derivative filter and the error history."""
        self.integral[:] = 0.0
        self.deriv[:] = 0.0
        self.prev_error = None

    def step(self, error: ArrayLike, feedforward: ArrayLike = 0.0) -> Array:
        """One controller period: error = reference - measurement; returns the clamped output."""
        g = self.g
        e = np.asarray(error, dtype=float) * np.ones_like(self.integral)
        if self.prev_error is not None:
            raw = (e - self.prev_error) / self.dt
            self.deriv = self.deriv + self.alpha_d * (raw - self.deriv)
        self.prev_error = e
        ff = np.asarray(feedforward, dtype=float)
        base = ff + g.kp * e + g.kd * self.deriv
        trial = self.integral + g.ki * e * self.dt
        unclamped = base + trial
        # hold the integrator where the output saturates and integrating pushes further out
        pushing_high = (unclamped > g.hi) & (g.ki * e > 0)
        pushing_low = (unclamped < g.lo) & (g.ki * e < 0)
        self.integral = np.where(pushing_high | pushing_low, self.integral, trial)
        return np.minimum(np.maximum(base + self.integral, g.lo), g.hi)
