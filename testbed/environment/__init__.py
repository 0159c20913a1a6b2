"""The environment the aircraft fly and talk in. SI units, NED frame.

- :mod:`.wind`: steady wind, shear and discrete gusts;
- :mod:`.turbulence`: Dryden turbulence, JSBSim's own per-aircraft model or one coherent frozen
  field shared by the formation;
- :mod:`.sensors`: GNSS receivers, the estimate the controllers use, airspeed sensors;
- :mod:`.network`: MAVLink state broadcasts over lossy, delayed links.

The blocks that put these in the loop are :mod:`testbed.environment.wind_block` and
:mod:`testbed.environment.sensing`.
"""

from testbed.environment.turbulence import (
    JSBSIM_SEVERITY,
    LEVELS,
    CoherentTurbulenceField,
    MilSpecParams,
    configure_jsbsim_dryden,
    disable_jsbsim_dryden,
    jsbsim_milspec_params,
    longitudinal_correlation,
    milspec_low_altitude,
    transverse_correlation,
)
from testbed.environment.wind import Gust1Cos, Shear, WindModel, wind_ned

__all__ = [
    "JSBSIM_SEVERITY",
    "LEVELS",
    "CoherentTurbulenceField",
    "Gust1Cos",
    "MilSpecParams",
    "Shear",
    "WindModel",
    "configure_jsbsim_dryden",
    "disable_jsbsim_dryden",
    "jsbsim_milspec_params",
    "longitudinal_correlation",
    "milspec_low_altitude",
    "transverse_correlation",
    "wind_ned",
]
