"""The Sec. VI middle loop in the lockstep loop: law outputs -> RC_CHANNELS_OVERRIDE frames.

:class:`MiddleLoopBlock` turns (p_d, p_d_dot, s_d, u) into RC override frames for the FBWA
block, which runs at its own rate. Bus entries: :mod:`testbed.bus`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.autopilot.middle_loop import MiddleLoop
from testbed.sim import Bus

Array = NDArray[np.float64]


class MiddleLoopBlock:
    """Sec. VI middle loop at the control rate: law outputs -> RC_CHANNELS_OVERRIDE frames."""

    name = "middle_loop"
    at_end = False
    inputs = (keys.LAW, keys.AIRCRAFT, keys.SENSED_AGENTS)
    optional_inputs = (keys.ESTIMATE_AIRSPEED,)
    outputs = (keys.RC_FRAMES, keys.MIDDLE_LOOP, keys.columns("middle_loop"))
    checked = (keys.MIDDLE_LOOP,)

    def __init__(self, loop: MiddleLoop, period_ticks: int, n: int) -> None:
        self.loop = loop
        self.period_ticks = period_ticks
        self.n = n
        self._columns: dict[str, Array] = {}

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        law = bus[keys.LAW]
        st = bus[keys.AIRCRAFT]
        n = self.n
        # The follower's own estimates (its velocity as sensed, its airspeed sensor when there is
        # one); attitude comes from the AHRS, taken as exact.
        velocity = bus[keys.SENSED_AGENTS].q_dot
        airspeed = bus.get(keys.ESTIMATE_AIRSPEED)
        if airspeed is None:
            airspeed = st.airspeed_mps[:n]
        out = self.loop.step(
            law.p_d, law.p_d_dot, law.s_d, law.u, velocity, airspeed,
            st.euler_rad[:n, 0], st.euler_rad[:n, 1],
        )  # fmt: skip
        bus[keys.RC_FRAMES] = out.frames
        bus[keys.MIDDLE_LOOP] = out
        extra = bus[keys.columns(self.name)] = self._columns
        # the middle loop's outputs are new arrays every step, never written to afterwards (the
        # recorder copies the columns' values): no copies
        extra["roll_cmd_rad"] = out.roll_target
        extra["pitch_cmd_rad"] = out.pitch_target
        extra["throttle_cmd"] = out.throttle
        extra["airspeed_demand_mps"] = out.airspeed_demand
        return None
