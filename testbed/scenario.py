"""Scenarios: YAML -> a typed, frozen, validated :class:`Scenario`.

Every model rejects unknown keys, NaN and infinities (except where a field documents ``.inf``),
and booleans or strings where a number is expected. Errors become one :class:`ScenarioError` that
names the file, the field path and the YAML line. Checks that need more than one field (vector
lengths against ``dimension``, rates that divide the physics rate, speed limits) live in
:func:`check_fields`; checks that need the built objects (graph, Proposition 1) live in
:mod:`testbed.build`.

Frames: positions and offsets follow the paper. ``initial.position_m`` is in E (NED for m = 3:
north, east, down, metres); ``offset_m`` is d_i in the leader frame B_g (forward, right, down).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    ValidationError,
    create_model,
    model_serializer,
)

from testbed.assembly.registry import PLANTS, plant_kind
from testbed.autopilot.fbwa import FBWAParams
from testbed.autopilot.tecs import TECSParams
from testbed.data_files import data_folder
from testbed.environment.network.channel import LinkParams, gilbert_elliott_problem
from testbed.environment.sensors.airspeed import AirspeedParams
from testbed.environment.sensors.gps import GpsParams
from testbed.environment.wind import Shear
from testbed.errors import ScenarioError, clip, show
from testbed.geodesy import Origin
from testbed.limits import (
    MAX_AGENTS,
    MAX_MAVLINK_AGENTS,
    MAX_RECORD_BYTES,
    MAX_SCENARIO_BYTES,
    InputLimitError,
    YamlLimitError,
    check_yaml_tree,
    read_regular_file,
    record_bytes,
    size_text,
)
from testbed.sim import period_in_ticks
from testbed.specs import MAX_SPECS, check_scenario_specs, read_spec

# ---------------------------------------------------------------------------------------------
# Field types


def _number(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"expected a number, got {_show(value)}")
    return value


def _gain(value: Any) -> Any:
    """A gain is a scalar (same on every axis) or a per-axis list; both become a tuple."""
    if isinstance(value, list | tuple):
        return tuple(value)
    return (value,)


def _show(value: Any) -> str:
    """A value quoted in a message: :func:`testbed.errors.show`, bounded whatever the value."""
    return show(value, 40)


Num = Annotated[float, BeforeValidator(_number)]
Pos = Annotated[float, BeforeValidator(_number), Field(gt=0)]
NonNeg = Annotated[float, BeforeValidator(_number), Field(ge=0)]
Coord = Annotated[float, BeforeValidator(_number), Field(ge=-1e7, le=1e7)]
SpeedMps = Annotated[float, BeforeValidator(_number), Field(ge=0.01, le=1000)]
GainValue = Annotated[float, BeforeValidator(_number), Field(ge=0, le=1e9)]
PosGainValue = Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e9)]
Gain = Annotated[tuple[GainValue, ...], BeforeValidator(_gain), Field(min_length=1)]
PosGain = Annotated[tuple[PosGainValue, ...], BeforeValidator(_gain), Field(min_length=1)]
Limit = Annotated[float, Field(allow_inf_nan=True), BeforeValidator(_number)]
RateHz = Annotated[float, BeforeValidator(_number), Field(gt=0, le=100000)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _defaults(cls: type) -> dict[str, Any]:
    """The field defaults of the runtime parameter dataclass ``cls``, by field name.

    Spec models take their defaults from here, so each default is written once, in the runtime
    type (:class:`testbed.geodesy.Origin`, :class:`testbed.environment.network.LinkParams`, ...);
    :mod:`testbed.assembly.params` converts a spec to that type.
    """
    return {
        f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING
    }


# ---------------------------------------------------------------------------------------------
# Sections


class Rates(_Model):
    """Block rates (Hz). Each must divide ``physics`` into a whole number of ticks."""

    physics: RateHz = 120.0
    control: RateHz = 10.0
    autopilot: RateHz | None = None
    gps: RateHz | None = None
    network: RateHz | None = None
    wind: RateHz | None = None


_ORIGIN = _defaults(Origin)


class OriginSpec(_Model):
    """Geodetic origin of the local NED frame E (used by aircraft and telemetry): WGS-84
    latitude and longitude (deg) and altitude above sea level (m), which is also the ground.
    Becomes a :class:`testbed.geodesy.Origin` (:func:`testbed.assembly.params.origin`)."""

    lat_deg: Annotated[float, BeforeValidator(_number), Field(ge=-90, le=90)] = _ORIGIN["lat_deg"]
    lon_deg: Annotated[float, BeforeValidator(_number), Field(ge=-180, le=180)] = _ORIGIN["lon_deg"]
    alt_m: Annotated[float, BeforeValidator(_number), Field(ge=-500, le=20000)] = _ORIGIN["alt_m"]


class LinePath(_Model):
    """A straight line at constant speed from ``start_m`` along ``direction`` (both in E)."""

    type: Literal["line"]
    speed_mps: SpeedMps
    start_m: list[Coord] | None = None
    direction: list[Num] | None = None


class CirclePath(_Model):
    """A horizontal circle (e1-e2 plane) at ``altitude_m``; starts due west of the centre."""

    type: Literal["circle"]
    speed_mps: SpeedMps
    radius_m: Annotated[float, BeforeValidator(_number), Field(ge=1, le=1e6)]
    center_m: tuple[Coord, Coord] = (0.0, 0.0)
    altitude_m: Coord = 0.0
    clockwise: bool = True


class RectanglePath(_Model):
    """A horizontal rounded rectangle: ``length_m`` north-south by ``width_m`` east-west."""

    type: Literal["rectangle"]
    speed_mps: SpeedMps
    length_m: Annotated[float, BeforeValidator(_number), Field(ge=1, le=1e6)]
    width_m: Annotated[float, BeforeValidator(_number), Field(ge=1, le=1e6)]
    corner_radius_m: Annotated[float, BeforeValidator(_number), Field(ge=0.5, le=1e6)] = 50.0
    center_m: tuple[Coord, Coord] = (0.0, 0.0)
    altitude_m: Coord = 0.0
    clockwise: bool = True


class FigureEightPath(_Model):
    """Two circles of ``radius_m`` with centres ``separation_m`` apart along ``axis_deg`` (heading
    from north) joined by inner tangents crossing at ``center_m``; right lobe first."""

    type: Literal["figure_eight"]
    speed_mps: SpeedMps
    radius_m: Annotated[float, BeforeValidator(_number), Field(ge=1, le=1e6)]
    separation_m: Annotated[float, BeforeValidator(_number), Field(ge=2, le=1e6)]
    center_m: tuple[Coord, Coord] = (0.0, 0.0)
    altitude_m: Coord = 0.0
    axis_deg: Annotated[float, BeforeValidator(_number), Field(ge=-360, le=360)] = 0.0


class WaypointsPath(_Model):
    """A closed polygon through ``points_m`` ([north, east] pairs, at least 3), flown in order and
    back to the first. A virtual leader rounds each corner to ``corner_radius_m``; an aircraft
    leader flies it with ArduPlane-style L1 waypoint navigation (turning early by its L1 turn
    distance)."""

    type: Literal["waypoints"]
    speed_mps: SpeedMps
    points_m: Annotated[list[tuple[Coord, Coord]], Field(min_length=3, max_length=1000)]
    corner_radius_m: Annotated[float, BeforeValidator(_number), Field(ge=0.5, le=1e6)] = 50.0
    altitude_m: Coord = 0.0


ClosedPath = Annotated[
    CirclePath | RectanglePath | FigureEightPath | WaypointsPath, Field(discriminator="type")
]
Path_ = Annotated[
    LinePath | CirclePath | RectanglePath | FigureEightPath | WaypointsPath,
    Field(discriminator="type"),
]


class VirtualLeaderSpec(_Model):
    """A virtual leader: analytic motion along ``path`` (true derivatives for the law)."""

    kind: Literal["virtual"] = "virtual"
    path: Path_


class AircraftLeaderSpec(_Model):
    """An aircraft leader (plant jsbsim): an X8 under FBWA flying a closed ``path`` under
    ArduPlane-style L1 guidance (waypoint navigation for rectangles and waypoint lists, L1
    tracking of the lines and arcs for circles and figure-eights), bank within
    ``roll_limit_deg``, with altitude and speed hold.

    ``signals`` says what the followers' law gets: ``estimated`` (default, as in the flight):
    the leader's position and velocity, with q_g_ddot, R_g and its derivatives by filtered
    differentiation (time constant ``estimator_tau_s``); ``truth``: straight from the leader's
    FDM at each control step (position, velocity, acceleration; R_g_ddot from consecutive exact
    R_g_dot, as the FDM gives no jerk), for comparison. On the unicycle plant the leader flies
    the same path as a virtual leader (the build says so in a warning)."""

    kind: Literal["aircraft"]
    aircraft: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.\-]+$", max_length=100)] = "skywalker_x8"
    path: ClosedPath
    signals: Literal["estimated", "truth"] = "estimated"
    estimator_tau_s: Annotated[float, BeforeValidator(_number), Field(gt=0, le=10)] = 0.3
    roll_limit_deg: Annotated[float, BeforeValidator(_number), Field(gt=0, le=60)] = 30.0


def _default_kind(value: Any) -> Any:
    """A leader without ``kind`` is virtual (the original form of the field)."""
    if isinstance(value, dict) and "kind" not in value:
        return {"kind": "virtual", **value}
    return value


Leader = Annotated[
    VirtualLeaderSpec | AircraftLeaderSpec,
    Field(discriminator="kind"),
    BeforeValidator(_default_kind),
]


class Initial(_Model):
    """Initial condition in E: position (m), speed (m/s), heading and pitch of R_i v_i (deg)."""

    position_m: list[Coord]
    speed_mps: SpeedMps
    heading_deg: Annotated[float, BeforeValidator(_number), Field(ge=-360, le=360)] = 0.0
    pitch_deg: Annotated[float, BeforeValidator(_number), Field(ge=-90, le=90)] = 0.0


def _file_name(pattern: str, chars: str, max_len: int, names: str) -> AfterValidator:
    """A string that becomes one path component (a folder or file name, ``names`` says which):
    1 to ``max_len`` of ``chars``, matching ``pattern`` (so never ``.``, ``..``, a hidden name, a
    separator, NUL or a leading ``-``)."""
    regex = re.compile(pattern)

    def check(value: str) -> str:
        if len(value) > max_len:
            raise ValueError(f"{_show(value)} is {len(value)} characters, at most {max_len}")
        if not regex.fullmatch(value):
            raise ValueError(
                f"{_show(value)} is not a safe file name: 1-{max_len} of {chars} ({names})"
            )
        return value

    return AfterValidator(check)


#: An agent id: it names the agent's tlog (``tlog/ID.tlog``; no dots, so no agent is called like
#: the flying leader's ``leader.aircraft``). Ids must also differ ignoring case (check_fields).
_ID_CHARS = "A-Z a-z 0-9 _ -, not starting with '-'"
AgentId = Annotated[
    str, _file_name(r"[A-Za-z0-9_][A-Za-z0-9_-]*", _ID_CHARS, 64, "it names tlog/ID.tlog")
]
#: A scenario name: it names the default run directory ``runs/NAME``.
_NAME_CHARS = "A-Z a-z 0-9 _ - ., not starting with '.' or '-'"
RunName = Annotated[
    str, _file_name(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", _NAME_CHARS, 100, "it names runs/NAME")
]


class Agent(_Model):
    """One follower agent i."""

    id: AgentId
    offset_m: list[Coord]
    initial: Initial
    alpha: Gain = (0.0,)
    aircraft: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.\-]+$", max_length=100)] = "skywalker_x8"
    speed_limits_mps: tuple[Limit, Limit] | None = None
    gamma: Pos | None = None
    eta: Pos | None = None


class SpeedModel(_Model):
    """The speed dynamics (2) assumed by (13): s_dot = f_per_s * s + g_per_s * u (1/s)."""

    f_per_s: Annotated[float, BeforeValidator(_number), Field(ge=-1000, le=1000)] = -0.4
    g_per_s: Annotated[float, BeforeValidator(_number), Field(ge=-1000, le=1000)] = 0.4


class Formation(_Model):
    """The law's graph and gains (Sec. III); ``beta`` is scalar, per-axis, or a map per edge."""

    edges: list[tuple[str, str]] = []
    beta: PosGain | dict[str, dict[str, PosGain]] = (1.0,)
    gamma: Pos = 1.0
    eta: Pos = 0.0003
    nu1: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e12)] = 250000.0
    nu2: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e12)] = 1.0
    speed_model: SpeedModel = SpeedModel()


