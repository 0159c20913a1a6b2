"""Blocks that put JSBSim aircraft under the formation law (Sec. VI), for ``plant: jsbsim``.

Per control period: :class:`AircraftAgentsBlock` turns the fleet's state into the law's
:class:`~testbed.formation.AgentStates` (q, q_dot in E; s the inertial speed |q_dot|; R_i with
R_i e1 along the velocity, zero roll, as Sec. VI converts between the unicycle and the aircraft);
the unicycle run's sensing and control blocks evaluate the law; :class:`MiddleLoopBlock` turns
(p_d, p_d_dot, s_d, u) into RC override frames for the FBWA block, which runs at its own rate.
Bus keys as in :mod:`testbed.blocks`, plus ``aircraft`` (fleet state), ``rc.frames``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed.autopilot.middle_loop import MiddleLoop
from testbed.formation import AgentStates
from testbed.sim import Bus

Array = NDArray[np.float64]


def velocity_frames(velocity: Array) -> Array:
    """R (n, 3, 3) with R e1 along each velocity (NED) and zero roll: yaw then pitch (3-2-1)."""
    psi = np.arctan2(velocity[:, 1], velocity[:, 0])
    speed = np.linalg.norm(velocity, axis=1)
    theta = np.arcsin(np.clip(-velocity[:, 2] / np.where(speed > 0, speed, 1.0), -1.0, 1.0))
    cp, sp, ct, st = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta)
    R = np.zeros((len(psi), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = cp * ct, -sp, cp * st
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = sp * ct, cp, sp * st
    R[:, 2, 0], R[:, 2, 2] = -st, ct
    return R


class AircraftAgentsBlock:
    """Fleet state -> the law's agent states, at the control rate and at the end of the run."""

    name = "agents"
    at_end = True

    def __init__(self, period_ticks: int) -> None:
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        st = bus["aircraft"]
        v = st.velocity_mps
        n = len(v)
        e1 = np.zeros((n, 3))
        e1[:, 0] = 1.0
        bus["agents"] = AgentStates(
            q=st.position_m, q_dot=v, s=np.linalg.norm(v, axis=1), R=velocity_frames(v), v=e1
        )
        return None


class MiddleLoopBlock:
    """Sec. VI middle loop at the control rate: law outputs -> RC_CHANNELS_OVERRIDE frames."""

    name = "middle_loop"
    at_end = False

    def __init__(self, loop: MiddleLoop, period_ticks: int) -> None:
        self.loop = loop
        self.period_ticks = period_ticks

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        law = bus["law"]
        st = bus["aircraft"]
        out = self.loop.step(
            law.p_d, law.p_d_dot, law.s_d, law.u, st.velocity_mps, st.airspeed_mps,
            st.euler_rad[:, 0], st.euler_rad[:, 1],
        )  # fmt: skip
        bus["rc.frames"] = out.frames
        bus["middle_loop"] = out
        return None
