"""The TECS middle loop (``middle_loop: tecs``) in the lockstep loop: law outputs ->
RC_CHANNELS_OVERRIDE frames, like :class:`~.middle_loop_block.MiddleLoopBlock` (same name, same
bus entries), with :class:`~.tecs.TECSMiddleLoop` in place of the Sec. VI loop. Bus entries:
:mod:`testbed.bus`; the TECS: docs/tecs.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.autopilot.tecs import TECSMiddleLoop
from testbed.sim import Bus

Array = NDArray[np.float64]


class TECSMiddleLoopBlock:
    """The TECS middle loop at the control rate: law outputs -> RC_CHANNELS_OVERRIDE frames."""

    name = "middle_loop"
    at_end = False
    inputs = (keys.LAW, keys.AIRCRAFT, keys.SENSED_AGENTS)
    optional_inputs = (keys.ESTIMATE_AIRSPEED,)
    outputs = (keys.RC_FRAMES, keys.MIDDLE_LOOP, keys.columns("middle_loop"))
    checked = (keys.MIDDLE_LOOP,)

    def __init__(self, loop: TECSMiddleLoop, period_ticks: int, n: int) -> None:
        self.loop = loop
        self.period_ticks = period_ticks
        self.n = n
        self._columns: dict[str, Array] = {}

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        law = bus[keys.LAW]
        st = bus[keys.AIRCRAFT]
        n = self.n
        # The follower's own estimates (position and velocity as sensed, its airspeed sensor when
        # there is one); attitude and the inertial velocity (the acceleration the TECS airspeed
        # filter uses) come from the AHRS/INS, taken as exact.
        sensed = bus[keys.SENSED_AGENTS]
        airspeed = bus.get(keys.ESTIMATE_AIRSPEED)
        if airspeed is None:
            airspeed = st.airspeed_mps[:n]
        out = self.loop.step(
            law.p_d, law.p_d_dot, law.u, sensed.q_dot, -sensed.q[:, 2], airspeed,
            st.euler_rad[:n, 0], st.euler_rad[:n, 1], st.velocity_mps[:n],
        )  # fmt: skip
        bus[keys.RC_FRAMES] = out.frames
        bus[keys.MIDDLE_LOOP] = out
        extra = bus[keys.columns(self.name)] = self._columns
        extra["roll_cmd_rad"] = out.roll_target.copy()
        extra["pitch_cmd_rad"] = out.pitch_target.copy()
        extra["throttle_cmd"] = out.throttle.copy()
        extra["airspeed_demand_mps"] = out.airspeed_demand.copy()
        extra["height_demand_m"] = out.height_demand.copy()
        extra["tecs_underspeed"] = out.underspeed.astype(float)
        extra["tecs_gliding"] = out.gliding.astype(float)
        extra["alpha_rad"] = st.alpha_rad[:n].copy()  # to see how near the stall a glide flies
        return None