# ---------------------------------------------------------------------------------------------
# Environment (absent sections are ideal: no wind, true states, instant links)

Deg = Annotated[float, BeforeValidator(_number), Field(ge=-360, le=360)]
Prob = Annotated[float, BeforeValidator(_number), Field(ge=0, le=1)]
Sigma = Annotated[float, BeforeValidator(_number), Field(ge=0, le=1e4)]


_SHEAR = _defaults(Shear)


class ShearSpec(_Model):
    """Wind shear: the steady wind scales with height above ground (power law or log law),
    equal to ``speed_mps`` at ``reference_height_m``. Defaults and model:
    :class:`testbed.environment.wind.Shear` (:func:`testbed.assembly.params.shear`)."""

    kind: Literal["power", "log"] = _SHEAR["kind"]
    reference_height_m: Annotated[float, BeforeValidator(_number), Field(ge=1, le=1e4)] = _SHEAR[
        "reference_height_m"
    ]
    exponent: Annotated[float, BeforeValidator(_number), Field(ge=0, le=1)] = _SHEAR["exponent"]
    roughness_m: Annotated[float, BeforeValidator(_number), Field(gt=0, le=10)] = _SHEAR[
        "roughness_m"
    ]


class Gust(_Model):
    """A 1-cosine discrete gust of peak ``speed_mps`` blowing from ``from_deg`` (horizontal) plus
    ``down_mps`` (vertical, positive down), from ``start_s`` for ``duration_s``."""

    start_s: NonNeg
    duration_s: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e5)]
    speed_mps: Annotated[float, BeforeValidator(_number), Field(ge=0, le=100)] = 0.0
    from_deg: Deg = 0.0
    down_mps: Annotated[float, BeforeValidator(_number), Field(ge=-100, le=100)] = 0.0


def _turbulence_level(value: Any) -> Any:
    """``turbulence: light`` is short for ``turbulence: {level: light}``."""
    return {"level": value} if isinstance(value, str) else value


class Turbulence(_Model):
    """MIL-F-8785C low-altitude turbulence of ``level`` (W20 = 7.7 / 15.4 / 23.2 m/s, or
    ``w20_mps`` given), as ``coherent`` (one frozen field every aircraft flies through, so
    neighbours feel correlated gusts) or ``dryden`` (JSBSim's Tustin Dryden filters, independent
    per aircraft, each with its own seed)."""

    level: Literal["none", "light", "moderate", "severe"] = "light"
    model: Literal["coherent", "dryden"] = "coherent"
    w20_mps: Annotated[float, BeforeValidator(_number), Field(ge=0, le=50)] | None = None
    grid_extent_m: Annotated[float, BeforeValidator(_number), Field(ge=100, le=1e5)] = 4096.0
    grid_spacing_m: Annotated[float, BeforeValidator(_number), Field(ge=0.5, le=1000)] = 8.0


class Wind(_Model):
    """Steady wind of ``speed_mps`` blowing FROM ``from_deg`` (meteorological: clockwise from
    north), optional shear, scheduled 1-cosine gusts and turbulence."""

    speed_mps: Annotated[float, BeforeValidator(_number), Field(ge=0, le=50)] = 0.0
    from_deg: Deg = 0.0
    shear: ShearSpec | None = None
    gusts: Annotated[list[Gust], Field(max_length=1000)] = []
    turbulence: Annotated[Turbulence, BeforeValidator(_turbulence_level)] = Turbulence(level="none")


_GPS = _defaults(GpsParams)


