"""What the telemetry sinks know of a run: plain data (:class:`RunInfo`) and the recorder's
samples they read (:class:`Samples`).

The sinks (:mod:`testbed.telemetry.session`, :mod:`~testbed.telemetry.rerun_log`,
:mod:`~testbed.telemetry.tlog`) never see how a run is assembled: the assembly fills a
:class:`RunInfo` (:func:`testbed.assembly.telemetry.run_info`) and hands over the recorder, which
they read through :class:`Samples`. Nothing here imports the run wiring, so telemetry is a sink
that nothing of the loop depends on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from testbed.geodesy import Origin

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RunInfo:
    """The plain facts of one run that its telemetry needs (n followers, dimension m).

    Attributes:
        scenario_name: the scenario's ``name`` (the Rerun recording's name).
        description: the scenario's ``description`` (may be empty).
        seed: the scenario seed.
        plant: the plant kind's name (``unicycle``, ``jsbsim``), shown in the scenario document.
        aircraft: True when the followers are aircraft (JSBSim): the run writes tlogs and its
            recording has the attitude, airspeed and throttle plots.
        dimension: m, the dimension of the formation space (3: E = NED).
        duration_s: the run's duration (s of simulated time).
        agent_ids: the n follower ids, in agent order (index i -> ``agent_ids[i]``).
        offsets_m: d_i, the formation offset of each follower in the leader frame B_g (n rows of
            m, m).
        edge_receiver, edge_neighbour: the directed graph edges, as in
            :class:`testbed.formation.Graph`: edge e means "follower ``edge_receiver[e]`` uses
            the data of follower ``edge_neighbour[e]``".
        speed_low_mps, speed_high_mps: each follower's speed limits s_low,i, s_high,i (m/s;
            -inf / inf when unlimited).
        leader_kind: ``virtual`` or ``aircraft`` (a flying leader: the last aircraft of the fleet
            on the ``aircraft`` bus entry, with its own tlog).
        origin: the geodetic origin of E (NED about it).
        physics_hz: the physics rate (Hz; a tick is 1 / physics_hz s).
        control_hz: the control rate (Hz): the recorder samples once per control step.
        control_period_ticks: physics ticks per control step.
        rc_min_us, rc_max_us: the RC PWM range (us) that maps a frame's throttle channel to
            0..1 (the FBWA's RC_MIN / RC_MAX).
        packet_ages: the followers sense through sensors or links (not ideal), so data ages are
            worth a view.
        gps: the run has GNSS receivers (estimate errors are recorded).
        wind: the run has wind (the wind at each follower is recorded).
        scenario_json: the resolved scenario as compact JSON (identifies the recording).
        scenario_json_indented: the same, indented by 2 (shown in the scenario document).
        source: the scenario file (its text is shown in the scenario document; "" for none).
        gps_period_ticks: physics ticks per GNSS epoch (``rates_hz.gps``, 5 Hz by default; 0:
            not given), the rate of the tlogs' GPS_RAW_INT.
        gps_accuracy: the GNSS model's 1-sigma errors as a receiver would claim them
            (horizontal position, m, radial; vertical position, m; horizontal velocity, m/s,
            radial); zeros without a GNSS model.
    """

    scenario_name: str
    description: str
    seed: int
    plant: str
    aircraft: bool
    dimension: int
    duration_s: float
    agent_ids: tuple[str, ...]
    offsets_m: tuple[tuple[float, ...], ...]
    edge_receiver: tuple[int, ...]
    edge_neighbour: tuple[int, ...]
    speed_low_mps: tuple[float, ...]
    speed_high_mps: tuple[float, ...]
    leader_kind: str
    origin: Origin
    physics_hz: float
    control_hz: float
    control_period_ticks: int
    rc_min_us: float
    rc_max_us: float
    packet_ages: bool
    gps: bool
    wind: bool
    scenario_json: str
    scenario_json_indented: str
    source: str = ""
    gps_period_ticks: int = 0
    gps_accuracy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def n(self) -> int:
        """The number of followers."""
        return len(self.agent_ids)


class Samples(Protocol):
    """What the sinks read of the run's recorder (:class:`testbed.recorder.Recorder`).

    Sample k (0 <= k < ``count``) is the state at time ``t[k]``; arrays have ``len(t)`` rows
    (the samples the run can take), n followers, dimension m; frame E (NED, m, m/s) unless
    said otherwise. The series beyond ``t``, ``zeta_norm``, ``s``, ``s_d`` and ``extra`` exist
    only with ``keep_series``.
    """

    count: int
    """Samples taken so far."""
    keep_series: bool
    """True when the full time series are kept."""
    period_ticks: int
    """Physics ticks between samples (the control period)."""
    physics_hz: float
    """The physics rate (Hz)."""
    t: Array
    """(k,) sample times (s)."""
    zeta_norm: Array
    """(k, n) |zeta_i|: distance from the desired position (m)."""
    s: Array
    """(k, n) speed s_i (m/s)."""
    s_d: Array
    """(k, n) desired speed s_d,i (m/s)."""
    extra: dict[str, Array]
    """Per-follower series (k, n) of other blocks, by column name (NaN before first seen)."""
    q: Array
    """(k, n, m) positions q_i (m)."""
    q_des: Array
    """(k, n, m) desired positions q_g + R_g d_i (m)."""
    zeta_g: Array
    """(k, n, m) errors zeta_i in the leader frame B_g (m)."""
    q_g: Array
    """(k, m) leader position (m)."""
    R_g: Array
    """(k, m, m) leader frame B_g in E (columns: its axes)."""
    leader_euler: Array
    """(k, 3) the flying leader's roll, pitch, yaw (rad; NaN when not recorded)."""
    edge_age: Array | None
    """(k, E) age of the newest data per directed graph edge (s), or None without ages."""
