"""The bus entries of the lockstep loop: every name a block or a plant reads or writes, once.

Blocks exchange data only through the bus, a ``dict[str, Any]`` owned by
:class:`testbed.sim.Simulation`; each block declares the entries it reads (``inputs``, and
``optional_inputs`` it uses when present) and writes (``outputs``), using the constants below.
:func:`testbed.sim.check_wiring` checks, when a simulation is built, that every input is written
by the plant or by a block that runs earlier in the tick and that no entry has two writers.

Arrays are resolved in the local tangent plane E (NED, m, m/s) unless said otherwise; n is the
number of followers (agents), N = n + 1 nodes counts the leader too.

====================  ========================================================================
entry                 value
====================  ========================================================================
``aircraft``          :class:`~testbed.plants.aircraft_fleet.FleetState` of every aircraft of
                      the fleet (followers 0..n-1, then a flying leader); published by the
                      JSBSim plant at every tick where a block fires
``agents``            :class:`~testbed.formation.AgentStates`, the followers' true states (the
                      unicycle plant publishes it; on JSBSim the agents block derives it)
``leader``            tuple (q_g, q_g_dot, q_g_ddot, R_g, R_g_dot, R_g_ddot): the leader's
                      true signals (analytic, or the flying leader's filtered derivatives)
``sensed.agents``     what each follower knows of itself (:class:`AgentStates`)
``sensed.neighbours`` :class:`~testbed.formation.NeighbourData`, per directed graph edge
``sensed.leader``     :class:`~testbed.formation.LeaderSignals`, each follower's leader estimate
``estimate.airspeed`` (n,) m/s: each follower's pitot airspeed (absent without a sensor model)
``law``               :class:`~testbed.formation.LawOutput` of eqs. (6)-(14), held
``command``           tuple (u (n,) m/s, Omega (n, m, m) rad/s): eqs. (13)-(14) for the plant
``law.setpoints``     tuple (p_d, p_d_dot, s_d) of ``law``: the part checked finite (zeta has
                      NaN rows by design where alpha_i = 0)
``middle_loop``       :class:`~testbed.autopilot.middle_loop.MiddleLoopOutput` (Sec. VI), or
                      its subclass :class:`~testbed.autopilot.tecs.TECSMiddleLoopOutput`
``rc.frames``         list of n RC_CHANNELS_OVERRIDE frames (bytes), the followers'
``rc.frames.leader``  list of one frame (bytes or None), the flying leader's
``leader_guidance``   tuple (roll, pitch targets (rad), throttle 0..1) of the leader's guidance
``surface.commands``  tuple (aileron, elevator, throttle) (N,) of the Python FBWA
``fbwa.targets``      tuple (roll, pitch) targets (N,) rad of the Python FBWA
``rc.pwm``            (N, 3) us: roll, pitch, throttle PWM for the FBWA inside the FDMs
``record.leader_euler``  (3,) rad: the flying leader's roll, pitch, yaw
``record.edge_age``   (E,) s: age of the newest data per directed graph edge
``record.lost_at_s``  (n,) s: when each follower was lost (``agent_lost`` fault), inf while it
                      flies; the recorder leaves a lost agent out of the formation's sums
``columns.<block>``   dict name -> (n,) float: per-follower series a block adds to the time
                      series (``timeseries.parquet``); the recorder takes every one
====================  ========================================================================
"""

from __future__ import annotations

AIRCRAFT = "aircraft"
AGENTS = "agents"
LEADER = "leader"
SENSED_AGENTS = "sensed.agents"
SENSED_NEIGHBOURS = "sensed.neighbours"
SENSED_LEADER = "sensed.leader"
ESTIMATE_AIRSPEED = "estimate.airspeed"
LAW = "law"
COMMAND = "command"
LAW_SETPOINTS = "law.setpoints"
MIDDLE_LOOP = "middle_loop"
RC_FRAMES = "rc.frames"
RC_FRAMES_LEADER = "rc.frames.leader"
LEADER_GUIDANCE = "leader_guidance"
SURFACE_COMMANDS = "surface.commands"
FBWA_TARGETS = "fbwa.targets"
RC_PWM = "rc.pwm"
RECORD_LEADER_EULER = "record.leader_euler"
RECORD_EDGE_AGE = "record.edge_age"
RECORD_LOST_AT = "record.lost_at_s"

COLUMNS_PREFIX = "columns."


def columns(block_name: str) -> str:
    """The entry where block ``block_name`` puts its time-series columns (name -> (n,) array)."""
    return COLUMNS_PREFIX + block_name


ENTRIES: frozenset[str] = frozenset(
    value
    for name, value in dict(globals()).items()
    if name.isupper() and isinstance(value, str) and name != "COLUMNS_PREFIX"
)
"""Every fixed entry name (``columns.<block>`` entries are formed by :func:`columns`)."""


def is_entry(key: str) -> bool:
    """True when ``key`` is an entry of this module (a fixed one or a ``columns.`` one)."""
    return key in ENTRIES or (key.startswith(COLUMNS_PREFIX) and len(key) > len(COLUMNS_PREFIX))
