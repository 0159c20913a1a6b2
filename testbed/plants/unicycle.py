"""The extended unicycle (1)-(3) for n agents in R^m, m >= 2, integrated exactly on SO(m).

    q_dot = s R v            (1)   position in E (m), speed s (m/s), R: B_i -> E, v unit in B_i
    s_dot = f(s) + g u       (2)   here f(s) = f_per_s * s and g = g_per_s (1/s)
    R_dot = R Omega          (3)   Omega in so(m) (rad/s), resolved in B_i

The controls u and Omega are held constant over a step (zero-order hold, as a sampled controller
applies them). Under that hold (2) and (3) have closed-form solutions: s(t) is an exponential and
R(t) = R(0) exp(Omega t), so R stays on SO(m) to rounding error with no re-orthonormalisation.
Position integrates s(t) R(t) v with Simpson's rule on those exact values (local error O(dt^5)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.so_m import expm_so

Array = NDArray[np.float64]


@dataclass
class UnicycleState:
    """q (n, m) in E (m), s (n,) (m/s), R (n, m, m) B_i -> E."""

    q: Array
    s: Array
    R: Array


class UnicyclePlant:
    """n extended unicycles; :meth:`step` advances them by dt under held (u, Omega)."""

    def __init__(
        self,
        state: UnicycleState,
        v: Array,
        f_per_s: Array,
        g_per_s: Array,
    ) -> None:
        """Args: initial state; v (n, m) unit vectors in B_i; f_per_s, g_per_s (n,) of (2)."""
        self.state = UnicycleState(
            np.array(state.q, dtype=float), np.array(state.s, dtype=float), np.array(state.R)
        )
        self.v = np.asarray(v, dtype=float)
        self.f_per_s = np.asarray(f_per_s, dtype=float)
        self.g_per_s = np.asarray(g_per_s, dtype=float)

    @property
    def n(self) -> int:
        """Number of agents."""
        return len(self.state.s)

    def velocity(self) -> Array:
        """q_dot = s R v in E (m/s), shape (n, m): equation (1)."""
        st = self.state
        return st.s[:, None] * np.einsum("nab,nb->na", st.R, self.v)

    def speed_at(self, s0: Array, u: Array, tau: float) -> Array:
        """Exact solution of (2) after tau seconds with u held: s0 + (f(s0) + g u) phi(a tau) tau,
        where a = f_per_s and phi(x) = (e^x - 1)/x (phi(0) = 1)."""
        x = self.f_per_s * tau
        safe = np.where(x == 0.0, 1.0, x)
        phi = np.where(x == 0.0, 1.0, np.expm1(safe) / safe)
        return s0 + (self.f_per_s * s0 + self.g_per_s * u) * phi * tau

    def step(self, dt: float, u: Array, Omega: Array) -> None:
        """Advance (1)-(3) by dt (s) with u (n,) and Omega (n, m, m) held."""
        st = self.state
        half = expm_so(Omega * (dt / 2))
        R_half = st.R @ half
        R_end = R_half @ half
        s_half = self.speed_at(st.s, u, dt / 2)
        s_end = self.speed_at(st.s, u, dt)
        v = self.v
        w0 = st.s[:, None] * np.einsum("nab,nb->na", st.R, v)
        w1 = s_half[:, None] * np.einsum("nab,nb->na", R_half, v)
        w2 = s_end[:, None] * np.einsum("nab,nb->na", R_end, v)
        st.q = st.q + (dt / 6.0) * (w0 + 4.0 * w1 + w2)
        st.s = s_end
        st.R = R_end