class GpsSpec(_Model):
    """GNSS receiver + estimate of every aircraft (followers and leader), at ``rates_hz.gps``
    (5 Hz when not given). Position error: first-order Gauss-Markov (stationary sigma per axis,
    correlation time) plus white noise; velocity: white. Defaults (those of
    :class:`testbed.environment.sensors.GpsParams`, whose docstring gives their sources): a
    u-blox M8/M9-class receiver, 1.3-2.1 m per axis, vertical about twice, tau 60-1100 s,
    0.05 m/s, 120 ms lag. ``white_vertical_sigma_m`` left out is ``GNSS_VERTICAL_RATIO`` (2) x
    ``white_sigma_m``. ``estimator``: ``ins`` (an EKF-like GNSS-aided inertial estimate: truth
    plus the newest fix's error, no latency lag) or ``gnss`` (the fix dead-reckoned at its own
    velocity: the velocity lags by the latency); see
    :class:`testbed.environment.sensing.StateSource`.
    Converted by :func:`testbed.assembly.params.gps_params`."""

    position_sigma_m: Sigma = _GPS["position_sigma_m"]
    vertical_sigma_m: Sigma = _GPS["vertical_sigma_m"]
    correlation_time_s: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e7)] = _GPS[
        "correlation_time_s"
    ]
    white_sigma_m: Sigma = _GPS["white_sigma_m"]
    white_vertical_sigma_m: Sigma | None = None
    velocity_sigma_mps: Sigma = _GPS["velocity_sigma_mps"]
    vertical_velocity_sigma_mps: Sigma = _GPS["vertical_velocity_sigma_mps"]
    latency_ms: Annotated[float, BeforeValidator(_number), Field(ge=0, le=10000)] = (
        _GPS["latency_s"] * 1000.0
    )
    common_mode_fraction: Prob = _GPS["common_mode_fraction"]
    estimator: Literal["ins", "gnss"] = "ins"


_AIRSPEED = _defaults(AirspeedParams)


class AirspeedSpec(_Model):
    """Pitot airspeed of each follower: differential-pressure noise and a per-run offset (Pa).
    Defaults: :class:`testbed.environment.sensors.AirspeedParams`; converted by
    :func:`testbed.assembly.params.airspeed_params`."""

    sigma_pa: Sigma = _AIRSPEED["diff_pressure_sigma_pa"]
    offset_sigma_pa: Sigma = _AIRSPEED["offset_sigma_pa"]


_LINK = _defaults(LinkParams)


class NetworkSpec(_Model):
    """Every follower and the leader broadcast their estimated state at ``rates_hz.network``
    (10 Hz when not given) as MAVLink v2 frames (GLOBAL_POSITION_INT + ATTITUDE); each directed
    link (graph edges both ways, leader to every follower) delays by ``latency_ms`` plus
    exponential jitter of mean ``jitter_ms``, loses with probability ``loss`` (Gilbert-Elliott
    bursts of mean length ``burst`` packets, or Bernoulli with ``burst: null``), optionally by
    range. Receivers keep the newest sample per sender; with ``extrapolate`` positions are
    propagated to now by velocity x age; data older than ``max_age_s`` is dropped (the edge
    contributes nothing). ``message: exact`` sends full-precision doubles instead of MAVLink
    (isolates quantisation). The link fields' defaults are those of
    :class:`testbed.environment.network.LinkParams` (an ESP32 WiFi link, whose docstring gives
    the fit); converted by :func:`testbed.assembly.params.link_params`."""

    latency_ms: Annotated[float, BeforeValidator(_number), Field(ge=0, le=1e5)] = _LINK[
        "latency_ms"
    ]
    jitter_ms: Annotated[float, BeforeValidator(_number), Field(ge=0, le=1e5)] = _LINK["jitter_ms"]
    jitter: Literal["exponential", "uniform"] = _LINK["jitter_dist"]
    loss: Prob = _LINK["loss"]
    burst: Annotated[float, BeforeValidator(_number), Field(ge=1, le=1e6)] | None = _LINK["burst"]
    range_m: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e7)] | None = _LINK[
        "range_m"
    ]
    pdr_range_m: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e7)] | None = _LINK[
        "pdr_range_m"
    ]
    path_loss_exponent: Annotated[float, BeforeValidator(_number), Field(gt=0, le=10)] = _LINK[
        "path_loss_exponent"
    ]
    shadowing_db: Annotated[float, BeforeValidator(_number), Field(gt=0, le=100)] = _LINK[
        "shadowing_db"
    ]
    reorder: bool = _LINK["reorder"]
    duplicate: Prob = _LINK["duplicate"]
    duplicate_lag_ticks: Annotated[int, Field(ge=1, le=100000, strict=True)] = _LINK[
        "duplicate_lag_ticks"
    ]
    extrapolate: bool = True
    max_age_s: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e6)] = 2.0
    message: Literal["mavlink", "exact"] = "mavlink"
    # what a follower assumes of a leader whose packets stopped (testbed.environment.sensing)
    leader_stale: Literal["hold", "straight", "turn", "decay"] = "decay"
    leader_stale_after_s: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e6)] = 0.5
    leader_decay_s: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e6)] = 2.5


SeedValue = Annotated[int, Field(ge=0, le=2**63 - 1, strict=True)]


class Seeds(_Model):
    """Per-component seeds that override the scenario seed for one component only: changing
    ``wind`` reseeds the turbulence and leaves the GNSS, airspeed and network draws unchanged."""

    wind: SeedValue | None = None
    gps: SeedValue | None = None
    airspeed: SeedValue | None = None
    network: SeedValue | None = None


class Environment(_Model):
    """Wind, sensing and links; a section left out is ideal."""

    wind: Wind | None = None
    gps: GpsSpec | None = None
    airspeed: AirspeedSpec | None = None
    network: NetworkSpec | None = None
    seeds: Seeds = Seeds()

    @property
    def ideal_sensing(self) -> bool:
        """True when followers use true states and instant links (no gps, no network)."""
        return self.gps is None and self.network is None and self.airspeed is None


# Valid ranges of the FBWA parameters (units in the names; ArduPlane's own ranges where it has
# them, wider where the stub allows). A parameter missing here is any finite number.
_FBWA_RANGES: dict[str, dict[str, float]] = {
    "ROLL_LIMIT_DEG": {"gt": 0, "le": 90},
    "PTCH_LIM_MAX_DEG": {"gt": 0, "le": 90},
    "PTCH_LIM_MIN_DEG": {"ge": -90, "lt": 0},
    "RC_MIN_US": {"ge": 800, "le": 2200},
    "RC_TRIM_US": {"ge": 800, "le": 2200},
    "RC_MAX_US": {"ge": 800, "le": 2200},
    "THR_MIN": {"ge": 0, "le": 100},
    "THR_MAX": {"ge": 0, "le": 100},
    "SCALING_SPEED": {"gt": 0, "le": 100},
    "AIRSPEED_MIN": {"gt": 0, "le": 100},
    "AIRSPEED_MAX": {"gt": 0, "le": 200},
    "RLL2SRV_TCONST": {"gt": 0, "le": 10},
    "RLL2SRV_RMAX": {"ge": 0, "le": 1000},
    "PTCH2SRV_TCONST": {"gt": 0, "le": 10},
    "PTCH2SRV_RLL": {"ge": 0, "le": 10},
    **{
        f"{axis}_RATE_{gain}": bounds
        for axis in ("RLL", "PTCH")
        for gain, bounds in (
            ("P", {"ge": 0, "le": 100}),
            ("I", {"ge": 0, "le": 100}),
            ("D", {"ge": 0, "le": 100}),
            ("FF", {"ge": 0, "le": 100}),
            ("IMAX", {"ge": 0, "le": 1}),
            ("FLTT", {"gt": 0, "le": 1000}),
            ("FLTD", {"gt": 0, "le": 1000}),
        )
    },
}

FBWAParamsSpec: type[_Model] = create_model(
    "FBWAParamsSpec",
    __base__=_Model,
    __doc__="""The FBWA parameters by their ArduPlane names
    (:class:`testbed.autopilot.fbwa.FBWAParams`, whose fields and defaults this model is made
    from); every one optional, unknown names rejected. Converted by
    :func:`testbed.assembly.params.fbwa_params`.""",
    **{
        name: (
            Annotated[
                float, BeforeValidator(_number), Field(**_FBWA_RANGES.get(name, {}))  # type: ignore[arg-type]
            ],
            default,
        )
        for name, default in _defaults(FBWAParams).items()
    },
)


