"""Scenario spec -> runtime parameter type: one conversion function per model.

Each model has one parameter type whose defaults live in one place, the runtime type
(:class:`testbed.geodesy.Origin`, :class:`~testbed.environment.sensors.GpsParams`,
:class:`~testbed.environment.network.LinkParams`,
:class:`~testbed.environment.sensors.AirspeedParams`, :class:`~testbed.environment.wind.Shear`,
:class:`~testbed.autopilot.fbwa.FBWAParams`, :class:`~testbed.autopilot.tecs.TECSParams`); the
scenario's spec models (:mod:`testbed.scenario`) take their defaults from those types' fields.
The functions here are the only place where a spec field's name or unit differs from the runtime
field's (``latency_ms`` -> ``latency_s``, ``sigma_pa`` -> ``diff_pressure_sigma_pa``, ...): each
docstring has the table.
They add no values of their own, except where a table says how a field left out is derived.
The scenario fields are documented in docs/scenarios.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pydantic import BaseModel

from testbed.autopilot.fbwa import FBWAParams
from testbed.autopilot.tecs import TECSParams
from testbed.environment.network.channel import LinkParams
from testbed.environment.sensors.airspeed import AirspeedParams
from testbed.environment.sensors.gps import GNSS_VERTICAL_RATIO, GpsParams
from testbed.environment.wind import Shear
from testbed.geodesy import Origin

if TYPE_CHECKING:
    from testbed.scenario import AirspeedSpec, GpsSpec, NetworkSpec, OriginSpec, ShearSpec

__all__ = [
    "airspeed_params", "fbwa_params", "gps_params", "link_params", "origin", "shear", "tecs_params",
]  # fmt: skip


def origin(spec: OriginSpec) -> Origin:
    """The geodetic origin of E of ``origin:``.

    =============  ==============  =====
    scenario       Origin          unit
    =============  ==============  =====
    ``lat_deg``    ``lat_deg``     deg
    ``lon_deg``    ``lon_deg``     deg
    ``alt_m``      ``alt_m``       m (above sea level)
    =============  ==============  =====
    """
    return Origin(spec.lat_deg, spec.lon_deg, spec.alt_m)


def gps_params(spec: GpsSpec) -> GpsParams:
    """The GNSS error model of ``environment.gps`` (``estimator`` is not a receiver parameter:
    the sensing block reads it from the spec).

    ================================  ================================  ===========================
    scenario                          GpsParams                         conversion
    ================================  ================================  ===========================
    ``position_sigma_m``              ``position_sigma_m``              m, as is
    ``vertical_sigma_m``              ``vertical_sigma_m``              m, as is
    ``correlation_time_s``            ``correlation_time_s``            s, as is
    ``white_sigma_m``                 ``white_sigma_m``                 m, as is
    ``white_vertical_sigma_m``        ``white_vertical_sigma_m``        m, as is; left out (null):
                                                                        GNSS_VERTICAL_RATIO (2) x
                                                                        ``white_sigma_m``
    ``velocity_sigma_mps``            ``velocity_sigma_mps``            m/s, as is
    ``vertical_velocity_sigma_mps``   ``vertical_velocity_sigma_mps``   m/s, as is
    ``latency_ms``                    ``latency_s``                     ms -> s (/ 1000)
    ``common_mode_fraction``          ``common_mode_fraction``          fraction, as is
    ================================  ================================  ===========================
    """
    white_vertical = spec.white_vertical_sigma_m
    if white_vertical is None:  # GNSS vertical error is about twice the horizontal
        white_vertical = GNSS_VERTICAL_RATIO * spec.white_sigma_m
    return GpsParams(
        position_sigma_m=spec.position_sigma_m,
        vertical_sigma_m=spec.vertical_sigma_m,
        correlation_time_s=spec.correlation_time_s,
        white_sigma_m=spec.white_sigma_m,
        white_vertical_sigma_m=white_vertical,
        velocity_sigma_mps=spec.velocity_sigma_mps,
        vertical_velocity_sigma_mps=spec.vertical_velocity_sigma_mps,
        latency_s=spec.latency_ms / 1000.0,
        common_mode_fraction=spec.common_mode_fraction,
    )


def link_params(spec: NetworkSpec | None) -> LinkParams:
    """The statistics of every directed link of ``environment.network``; None (no network
    section) is the instant, lossless link :meth:`LinkParams.ideal` (no latency, no jitter, no
    loss, Bernoulli so no burst state), over which the runs without a network carry exact states.
    ``extrapolate``, ``max_age_s`` and ``message`` are not link parameters: the receiver and the
    codec read them from the spec.

    =========================  =========================  =====================================
    scenario                   LinkParams                 conversion
    =========================  =========================  =====================================
    ``latency_ms``             ``latency_ms``             ms, as is
    ``jitter_ms``              ``jitter_ms``              ms, as is
    ``jitter``                 ``jitter_dist``            name only
    ``loss``                   ``loss``                   probability, as is
    ``burst``                  ``burst``                  packets, as is (null: Bernoulli)
    ``range_m``                ``range_m``                m, as is
    ``pdr_range_m``            ``pdr_range_m``            m, as is
    ``path_loss_exponent``     ``path_loss_exponent``     as is
    ``shadowing_db``           ``shadowing_db``           dB, as is
    ``reorder``                ``reorder``                as is
    ``duplicate``              ``duplicate``              probability, as is
    ``duplicate_lag_ticks``    ``duplicate_lag_ticks``    physics ticks, as is
    =========================  =========================  =====================================
    """
    if spec is None:
        return LinkParams.ideal()
    return LinkParams(
        latency_ms=spec.latency_ms,
        jitter_ms=spec.jitter_ms,
        jitter_dist=spec.jitter,
        loss=spec.loss,
        burst=spec.burst,
        range_m=spec.range_m,
        pdr_range_m=spec.pdr_range_m,
        path_loss_exponent=spec.path_loss_exponent,
        shadowing_db=spec.shadowing_db,
        reorder=spec.reorder,
        duplicate=spec.duplicate,
        duplicate_lag_ticks=spec.duplicate_lag_ticks,
    )


def airspeed_params(spec: AirspeedSpec) -> AirspeedParams:
    """The pitot error model of ``environment.airspeed``.

    ===================  ==========================  ==========
    scenario             AirspeedParams              conversion
    ===================  ==========================  ==========
    ``sigma_pa``         ``diff_pressure_sigma_pa``  Pa, as is
    ``offset_sigma_pa``  ``offset_sigma_pa``         Pa, as is
    ===================  ==========================  ==========
    """
    return AirspeedParams(
        diff_pressure_sigma_pa=spec.sigma_pa, offset_sigma_pa=spec.offset_sigma_pa
    )


def shear(spec: ShearSpec | None) -> Shear | None:
    """The vertical wind profile of ``environment.wind.shear`` (None: no shear, None).

    ======================  ======================  ==========
    scenario                Shear                   conversion
    ======================  ======================  ==========
    ``kind``                ``kind``                as is
    ``reference_height_m``  ``reference_height_m``  m, as is
    ``exponent``            ``exponent``            as is
    ``roughness_m``         ``roughness_m``         m, as is
    ======================  ======================  ==========
    """
    if spec is None:
        return None
    return Shear(spec.kind, spec.reference_height_m, spec.exponent, spec.roughness_m)


def fbwa_params(spec: BaseModel) -> FBWAParams:
    """The FBWA parameters of ``autopilot.params`` (a
    :data:`testbed.scenario.FBWAParamsSpec`): the same ArduPlane names and units on both sides
    (``ROLL_LIMIT_DEG`` deg, ``RC_*_US`` us, ``THR_*`` %, ``SCALING_SPEED`` and ``AIRSPEED_*``
    m/s, ``*_TCONST`` s, ``*_RMAX`` deg/s, ``*_FLTT`` / ``*_FLTD`` Hz, gains as ArduPlane's),
    every value as is."""
    return FBWAParams(**spec.model_dump())


def tecs_params(spec: BaseModel) -> TECSParams:
    """The TECS parameters of ``tecs`` (a :data:`testbed.scenario.TECSParamsSpec`): the same
    ArduPlane names and units on both sides (docs/tecs.md section 2), every value as is."""
    return TECSParams(**spec.model_dump())
