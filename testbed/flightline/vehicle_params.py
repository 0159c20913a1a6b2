"""The parameters a served vehicle answers for (PARAM_REQUEST_LIST / _READ / PARAM_SET).

Three kinds, all sent as MAV_PARAM_TYPE_REAL32 (ArduPilot sends its floats so; the integer ones
here are small enough to be exact in a float32):

- the FBWA's own parameters, :class:`~testbed.autopilot.fbwa.FBWAParams` (4.5+ ArduPlane names,
  arduplane_facts.md 1.4 and 2): settable, and a set reaches that vehicle's running FBWA;
- RC input calibration RC1..RC3 MIN/TRIM/MAX: read-only, the model has one range for every
  channel (FBWAParams.RC_MIN_US / RC_TRIM_US / RC_MAX_US, the SITL parameter file's values,
  arduplane_facts.md 1.1), so a per-channel set could not be honoured; except RC3_TRIM, which
  the FBWA does not use (its throttle maps MIN..MAX) and which here is only where the throttle
  stick rests when no override is in force: settable, default RCx_TRIM's firmware default
  1500 us (arduplane_facts.md 1.1; SITL's parameter file sets 1000, motor off: set it so for a
  glide);
- the vehicle's own: RC_OVERRIDE_TIME (s, default 3.0, arduplane_facts.md 5.2: < 0 never
  expires, 0 disables overrides, range up to 120), SYSID_MYGCS (the only system id whose RC
  overrides are accepted, default 255, arduplane_facts.md 5.2; settable), SYSID_THISMAV
  (read-only: the served vehicle's id is fixed by the server).

A value is checked before it is taken (finite, within the range below, and the FBWA's pairs in
order, as scenario validation checks them); a rejected set is answered, as ArduPilot does, with
the PARAM_VALUE of the value still in force.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from testbed.autopilot.fbwa import FBWAParams

RC_OVERRIDE_TIME_DEFAULT_S = 3.0  # ArduPilot's RC_OVERRIDE_TIME default (arduplane_facts 5.2)
GCS_SYSID_DEFAULT = 255  # SYSID_MYGCS default (arduplane_facts 5.2)

_RC_FIELDS = {"MIN": "RC_MIN_US", "TRIM": "RC_TRIM_US", "MAX": "RC_MAX_US"}
RC_CHANNELS = (1, 2, 3)  # roll, pitch, throttle (ArduPlane's default RC map)
READ_ONLY = frozenset(
    {f"RC{ch}_{k}" for ch in RC_CHANNELS for k in _RC_FIELDS} - {"RC3_TRIM"} | {"SYSID_THISMAV"}
)
FBWA_NAMES = tuple(n for n in FBWAParams.names() if n not in _RC_FIELDS.values())
"""The FBWA parameters served under their own names (the RC range is served as RCn_*)."""

# Accepted ranges (closed unless said): what the model can fly with. Angles in deg, speeds in
# m/s, filter corners in Hz, time constants in s.
_POSITIVE = 1e-6
RANGES: dict[str, tuple[float, float]] = {
    "ROLL_LIMIT_DEG": (_POSITIVE, 90.0),
    "PTCH_LIM_MAX_DEG": (_POSITIVE, 90.0),
    "PTCH_LIM_MIN_DEG": (-90.0, -_POSITIVE),
    "THR_MIN": (0.0, 100.0),
    "THR_MAX": (0.0, 100.0),
    "SCALING_SPEED": (_POSITIVE, 100.0),
    "AIRSPEED_MIN": (_POSITIVE, 100.0),
    "AIRSPEED_MAX": (_POSITIVE, 100.0),
    "RLL2SRV_TCONST": (0.05, 10.0),  # the FBWA floors the time constants at 0.05 s
    "PTCH2SRV_TCONST": (0.05, 10.0),
    "RLL2SRV_RMAX": (0.0, 1000.0),
    "PTCH2SRV_RLL": (0.0, 5.0),
    "RC_OVERRIDE_TIME": (-1.0, 120.0),
    "SYSID_MYGCS": (1.0, 255.0),
}
_GAIN_RANGE = (0.0, 100.0)  # P, I, D, FF, IMAX
_FILTER_RANGE = (_POSITIVE, 1000.0)  # FLTT, FLTD (Hz)
_ORDERED = (("PTCH_LIM_MIN_DEG", "PTCH_LIM_MAX_DEG"), ("AIRSPEED_MIN", "AIRSPEED_MAX"),
            ("THR_MIN", "THR_MAX"))  # fmt: skip


def value_range(name: str) -> tuple[float, float]:
    """The accepted (low, high) of a settable parameter."""
    if name in RANGES:
        return RANGES[name]
    if name.endswith(("_FLTT", "_FLTD")):
        return _FILTER_RANGE
    return _GAIN_RANGE


@dataclass
class VehicleParams:
    """One vehicle's parameters: its FBWA's, its RC override settings and its ids."""

    fbwa: FBWAParams
    system_id: int
    gcs_sysid: int = GCS_SYSID_DEFAULT
    rc_override_time_s: float = RC_OVERRIDE_TIME_DEFAULT_S
    throttle_trim_us: float | None = None
    """RC3_TRIM (us); None: the FBWA's RC_TRIM_US."""

    def __post_init__(self) -> None:
        if self.throttle_trim_us is None:
            self.throttle_trim_us = float(self.fbwa.RC_TRIM_US)

    def names(self) -> list[str]:
        """Every parameter, in the order PARAM_REQUEST_LIST sends them (its index order)."""
        rc = [f"RC{ch}_{k}" for ch in RC_CHANNELS for k in _RC_FIELDS]
        return [*FBWA_NAMES, *rc, "RC_OVERRIDE_TIME", "SYSID_MYGCS", "SYSID_THISMAV"]

    def get(self, name: str) -> float | None:
        """The value of ``name``, None for a parameter this vehicle does not have."""
        if name in FBWA_NAMES:
            return float(getattr(self.fbwa, name))
        if name == "RC3_TRIM":
            return float(self.throttle_trim_us)
        if name.startswith("RC") and name[2:3].isdigit() and name[3:4] == "_":
            ch, kind = int(name[2]), name[4:]
            if ch in RC_CHANNELS and kind in _RC_FIELDS:
                return float(getattr(self.fbwa, _RC_FIELDS[kind]))
            return None
        return {
            "RC_OVERRIDE_TIME": self.rc_override_time_s,
            "SYSID_MYGCS": float(self.gcs_sysid),
            "SYSID_THISMAV": float(self.system_id),
        }.get(name)

    def set(self, name: str, value: float) -> str | None:
        """Take ``value`` for ``name``; None when taken, else why not (nothing changed)."""
        if self.get(name) is None:
            return f"no parameter {name}"
        if name in READ_ONLY:
            return f"{name} is read-only in this model"
        if not math.isfinite(value):
            return f"{name}: {value} is not finite"
        lo, hi = value_range(name)
        if name == "RC3_TRIM":
            lo, hi = self.fbwa.RC_MIN_US, self.fbwa.RC_MAX_US
        if not lo <= value <= hi:
            return f"{name}: {value:g} outside [{lo:g}, {hi:g}]"
        if name == "SYSID_MYGCS":
            if value != round(value):
                return f"{name}: {value:g} is not a whole system id"
            self.gcs_sysid = int(value)
            return None
        if name == "RC_OVERRIDE_TIME":
            self.rc_override_time_s = float(value)
            return None
        if name == "RC3_TRIM":
            self.throttle_trim_us = float(value)
            return None
        new = dataclasses.replace(self.fbwa, **{name: float(value)})
        for lo_name, hi_name in _ORDERED:
            a, b = getattr(new, lo_name), getattr(new, hi_name)
            if (a >= b) if lo_name != "THR_MIN" else (a > b):
                return f"{name}: {lo_name} ({a:g}) must stay below {hi_name} ({b:g})"
        self.fbwa = new
        return None