class Autopilot(_Model):
    """The FBWA autopilot of an aircraft run (``plant: jsbsim``).

    ``fbwa: jsbsim`` (default) flies :mod:`testbed.autopilot.fbwa` as a JSBSim system inside
    each FDM's step (the same discrete controller, at ``rates_hz.autopilot``); ``fbwa: python``
    runs the Python reference as a block of the loop. The two agree to round-off given the same
    state; JSBSim's channel sees the attitude and body rates integrated in its own frame, the
    Python block those published before it (1/120 s older), and its updates fall one physics
    tick later. ``params``: the FBWA's parameters (ArduPlane names), each defaulting to
    :class:`testbed.autopilot.fbwa.FBWAParams`; the same values reach either FBWA, the middle
    loop (its PWM mapping and airspeed range) and the leader's guidance."""

    fbwa: Literal["jsbsim", "python"] = "jsbsim"
    params: FBWAParamsSpec = FBWAParamsSpec()  # type: ignore[valid-type]


# Valid ranges of the TECS parameters (docs/tecs.md section 2; ArduPlane's own ranges widened to
# what the model handles). The 0/1 switches are integers.
_TECS_RANGES: dict[str, dict[str, float]] = {
    "TECS_CLMB_MAX": {"gt": 0, "le": 20}, "TECS_SINK_MIN": {"gt": 0, "le": 20},
    "TECS_SINK_MAX": {"ge": 0, "le": 20}, "TECS_TIME_CONST": {"ge": 0.1, "le": 100},
    "TECS_THR_DAMP": {"ge": 0, "le": 10}, "TECS_INTEG_GAIN": {"ge": 0, "le": 10},
    "TECS_VERT_ACC": {"gt": 0, "le": 100}, "TECS_SPD_OMEGA": {"gt": 0, "le": 10},
    "TECS_RLL2THR": {"ge": 0, "le": 100}, "TECS_SPDWEIGHT": {"ge": 0, "le": 2},
    "TECS_PTCH_DAMP": {"ge": 0, "le": 10}, "TECS_PITCH_MAX": {"ge": 0, "le": 90},
    "TECS_PITCH_MIN": {"ge": -90, "le": 0}, "TECS_HDEM_TCONST": {"gt": 0, "le": 100},
    "TECS_PTCH_FF_V0": {"gt": 0, "le": 100}, "TECS_PTCH_FF_K": {"ge": -5, "le": 0},
    "TRIM_THROTTLE": {"ge": 0, "le": 100}, "THR_SLEWRATE": {"ge": 0, "le": 1000},
    "STALL_PREVENTION": {"ge": 0, "le": 1}, "PROP_FAIL_DETECT": {"ge": 0, "le": 1},
    "PROP_FAIL_TIME_S": {"gt": 0, "le": 100}, "PROP_FAIL_ARSPD": {"gt": 0, "le": 200},
    "PROP_FAIL_RETRY_S": {"ge": 0, "le": 1e4},
}  # fmt: skip

TECSParamsSpec: type[_Model] = create_model(
    "TECSParamsSpec",
    __base__=_Model,
    __doc__="""The TECS parameters of ``middle_loop: tecs`` by their ArduPlane names
    (:class:`testbed.autopilot.tecs.TECSParams`, whose fields and defaults this model is made
    from); every one optional, unknown names rejected. Converted by
    :func:`testbed.assembly.params.tecs_params`.""",
    **{
        name: (
            Annotated[int, Field(strict=True, **_TECS_RANGES[name])]  # type: ignore[arg-type]
            if isinstance(default, int)
            else Annotated[float, BeforeValidator(_number), Field(**_TECS_RANGES[name])],  # type: ignore[arg-type]
            default,
        )
        for name, default in _defaults(TECSParams).items()
    },
)


MAX_RMS_WINDOWS = 16
"""The most named RMS windows (``metrics.windows``) a scenario may give."""
WindowName = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_]*$", max_length=40)]
WindowBound = Annotated[float, BeforeValidator(_number), Field(ge=0, le=1e6)]


class Metrics(_Model):
    """How the summary judges a run."""

    convergence_threshold_m: Pos = 10.0
    steady_after_s: NonNeg = 60.0
    recovery_hold_s: Annotated[float, BeforeValidator(_number), Field(ge=0, le=1e5)] = 10.0
    """After a fault, how long every agent must stay within the threshold to have recovered."""
    separation_threshold_m: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e4)] = 5.0
    """Aircraft closer than this (m, centre to centre) count in the summary's
    ``safety.time_below_separation_threshold_s``. Default 5 m: two X8 wingspans (2 x 2.10 m,
    ``wingspan`` in aircraft/skywalker_x8/skywalker_x8.xml) rounded up; two X8s side by side at
    5 m still have 2.9 m between their wingtips."""
    windows: Annotated[
        dict[WindowName, tuple[WindowBound, WindowBound | None]],
        Field(max_length=MAX_RMS_WINDOWS),
    ] = {}
    """Named time windows [start_s, end_s] (s; end_s null: to the end) over which the summary
    also gives the RMS of |zeta_i| (``rms_position_error_windows_m``): ``{from_40s: [40, null]}``.
    A window with too few samples in the run gives null and an ``rms_window`` warning."""


_SEPARATION_DEFAULT = Metrics.model_fields["separation_threshold_m"].default


WARNING_IDS = ("proposition1", "no_leader_gain", "unused_environment", "virtual_leader",
               "steady_window", "rms_window", "unused_eta", "a1_violated")  # fmt: skip
"""The warnings a scenario can silence (``warnings.ignore``), as docs/scenarios.md lists them."""


MavlinkId = Annotated[int, Field(ge=1, le=255, strict=True)]


class MavlinkIdentity(_Model):
    """Who the RC_CHANNELS_OVERRIDE frames come from: the companion computer's MAVLink system and
    component ids (1-255). Each FBWA takes overrides from this system only (ArduPilot's
    SYSID_MYGCS), the tlogs log the frames with them, and ``testbed companion`` sends as the
    same ids. Defaults 255/190: a ground station's (SYSID_MYGCS's default 255, component
    MAV_COMP_ID_MISSIONPLANNER), the frames' bytes as they always were. Give a system id
    that no aircraft of the run has (they are 1..n, and n + 1 for a flying leader)."""

    companion_system_id: MavlinkId = 255
    companion_component_id: MavlinkId = 190


class TelemetrySpec(_Model):
    """The run's MAVLink identities (``mavlink``)."""

    mavlink: MavlinkIdentity = MavlinkIdentity()


class Warnings(_Model):
    """Warnings the scenario's author knows about: ``ignore`` names those not to print, and not
    to put in the summary's ``warnings``. A warning only reports; silencing it changes nothing
    else (the summary's figures stay as they are, a null stays null)."""

    ignore: Annotated[list[Literal[WARNING_IDS]], Field(max_length=len(WARNING_IDS))] = []  # type: ignore[valid-type]


# Faults: each has a window [start_s, end_s) in simulated seconds; end_s left out means to the
# end of the run. A window takes effect at the first control tick at or after start_s and ends at
# the first control tick at or after end_s (the fault block runs at the control rate).

FaultTime = Annotated[float, BeforeValidator(_number), Field(ge=0, le=1e6)]


class _Fault(_Model):
    start_s: FaultTime
    end_s: FaultTime | None = None


class GpsOutageFault(_Fault):
    """The GNSS receivers of ``agents`` (ids; all followers when left out) give no fix."""

    kind: Literal["gps_outage"]
    agents: list[str] | None = None


class LinkBlackoutFault(_Fault):
    """No packet gets through on the links between two agents (both ways), or on every link of
    the network (the leader's too) when ``between`` is left out."""

    kind: Literal["link_blackout"]
    between: Annotated[list[str], Field(min_length=2, max_length=2)] | None = None


class LeaderLinkLossFault(_Fault):
    """The leader's packets to ``agents`` (all followers when left out) are lost."""

    kind: Literal["leader_link_loss"]
    agents: list[str] | None = None


class AgentSilentFault(_Fault):
    """``agents`` stop broadcasting (they still fly and receive)."""

    kind: Literal["agent_silent"]
    agents: Annotated[list[str], Field(min_length=1)]


class AgentLostFault(_Fault):
    """``agents`` are lost for good at start_s: they leave the simulation (their aircraft is no
    longer flown, their radios fall silent) and the others carry on without them."""

    kind: Literal["agent_lost"]
    agents: Annotated[list[str], Field(min_length=1)]


