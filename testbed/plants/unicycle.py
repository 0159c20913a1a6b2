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
        # exp(Omega dt/2) depends only on the held Omega and dt: a sampled controller holds Omega
        # for many physics steps, so the exponential is computed once per control update.
        self._held: tuple[Array, tuple[float, int], Array, Array] | None = None
        self._phi: dict[tuple[float, int], Array] = {}
        self.q_dot = self.velocity()

    @property
    def n(self) -> int:
        """Number of agents."""
        return len(self.state.s)

    def velocity(self) -> Array:
        """q_dot = s R v in E (m/s), shape (n, m): equation (1)."""
        st = self.state
        return st.s[:, None] * np.einsum("nab,nb->na", st.R, self.v)

    def _speeds(self, s0: Array, u: Array, dt: float, steps: int) -> Array:
        """Exact solution of (2) at tau_j = j dt/2, j = 0..2 steps, with u held; (2 steps + 1, n).

        s(tau) = s0 + (f(s0) + g u) phi(a tau) tau with a = f_per_s, phi(x) = (e^x - 1)/x.
        """
        key = (dt, steps)
        table = self._phi.get(key)
        if table is None:
            tau = np.arange(2 * steps + 1)[:, None] * (dt / 2)
            x = self.f_per_s[None, :] * tau
            safe = np.where(x == 0.0, 1.0, x)
            table = np.where(x == 0.0, 1.0, np.expm1(safe) / safe) * tau
            self._phi[key] = table
        return s0 + (self.f_per_s * s0 + self.g_per_s * u) * table

    def step(self, dt: float, u: Array, Omega: Array) -> None:
        """Advance (1)-(3) by one step dt (s) with u (n,) and Omega (n, m, m) held."""
        self.advance(dt, 1, u, Omega)

    def advance(self, dt: float, steps: int, u: Array, Omega: Array) -> None:
        """Advance (1)-(3) by ``steps`` steps of dt (s) with u (n,) and Omega (n, m, m) held.

        Exact for s and R; q by composite Simpson's rule with nodes every dt/2 (the same nodes a
        step-by-step Simpson integration uses).
        """
        st = self.state
        held = self._held
        if held is None or held[0] is not Omega or held[1] != (dt, steps):
            tau = np.arange(2 * steps + 1) * (dt / 2)
            nodes = rotated_nodes(Omega, self.v, tau)  # exp(Omega tau_j) v, (n, m, 2k+1)
            full = expm_so(Omega * (dt * steps))
            held = self._held = (Omega, (dt, steps), nodes, full)
        _, _, nodes, full = held
        speeds = self._speeds(st.s, u, dt, steps)  # (2k+1, n)
        w = (st.R @ nodes) * speeds.T[:, None, :]  # s(tau_j) R exp(Omega tau_j) v, (n, m, 2k+1)
        weights = np.full(2 * steps + 1, 2.0)
        weights[1::2] = 4.0
        weights[0] = weights[-1] = 1.0
        st.q = st.q + (dt / 6.0) * (w @ weights)
        st.s = speeds[-1]
        st.R = st.R @ full
        self.q_dot = np.ascontiguousarray(w[:, :, -1])


def rotated_nodes(Omega: Array, v: Array, tau: Array) -> Array:
    """exp(Omega tau_j) v for every agent and every tau_j, shape (n, m, len(tau)).

    For m = 3 Rodrigues' formula gives all nodes at once, v + sin(w t)/w W v + (1 - cos w t)/w^2
    W^2 v; in other dimensions the nodes are built by repeated multiplication with
    exp(Omega (tau_1 - tau_0)) (tau must then be evenly spaced).
    """
    n, m = v.shape
    if m == 3:
        w = np.stack([Omega[:, 2, 1], Omega[:, 0, 2], Omega[:, 1, 0]], axis=-1)
        theta = np.sqrt(np.einsum("na,na->n", w, w))[:, None]  # (n, 1), rad/s
        still = theta == 0.0
        safe = np.where(still, 1.0, theta)
        t = tau[None, :]
        # a = sin(theta t)/theta and b = (1 - cos theta t)/theta^2 = 2 (sin(theta t/2)/theta)^2,
        # the second form free of cancellation for small angles; limits t and t^2/2 at theta = 0
        a = np.where(still, t, np.sin(theta * t) / safe)
        b = np.where(still, 0.5 * t * t, 2.0 * (np.sin(0.5 * theta * t) / safe) ** 2)
        Wv = np.einsum("nab,nb->na", Omega, v)
        WWv = np.einsum("nab,nb->na", Omega, Wv)
        return v[:, :, None] + Wv[:, :, None] * a[:, None, :] + WWv[:, :, None] * b[:, None, :]
    step = expm_so(Omega * (tau[1] - tau[0])) if len(tau) > 1 else None
    out = np.empty((n, m, len(tau)))
    out[:, :, 0] = v
    for j in range(1, len(tau)):
        out[:, :, j] = np.einsum("nab,nb->na", step, out[:, :, j - 1])
    return out
