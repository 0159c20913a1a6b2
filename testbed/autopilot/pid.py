"""PID with feedforward, output limits, anti-windup and a filtered derivative (Sec. VI).

    output = clamp(ff + kp e + ki integral(e) + kd d_f(e), lo, hi)

Anti-windup as Sec. VI describes it: the integrator is held when the command is outside the open
interval (lo, hi) and the error would drive it further into saturation (integrating in the other
direction is allowed). The command tested is this period's before the integrator moves; a command
inside the limits integrates even when that step takes it past a limit (the output is clamped). The
derivative is a backward-Euler difference of the error through a first-order low-pass filter of
time constant ``tau_d`` (s). Vectorised over any number of independent loops (arrays of shape
(n,)); ``dt`` is the controller period (s). Units follow the loop (e.g. rad in, rad out).

For a few loops (n <= :data:`SCALAR_LOOPS`, e.g. the leader's speed loop) and plain inputs,
:meth:`PID.step` does the same arithmetic in Python floats: the same IEEE operations in the same
order, so the same bits, without a dozen numpy calls of 1-3 us each on one-element arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

SCALAR_LOOPS = 4
"""Up to this many loops, :meth:`PID.step` computes in Python floats (same results)."""


def _scalars(value: object, n: int) -> list[float] | None:
    """``value`` as n Python floats when it is a number or a float64 array of shape (n,) or
    (1,) (what the numpy path would broadcast to (n,)), else None."""
    if isinstance(value, float | int) and not isinstance(value, bool):
        return [float(value)] * n
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.ndim == 1:
        if len(value) == n:
            return value.tolist()
        if len(value) == 1:
            return value.tolist() * n
    return None


def _clamp(x: float, lo: float, hi: float) -> float:
    """``np.minimum(np.maximum(x, lo), hi)`` of floats: NaN stays NaN, and on a tie numpy
    returns its second argument (the limit)."""
    if x != x:
        return x
    x = x if x > lo else lo
    return x if x < hi else hi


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
        self._float_gains: tuple | None = None  # (g, kp, ki, kd, lo, hi) as floats, once per g

    def reset(self) -> None:
        """Zero the integrator, the derivative filter and the error history."""
        self.integral[:] = 0.0
        self.deriv[:] = 0.0
        self.prev_error = None

    def step(self, error: ArrayLike, feedforward: ArrayLike = 0.0) -> Array:
        """One controller period: error = reference - measurement; returns the clamped output."""
        n = len(self.integral)
        if n <= SCALAR_LOOPS:
            errors, ffs = _scalars(error, n), _scalars(feedforward, n)
            if errors is not None and ffs is not None:
                return self._step_scalars(errors, ffs)
        return self.step_reference(error, feedforward)

    def _step_scalars(self, errors: list[float], ffs: list[float]) -> Array:
        """:meth:`step_reference` in Python floats, the same operations in the same order."""
        g = self.g
        if self._float_gains is None or self._float_gains[0] is not g:  # (g may be replaced)
            self._float_gains = (g, float(g.kp), float(g.ki), float(g.kd), float(g.lo),
                                 float(g.hi))  # fmt: skip
        _, kp, ki, kd, lo, hi = self._float_gains
        dt = self.dt
        integral, deriv = self.integral.tolist(), self.deriv.tolist()
        prev = None if self.prev_error is None else self.prev_error.tolist()
        out = []
        for k, e in enumerate(errors):
            if prev is not None:
                raw = (e - prev[k]) / dt
                deriv[k] = deriv[k] + self.alpha_d * (raw - deriv[k])
            base = ffs[k] + kp * e + kd * deriv[k]
            command = base + integral[k]
            held = (command >= hi and ki * e > 0) or (command <= lo and ki * e < 0)
            if not held:
                integral[k] = integral[k] + ki * e * dt
            out.append(_clamp(base + integral[k], lo, hi))
        if prev is not None:
            self.deriv = np.array(deriv)
        self.prev_error = np.array(errors)
        self.integral = np.array(integral)
        return np.array(out)

    def step_reference(self, error: ArrayLike, feedforward: ArrayLike = 0.0) -> Array:
        """:meth:`step` with numpy arrays (the reference; any broadcastable inputs)."""
        g = self.g
        e = np.asarray(error, dtype=float) * np.ones_like(self.integral)
        if self.prev_error is not None:
            raw = (e - self.prev_error) / self.dt
            self.deriv = self.deriv + self.alpha_d * (raw - self.deriv)
        self.prev_error = e
        ff = np.asarray(feedforward, dtype=float)
        base = ff + g.kp * e + g.kd * self.deriv
        # Sec. VI: the integrator is held while the command (this period's, with the integral
        # so far) is outside the open interval (lo, hi) and integrating would push it further
        # out; a command inside the limits integrates, up to the step that reaches a limit
        command = base + self.integral
        pushing_high = (command >= g.hi) & (g.ki * e > 0)
        pushing_low = (command <= g.lo) & (g.ki * e < 0)
        trial = self.integral + g.ki * e * self.dt
        self.integral = np.where(pushing_high | pushing_low, self.integral, trial)
        return np.minimum(np.maximum(base + self.integral, g.lo), g.hi)