class ElevonStuckFault(_Fault):
    """One elevon of each of ``agents`` sticks where it is (JSBSim actuator fail_stuck)."""

    kind: Literal["elevon_stuck"]
    agents: Annotated[list[str], Field(min_length=1)]
    side: Literal["left", "right"] = "left"


class MotorFailureFault(_Fault):
    """The motors of ``agents`` give no power (JSBSim throttle actuator fail_zero)."""

    kind: Literal["motor_failure"]
    agents: Annotated[list[str], Field(min_length=1)]


class GustFault(_Fault):
    """A severe 1-cosine gust over the window on the whole field: peak ``speed_mps`` horizontal,
    blowing from ``from_deg``, plus ``down_mps`` vertical (positive down). Needs ``end_s``."""

    kind: Literal["gust"]
    speed_mps: Annotated[float, BeforeValidator(_number), Field(ge=0, le=100)] = 10.0
    from_deg: Annotated[float, BeforeValidator(_number), Field(ge=-360, le=360)] = 0.0
    down_mps: Annotated[float, BeforeValidator(_number), Field(ge=-100, le=100)] = 0.0


class NanFault(_Fault):
    """A numerical fault: from start_s the outputs of the block named ``block`` become NaN (the
    run must end ``diverged`` on that tick)."""

    kind: Literal["nan"]
    block: Annotated[str, Field(min_length=1, max_length=100)]


def _spec_text(value: str) -> str:
    """A ``specs:`` entry must read as a spec (testbed.specs.read_spec); kept as written."""
    read_spec(value)
    return value


SpecText = Annotated[str, AfterValidator(_spec_text)]


Fault = Annotated[
    GpsOutageFault | LinkBlackoutFault | LeaderLinkLossFault | AgentSilentFault
    | AgentLostFault | ElevonStuckFault | MotorFailureFault | GustFault | NanFault,
    Field(discriminator="kind"),
]  # fmt: skip


class Scenario(_Model):
    """A whole scenario. Every field, its unit, default and range: docs/scenarios.md."""

    name: RunName
    description: str = ""
    seed: Annotated[int, Field(ge=0, le=2**63 - 1, strict=True)] = 1
    duration_s: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e6)]
    plant: Literal[tuple(PLANTS)]  # type: ignore[valid-type]  # testbed.assembly.registry
    aircraft_dirs: list[str] = []
    dimension: Annotated[int, Field(ge=2, le=64, strict=True)] = 3
    rates_hz: Rates = Rates()
    origin: OriginSpec = OriginSpec()
    leader: Leader
    agents: Annotated[list[Agent], Field(min_length=1, max_length=MAX_AGENTS)]
    formation: Formation = Formation()
    environment: Environment = Environment()
    autopilot: Autopilot = Autopilot()
    middle_loop: Literal["paper", "tecs"] = "paper"
    tecs: TECSParamsSpec = TECSParamsSpec()  # type: ignore[valid-type]
    metrics: Metrics = Metrics()
    faults: Annotated[list[Fault], Field(max_length=1000)] = []
    specs: Annotated[list[SpecText], Field(max_length=MAX_SPECS)] = []
    """Requirements on the run's summary, ``FIELD OP BOUND`` (testbed.specs): checked after
    the run into the summary's ``specs`` and ``specs_passed``."""
    warnings: Warnings = Warnings()
    telemetry: TelemetrySpec = TelemetrySpec()

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler) -> Any:
        """Leave ``warnings`` out of dumps while it silences nothing (and ``middle_loop`` and
        ``tecs`` while they are the defaults, and ``metrics.windows`` while it names none), so
        the run ids of batches and the run directory's ``scenario.yaml`` stay those of scenarios
        without the fields."""
        data = handler(self)
        if isinstance(data, dict) and not self.metrics.windows:
            metrics = data.get("metrics")
            if isinstance(metrics, dict):
                metrics.pop("windows", None)
        if isinstance(data, dict) and self.metrics.separation_threshold_m == _SEPARATION_DEFAULT:
            metrics = data.get("metrics")
            if isinstance(metrics, dict):  # likewise the default separation threshold
                metrics.pop("separation_threshold_m", None)
        if isinstance(data, dict) and not self.warnings.ignore:
            data.pop("warnings", None)
        if isinstance(data, dict) and self.telemetry == TelemetrySpec():
            data.pop("telemetry", None)  # likewise the default MAVLink identities
        if isinstance(data, dict) and not self.specs:
            data.pop("specs", None)  # run ids of scenarios without specs stay as they were
        if isinstance(data, dict) and self.middle_loop == "paper" and self.tecs == TECSParamsSpec():
            data.pop("middle_loop", None)  # likewise the Sec. VI loop with untouched TECS fields
            data.pop("tecs", None)
        return data

    # Derived quantities -----------------------------------------------------------------------

    def period_ticks(self, rate_hz: float) -> int:
        """Physics ticks per period of a block at ``rate_hz`` (checked to divide exactly)."""
        return period_in_ticks(self.rates_hz.physics, rate_hz)

    @property
    def autopilot_hz(self) -> float:
        """The FBWA rate of an aircraft run: ``rates_hz.autopilot``, 60 Hz when not given."""
        return self.rates_hz.autopilot or 60.0

    def component_seed(self, component: str) -> int:
        """The seed of one random component: ``environment.seeds.<component>`` or ``seed``."""
        override = getattr(self.environment.seeds, component.split(".")[0], None)
        return self.seed if override is None else override

    @property
    def gps_hz(self) -> float:
        """The GNSS rate: ``rates_hz.gps``, 5 Hz when not given (ArduPilot/PX4 SITL default)."""
        return self.rates_hz.gps or 5.0

    @property
    def wind_hz(self) -> float:
        """The rate the wind is updated in the FDMs: ``rates_hz.wind``, 20 Hz when not given (an
        X8 at 18 m/s moves 0.9 m per update, a fraction of the turbulence grid's 4-8 m)."""
        return self.rates_hz.wind or 20.0

    @property
    def network_hz(self) -> float:
        """The broadcast rate: ``rates_hz.network``, 10 Hz when not given (the paper's ~10 Hz)."""
        return self.rates_hz.network or 10.0

    @property
    def dt_s(self) -> float:
        """The physics step (s)."""
        return 1.0 / self.rates_hz.physics

    @property
    def n_ticks(self) -> int:
        """Number of physics ticks in the run."""
        return round(self.duration_s * self.rates_hz.physics)


# ---------------------------------------------------------------------------------------------
# Loading


