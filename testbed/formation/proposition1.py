"""Proposition 1: a sufficient condition on the gains and the leader's speed envelope for (A1).

If, for all t, ||q_g_dot + R_g_dot d_i|| lies in (s_low + kappa_i, s_high - kappa_i) and
alpha_i + sum_j beta_ij < (kappa_i - eps) / sup||rho||, then s_d,i stays in
(s_low + eps, s_high - eps) for every initial position: this is (A1).

With diagonal gains the bound uses their induced 2-norms (largest diagonal entry), since
||alpha rho(x)|| <= ||alpha|| ||rho(x)||. When an agent has no lower speed limit we still need
s_d,i > 0, because (14) divides by s_d,i, so the effective lower limit is max(s_low, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from testbed.formation.graph import Graph
from testbed.formation.saturation import rho_sup


@dataclass(frozen=True)
class A1Check:
    """The outcome of Proposition 1 for one agent (speeds in m/s)."""

    agent: str
    guaranteed: bool
    gain_bound_mps: float
    """(||alpha_i|| + sum_j ||beta_ij||) sup||rho||: the most the feedback terms can add to p_d."""
    kappa_mps: float
    """Margin between the leader-induced speed envelope and the (effective) speed limits."""
    envelope_mps: tuple[float, float]
    limits_mps: tuple[float, float]

    def message(self) -> str:
        """A one-line explanation suitable for a warning."""
        lo, hi = self.envelope_mps
        if self.kappa_mps <= 0:
            return (
                f"agent '{self.agent}': the leader-induced speed ||q_g_dot + R_g_dot d_i|| spans "
                f"[{lo:.3g}, {hi:.3g}] m/s, which is not inside the speed limits "
                f"({self.limits_mps[0]:.3g}, {self.limits_mps[1]:.3g}) m/s: Proposition 1 cannot "
                "guarantee (A1)"
            )
        verdict = "guarantees" if self.guaranteed else "does not guarantee"
        relation = "<" if self.guaranteed else ">="
        return (
            f"agent '{self.agent}': Proposition 1 {verdict} (A1): (||alpha|| + sum ||beta||) "
            f"sup||rho|| = {self.gain_bound_mps:.4g} m/s {relation} "
            f"kappa = {self.kappa_mps:.4g} m/s"
            + ("" if self.guaranteed else " (the condition is sufficient, not necessary)")
        )


def check_proposition1(
    graph: Graph,
    alpha: NDArray[np.float64],
    nu2: float,
    s_low: NDArray[np.float64],
    s_high: NDArray[np.float64],
    envelope_low: NDArray[np.float64],
    envelope_high: NDArray[np.float64],
) -> list[A1Check]:
    """Apply Proposition 1 to every agent.

    Args:
        graph: the communication graph (its per-edge beta diagonals are used).
        alpha: (n, m) diagonals of alpha_i.
        nu2: nu_2 of (4); sup||rho|| = 1/sqrt(nu2).
        s_low, s_high: (n,) speed limits (m/s), +-inf when absent.
        envelope_low, envelope_high: (n,) min and max over t of ||q_g_dot + R_g_dot d_i|| (m/s).
    """
    edge_norm = graph.beta_directed.max(axis=1) if len(graph.receiver) else np.zeros(0)
    beta_sum = np.asarray(graph.gather @ edge_norm).reshape(graph.n)
    bound = (np.asarray(alpha).max(axis=1) + beta_sum) * rho_sup(nu2)
    eff_low = np.maximum(s_low, 0.0)
    kappa = np.minimum(envelope_low - eff_low, s_high - envelope_high)
    return [
        A1Check(
            agent=graph.ids[i],
            guaranteed=bool(kappa[i] > 0 and bound[i] < kappa[i]),
            gain_bound_mps=float(bound[i]),
            kappa_mps=float(kappa[i]),
            envelope_mps=(float(envelope_low[i]), float(envelope_high[i])),
            limits_mps=(float(s_low[i]), float(s_high[i])),
        )
        for i in range(graph.n)
    ]