class _UniqueKeyLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """SafeLoader that refuses duplicate mapping keys (PyYAML silently keeps the last one).

    It parses with libyaml when PyYAML has it (a 1 MiB file in a fraction of a second, nesting
    bounded by libyaml), with PyYAML's pure-Python parser otherwise."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # '<<' merge keys: explicit keys may override merged ones, as YAML says
        if not isinstance(key_node, yaml.ScalarNode):
            raise yaml.constructor.ConstructorError(
                None, None, "mapping keys must be plain scalars", key_node.start_mark
            )
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {show(key)}", key_node.start_mark
            )
        seen.add(key)
    return yaml.constructor.SafeConstructor.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def shipped_scenarios() -> Path:
    """The folder of shipped scenarios: the working tree's ``scenarios/`` when the working
    directory is inside a checkout, else the installed package's
    (:func:`testbed.data_files.data_folder`)."""
    return data_folder("scenarios")


DEFAULT_SCENARIO = "paper_2019_rectangle"


def shipped_names() -> list[str]:
    """The names of the shipped scenarios (the stems of ``shipped_scenarios()/*.yaml``)."""
    return sorted(p.stem for p in shipped_scenarios().glob("*.yaml"))


def is_path_like(name_or_path: str) -> bool:
    """Whether a command-line argument is meant as a file (it exists, ends in .yaml/.yml or has
    a '/') rather than the name of a shipped scenario or sweep."""
    path = Path(name_or_path)
    return path.exists() or path.suffix in (".yaml", ".yml") or "/" in name_or_path


def resolve_scenario_path(name_or_path: str | None) -> Path:
    """A path as given, or the name of a shipped scenario (``unicycle_m3``), or the default.

    Names resolve in :func:`shipped_scenarios` (the working tree's copy when run from a
    checkout). An unknown name raises :class:`ScenarioError` listing the shipped names.
    """
    if name_or_path is None:
        return shipped_scenarios() / f"{DEFAULT_SCENARIO}.yaml"
    if is_path_like(name_or_path):
        return Path(name_or_path)
    shipped = shipped_scenarios() / f"{name_or_path}.yaml"
    if shipped.is_file():
        return shipped
    raise ScenarioError(
        name_or_path, None, f"no such file, and not a shipped scenario in {shipped_scenarios()} "
        f"(shipped: {', '.join(shipped_names())}; 'testbed list' describes them)",
    )  # fmt: skip


def parse_yaml(text: str) -> tuple[Any, yaml.Node | None]:
    """Plain data and the node tree (for line numbers) of one YAML document, parsed once.

    The composed tree is checked by :func:`testbed.limits.check_yaml_tree` (size with every
    alias expanded, nesting) before anything is built from it. Raises yaml.YAMLError,
    YamlLimitError, RecursionError, or ValueError (a value Python cannot represent, e.g. an
    integer of more than 4300 digits); :func:`load_yaml` turns each into one ScenarioError.
    """
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, None
        check_yaml_tree(node)
        return loader.construct_document(node), node
    finally:
        loader.dispose()


_PARSED: dict[tuple[str, bytes], tuple[Any, yaml.Node | None] | ScenarioError] = {}
"""The last few files :func:`load_yaml` parsed, by path and content digest: a command that
reads a file twice (``testbed validate`` asks first whether it is a sweep) parses it once."""


def load_yaml(path: Path, max_bytes: int = MAX_SCENARIO_BYTES) -> tuple[Any, yaml.Node | None]:
    """Read a YAML file into plain data and its node tree (for line numbers).

    The file must be a regular file of at most ``max_bytes`` (1 MiB), checked before it is read:
    a directory, FIFO or device (``/dev/zero``) is refused, never read. The same bytes are parsed
    once per process: the data is a fresh copy each time, the node tree shared (read only).
    """
    source = str(path)
    try:
        raw = read_regular_file(path, max_bytes)
    except FileNotFoundError:
        raise ScenarioError(source, None, "file not found") from None
    except InputLimitError as exc:
        raise ScenarioError(source, None, str(exc)) from None
    except OSError as exc:
        raise ScenarioError(source, None, f"cannot read file: {exc}") from None
    key = (source, hashlib.sha256(raw).digest())
    if key not in _PARSED:
        while len(_PARSED) >= 4:
            del _PARSED[next(iter(_PARSED))]
        try:
            _PARSED[key] = _parse_file(raw, source)
        except ScenarioError as exc:
            _PARSED[key] = exc
    parsed = _PARSED[key]
    if isinstance(parsed, ScenarioError):
        raise ScenarioError(parsed.source, parsed.field, parsed.message, parsed.line)
    return copy.deepcopy(parsed[0]), parsed[1]


def _parse_file(raw: bytes, source: str) -> tuple[Any, yaml.Node | None]:
    """:func:`parse_yaml` of a file's bytes; every failure is one ScenarioError."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(source, None, f"cannot read file: {exc}") from None
    try:
        return parse_yaml(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = exc.problem or exc.context or "invalid YAML"
        raise ScenarioError(source, None, f"YAML syntax error: {problem}", line) from None
    except yaml.YAMLError as exc:
        raise ScenarioError(source, None, f"YAML syntax error: {exc}") from None
    except YamlLimitError as exc:
        raise ScenarioError(source, format_loc(exc.loc) if exc.loc else None, str(exc),
                            exc.line) from None  # fmt: skip
    except RecursionError:
        raise ScenarioError(source, None, "YAML nesting is too deep") from None
    except ValueError as exc:  # int("1" * 5000), a timestamp with month 13
        raise ScenarioError(source, None, f"a YAML value cannot be read: {exc}") from None


def read_scenario(
    path: str | Path,
    overrides: list[str] | None = None,
    seed: int | None = None,
    duration_s: float | None = None,
) -> tuple[Scenario, yaml.Node | None]:
    """Load, override (``--set path=value``), validate and field-check a scenario file.

    Returns the scenario and the YAML node tree (for line numbers in later errors).
    """
    path = Path(path)
    source = str(path)
    data, node = load_yaml(path)
    if not isinstance(data, dict):
        raise ScenarioError(source, None, "a scenario must be a YAML mapping of fields")
    data.setdefault("name", path.stem)
    for item in overrides or []:
        apply_override(data, item)
    if seed is not None:
        data["seed"] = seed
    if duration_s is not None:
        data["duration_s"] = duration_s
    try:
        scenario = validate_data(data, source, node)
        check_fields(scenario, source, node)
    except ScenarioError as exc:
        raise blame_overrides(exc, overrides or [], data) from None
    return scenario, node


def blame_overrides(exc: ScenarioError, overrides: list[str], data: Any) -> ScenarioError:
    """``exc`` (and each of its ``problems``) blamed on the ``--set`` that gave the field's
    value, when one did: "(from --set PATH=VALUE)" and no line, since the value is not in the
    file. ``data`` is the scenario data after the overrides (agent ids -> list indices)."""

    def blame(err: ScenarioError) -> ScenarioError:
        field = err.field or ""
        for item in reversed(overrides):  # the last override of a path is the one that counts
            loc = override_loc(item.split("=", 1)[0].strip(), data)
            if field == loc or field.startswith((f"{loc}.", f"{loc}[")):
                return ScenarioError(err.source, err.field, f"{err.message} (from --set {item})")
        return err

    out = blame(exc)
    problems = tuple(blame(p) for p in exc.problems)
    if out is exc and problems == exc.problems:
        return exc
    out.problems = problems
    return out


def override_loc(path: str, data: Any) -> str:
    """A ``--set`` path as error locations name it: ``agents.uav1.alpha`` -> ``agents[0].alpha``."""
    here: Any = data
    loc: list[Any] = []
    for part in path.split("."):
        if isinstance(here, list):
            index = list_index(here, part)
            if index is None:
                return format_loc((*loc, part))
            loc.append(index)
            here = here[index]
        else:
            loc.append(part)
            here = here.get(part) if isinstance(here, dict) else None
    return format_loc(tuple(loc))


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """:func:`read_scenario` without the node tree."""
    return read_scenario(path, overrides)[0]


def validate_data(data: dict[str, Any], source: str, node: yaml.Node | None = None) -> Scenario:
    """Validate plain data into a Scenario; pydantic's errors become one ScenarioError.

    The error is the first problem; its ``problems`` holds every problem (one per field) when
    there are several, for ``testbed validate`` to list (``str`` adds "(and N more problems)").
    """
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        problems = _problems(exc.errors(include_url=False), data, source, node)
        error = problems[0]
        if len(problems) > 1:
            error = ScenarioError(error.source, error.field, error.message, error.line)
            error.problems = tuple(problems)
        raise error from None


def _problems(
    errors: list[Any], data: dict[str, Any], source: str, node: yaml.Node | None
) -> list[ScenarioError]:
    """One ScenarioError per field pydantic rejected, in pydantic's order.

    Of several errors for one value (one per member of a union such as beta's scalar / per-axis /
    per-edge forms), the deepest location is the branch the user meant: the errors at or below
    the first remaining one's location are one problem, reported at the deepest of them. Linear
    in the errors (a list of 200 000 wrong entries is 200 000 errors): each joins the earliest
    problem whose location is a prefix of its own, found among its own location's prefixes.
    """
    groups: dict[tuple[Any, ...], list[tuple[Any, tuple[Any, ...]]]] = {}
    rank: dict[tuple[Any, ...], int] = {}
    for e in errors:
        loc = _clean_loc(e["loc"], data)
        keys = [loc[:k] for k in range(len(loc) + 1) if loc[:k] in groups]
        if keys:
            groups[min(keys, key=rank.__getitem__)].append((e, loc))
        else:
            rank[loc] = len(rank)
            groups[loc] = [(e, loc)]
    out: list[ScenarioError] = []
    seen: set[tuple[str, str]] = set()
    for same in groups.values():
        err, loc = max(same, key=lambda item: len(item[1]))
        problem = ScenarioError(source, format_loc(loc), _message(err), line_of(node, loc))
        if (problem.field or "", problem.message) not in seen:
            seen.add((problem.field or "", problem.message))
            out.append(problem)
    return out


def _clean_loc(loc: tuple[Any, ...], data: Any) -> tuple[Any, ...]:
    """The part of a pydantic error location that names real fields of ``data``.

    Pydantic inserts union-member and validator tags (``tuple[...]``, ``function-before[...]``,
    the discriminator value) into locations; walking the input data tells them from field names.
    The last part is kept even when absent from the data (a missing field).
    """
    out: list[Any] = []
    here = data
    for k, part in enumerate(loc):
        last = k == len(loc) - 1
        if (
            isinstance(here, dict)
            and part in here
            and not isinstance(here[part], dict | list | tuple)
            and part in (here.get("kind"), here.get("type"))
            and not last
        ):
            # A union tag that is also a field name (the leader kind 'aircraft' beside the
            # 'aircraft' field): the part names this mapping's own discriminator value.
            continue
        if isinstance(here, dict) and part in here:
            out.append(part)
            here = here[part]
        elif isinstance(here, list | tuple) and isinstance(part, int) and 0 <= part < len(here):
            out.append(part)
            here = here[part]
        elif last and isinstance(here, dict) and isinstance(part, str) and "[" not in part:
            out.append(part)  # a required field that is missing
    return tuple(out)


def _message(err: dict[str, Any]) -> str:
    kind = err["type"]
    msg = str(err["msg"])
    if kind == "extra_forbidden":
        return "unknown field (check the spelling; see the scenario reference, docs/scenarios.md)"
    if kind == "missing":
        return "required field is missing"
    if kind == "value_error":
        msg = msg.removeprefix("Value error, ")
    return msg[0].lower() + msg[1:] if msg else msg


def format_loc(loc: tuple[Any, ...]) -> str:
    """('agents', 0, 'alpha', 1) -> 'agents[0].alpha[1]' (a key longer than 80 characters is
    cut: an error line quotes the file's keys, and a key can be a megabyte long)."""
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + clip(str(part), 80)
    return text or "(top level)"


def line_of(node: yaml.Node | None, loc: tuple[Any, ...]) -> int | None:
    """1-based YAML line of the deepest node along ``loc`` that exists in the file.

    Of a key given by a ``<<`` merge and again explicitly, the explicit one counts (the merged
    pairs come first in a constructed node, and the last pair of a key is its value)."""
    if node is None:
        return None
    for part in loc:
        child = None
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if k.value == str(part):
                    child = v
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int):
            child = node.value[part] if 0 <= part < len(node.value) else None
        if child is None:
            break
        node = child
    return node.start_mark.line + 1


def apply_override(data: dict[str, Any], item: str) -> None:
    """Apply one ``path=value`` override in place. ``value`` is parsed as YAML.

    Path segments are mapping keys, list indices (negative ones count from the end:
    ``agents.-1.alpha=0``), or agent ids for the ``agents`` list (``agents.uav1.alpha=0``); see
    :func:`list_index`. The last key may be new (a field the file leaves at its default).
    """
    if "=" not in item:
        raise ScenarioError("--set", item, "expected PATH=VALUE, e.g. duration_s=60")
    path, text = item.split("=", 1)
    parts = path.strip().split(".")
    if not all(parts):
        raise ScenarioError("--set", path, "empty path segment")
    try:
        value, _ = parse_yaml(text)
    except yaml.MarkedYAMLError as exc:
        problem = exc.problem or exc.context or "invalid YAML"
        raise ScenarioError("--set", path, f"value is not valid YAML: {problem}") from None
    except YamlLimitError as exc:
        raise ScenarioError("--set", path, f"value refused: {exc}") from None
    except (yaml.YAMLError, RecursionError, ValueError):
        raise ScenarioError("--set", path, "value is not valid YAML") from None
    target: Any = data
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        where = ".".join(parts[: k + 1])
        if isinstance(target, list):
            index = list_index(target, part)
            if index is None:
                raise ScenarioError("--set", where, f"no list entry '{part}' (index or agent id)")
            if last:
                target[index] = value
            else:
                target = target[index]
        elif isinstance(target, dict):
            if last:
                target[part] = value
            elif part not in target or target[part] is None:
                target[part] = {}
                target = target[part]
            else:
                target = target[part]
        else:
            raise ScenarioError("--set", where, "cannot descend into a scalar value")


def list_index(items: list[Any], part: str) -> int | None:
    """The entry of ``items`` that one path segment of an override names, as an index >= 0.

    A segment of ASCII digits with an optional leading ``-`` is an index, negative ones counting
    from the end as in Python (``agents.-1`` is the last agent); it is returned in ``0 ..
    len - 1``, the form error locations use (``agents[2]``). Any other segment is an ``id``
    (``agents.uav1``): the first mapping entry with that id. None when nothing matches (an index
    out of range, an unknown id). Used by :func:`apply_override` and the sweep paths of
    :mod:`testbed.batch.sweep`, so both read a path alike.
    """
    if part.isascii() and part.removeprefix("-").isdigit():
        index = int(part)
        return index % len(items) if -len(items) <= index < len(items) else None
    for i, entry in enumerate(items):
        if isinstance(entry, dict) and entry.get("id") == part:
            return i
    return None


# ---------------------------------------------------------------------------------------------
# Cross-field checks


def check_fields(scenario: Scenario, source: str, node: yaml.Node | None = None) -> None:
    """Checks that relate fields: vector lengths vs ``dimension``, rates, duration, limits."""

    def fail(loc: tuple[Any, ...], message: str) -> None:
        raise ScenarioError(source, format_loc(loc), message, line_of(node, loc))

    first: dict[str, int] = {}
    for i, agent in enumerate(scenario.agents):
        k = first.setdefault(agent.id.casefold(), i)
        if k != i and scenario.agents[k].id != agent.id:  # the same id twice: the graph's check
            fail(("agents", i, "id"), f"{_show(agent.id)} differs from agents[{k}].id "
                 f"{_show(scenario.agents[k].id)} only in case (ids name files, tlog/ID.tlog, "
                 "and some file systems ignore case)")  # fmt: skip
    m = scenario.dimension
    rates = scenario.rates_hz
    kind = plant_kind(scenario.plant)
    if kind.dimension is not None and m != kind.dimension:
        fail(("dimension",), f"plant {kind.name} flies in {kind.dimension} dimensions, got {m}")
    for name in ("control", "autopilot", "gps", "network", "wind"):
        rate = getattr(rates, name)
        if name == "autopilot" and kind.aircraft:
            rate = scenario.autopilot_hz  # the default rate is checked like a given one
        if name == "gps" and scenario.environment.gps is not None:
            rate = scenario.gps_hz
        if name == "network" and scenario.environment.network is not None:
            rate = scenario.network_hz
        if name == "wind" and scenario.environment.wind is not None:
            rate = scenario.wind_hz
        if rate is None:
            continue
        try:
            period_in_ticks(rates.physics, rate)
        except ValueError:
            fail(
                ("rates_hz", name),
                f"{rate:g} Hz does not divide the physics rate {rates.physics:g} Hz "
                "into a whole number of ticks",
            )
    ticks = scenario.duration_s * rates.physics
    control_ticks = scenario.period_ticks(rates.control)
    if round(ticks) < control_ticks:
        fail(("duration_s",), f"{scenario.duration_s:g} s is shorter than one control period")
    if abs(ticks - round(ticks)) > 1e-6 or round(ticks) % control_ticks:
        fail(
            ("duration_s",),
            f"{scenario.duration_s:g} s is not a whole number of control periods "
            f"({1 / rates.control:g} s)",
        )
    _check_run_limits(scenario, control_ticks, fail)

    path = scenario.leader.path
    if isinstance(path, LinePath):
        for key in ("start_m", "direction"):
            vec = getattr(path, key)
            if vec is not None and len(vec) != m:
                fail(("leader", "path", key), f"has {len(vec)} entries, dimension is {m}")
        if path.direction is not None and not any(path.direction):
            fail(("leader", "path", "direction"), "must not be the zero vector")
    else:
        if m == 2 and path.altitude_m != 0:
            fail(("leader", "path", "altitude_m"), "needs dimension >= 3 (the plane is e1-e2)")
        if isinstance(path, RectanglePath):
            limit = min(path.length_m, path.width_m) / 2
            if path.corner_radius_m > limit:
                fail(
                    ("leader", "path", "corner_radius_m"),
                    f"{path.corner_radius_m:g} m exceeds half the shorter side ({limit:g} m)",
                )
        if isinstance(path, FigureEightPath) and not path.separation_m > 2 * path.radius_m:
            fail(
                ("leader", "path", "separation_m"),
                f"{path.separation_m:g} m must exceed twice the radius ({2 * path.radius_m:g} m): "
                "the lobes would overlap",
            )

    if isinstance(scenario.formation.beta, tuple) and len(scenario.formation.beta) not in (1, m):
        fail(("formation", "beta"), f"has {len(scenario.formation.beta)} entries; give 1 or {m}")
    if scenario.formation.speed_model.g_per_s == 0:
        fail(("formation", "speed_model", "g_per_s"), "must be non-zero (g_i maps to R \\ {0})")

    for k, agent in enumerate(scenario.agents):
        base = ("agents", k)
        for key, vec in (
            ("offset_m", agent.offset_m),
            ("initial.position_m", agent.initial.position_m),
        ):
            if len(vec) != m:
                fail((*base, *key.split(".")), f"has {len(vec)} entries, dimension is {m}")
        if len(agent.alpha) not in (1, m):
            fail((*base, "alpha"), f"has {len(agent.alpha)} entries; give 1 or {m}")
        if m == 2 and agent.initial.pitch_deg != 0:
            fail((*base, "initial", "pitch_deg"), "needs dimension >= 3")
        limits = agent.speed_limits_mps
        if limits is not None:
            lo, hi = limits
            if math.isnan(lo) or math.isnan(hi):
                fail((*base, "speed_limits_mps"), "limits must be numbers, not NaN")
            if not lo < hi:
                fail((*base, "speed_limits_mps"), f"lower limit {lo:g} must be below upper {hi:g}")
            if lo == math.inf or hi == -math.inf:
                fail((*base, "speed_limits_mps"), "use -.inf for no lower and .inf for no upper")
            if math.isfinite(lo) and lo < 0:
                fail((*base, "speed_limits_mps"), f"lower limit {lo:g} must be >= 0")
            s0 = agent.initial.speed_mps
            if not lo < s0 < hi:
                fail(
                    (*base, "initial", "speed_mps"),
                    f"{s0:g} m/s is outside speed_limits_mps ({lo:g}, {hi:g}); the theory needs "
                    "s_i(0) in S_i",
                )

    fbwa = scenario.autopilot.params
    for lo, hi in (("RC_MIN_US", "RC_TRIM_US"), ("RC_TRIM_US", "RC_MAX_US"),
                   ("AIRSPEED_MIN", "AIRSPEED_MAX")):  # fmt: skip
        if not getattr(fbwa, lo) < getattr(fbwa, hi):
            fail(("autopilot", "params", hi), f"{getattr(fbwa, hi):g} must exceed {lo} "
                 f"({getattr(fbwa, lo):g})")  # fmt: skip
    if fbwa.THR_MIN > fbwa.THR_MAX:
        fail(("autopilot", "params", "THR_MAX"), f"{fbwa.THR_MAX:g} is below THR_MIN "
             f"({fbwa.THR_MIN:g})")  # fmt: skip
    if scenario.middle_loop == "tecs" and not kind.aircraft:
        fail(("middle_loop",), f"tecs flies aircraft (plant: jsbsim); plant {kind.name} has no "
             "throttle or pitch to give it")  # fmt: skip

    env = scenario.environment
    for key in ("gps", "network"):
        if getattr(env, key) is not None and m != 3:
            fail(("environment", key), f"models 3-D NED states; dimension is {m}")
    net = env.network
    problem = None if net is None else gilbert_elliott_problem(net.loss, net.burst)
    if problem is not None:
        fail(("environment", "network", "loss"), problem)
    shear = env.wind.shear if env.wind is not None else None
    if shear is not None and shear.kind == "log" and shear.reference_height_m <= shear.roughness_m:
        fail(
            ("environment", "wind", "shear", "reference_height_m"),
            f"{shear.reference_height_m:g} m must exceed the roughness length "
            f"{shear.roughness_m:g} m (the log law is 0 there)",
        )

    for name, (start, end) in scenario.metrics.windows.items():
        if end is not None and not end > start:
            fail(("metrics", "windows", name), f"[{start:g}, {end:g}]: end_s must be after "
                 "start_s")  # fmt: skip
    _check_faults(scenario, fail)
    check_scenario_specs(scenario, fail)  # agent ids, fault indices, window names


def _check_run_limits(scenario: Scenario, control_ticks: int, fail: Any) -> None:
    """What ``testbed run`` could not do, refused by ``validate`` already: more followers than
    MAVLink has system ids for, a recording larger than :data:`testbed.limits.MAX_RECORD_BYTES`
    (docs/scenarios.md, "Limits")."""
    n = len(scenario.agents)
    env = scenario.environment
    kind = plant_kind(scenario.plant)
    needs_ids = [what for what, present in (
        (f"plant {scenario.plant}", kind.aircraft), ("environment.gps", env.gps is not None),
        ("environment.airspeed", env.airspeed is not None),
        ("environment.network", env.network is not None),
    ) if present]  # fmt: skip
    if needs_ids and n > MAX_MAVLINK_AGENTS:
        fail(("agents",), f"{n} agents with {needs_ids[0]}: at most {MAX_MAVLINK_AGENTS} (MAVLink "
             "system ids are 1..255: follower i has i + 1, the leader n + 1)")  # fmt: skip
    samples = scenario.n_ticks // control_ticks + 1
    extra = (8 if kind.aircraft else 0) + (0 if env.ideal_sensing else 5)
    extra += 3 if kind.aircraft and env.wind is not None else 0
    need = record_bytes(samples, n, scenario.dimension, 2 * len(scenario.formation.edges), extra)
    if need > MAX_RECORD_BYTES:
        fail(("duration_s",), f"{scenario.duration_s:g} s at {scenario.rates_hz.control:g} Hz "
             f"control for {n} agents needs about {size_text(need)} to record, more than the "
             f"{size_text(MAX_RECORD_BYTES)} allowed: shorten duration_s, lower "
             "rates_hz.control or fly fewer agents")  # fmt: skip


# The blocks whose outputs a ``nan`` fault can corrupt, by plant (the registry's ``nan_blocks``).
NAN_BLOCKS = {name: kind.nan_blocks for name, kind in PLANTS.items()}


def _check_faults(scenario: Scenario, fail: Any) -> None:
    """Fault windows inside the run, known agents, and the models each kind acts on."""
    ids = [a.id for a in scenario.agents]
    from testbed.faults import fault_problems

    env = scenario.environment
    has = {name for name, present in (
        ("jsbsim", plant_kind(scenario.plant).aircraft), ("wind", env.wind is not None),
        ("gps", env.gps is not None), ("network", not env.ideal_sensing),
    ) if present}  # fmt: skip
    for k, f in enumerate(scenario.faults):
        base = ("faults", k)
        if f.start_s >= scenario.duration_s:
            fail((*base, "start_s"), f"{f.start_s:g} s is not before the end of the run "
                 f"({scenario.duration_s:g} s)")  # fmt: skip
        if f.end_s is not None and not f.end_s > f.start_s:
            fail((*base, "end_s"), f"{f.end_s:g} s must be after start_s ({f.start_s:g} s)")
        names = list(getattr(f, "agents", None) or []) + list(getattr(f, "between", None) or [])
        for name in names:
            if name not in ids:
                key = "between" if name in (getattr(f, "between", None) or []) else "agents"
                fail((*base, key), f"unknown agent '{name}' (agents: {', '.join(ids)})")
        if len(set(names)) != len(names):
            key = "between" if getattr(f, "between", None) else "agents"
            fail((*base, key), "names an agent twice")
        if f.kind == "link_blackout" and f.between is not None:
            a, b = f.between
            edges = {frozenset(e) for e in scenario.formation.edges}
            if frozenset((a, b)) not in edges:
                fail((*base, "between"), f"{a} and {b} share no edge of formation.edges")
        for key, message in fault_problems(f.kind, has, f.end_s is None):
            fail((*base, key), message)
        if f.kind == "nan":
            known = NAN_BLOCKS[scenario.plant]
            if plant_kind(scenario.plant).aircraft and scenario.leader.kind == "aircraft":
                known = (*known, "leader_guidance")
            if f.block not in known:
                fail((*base, "block"), f"unknown block '{f.block}' (blocks with outputs: "
                     f"{', '.join(known)})")  # fmt: skip
