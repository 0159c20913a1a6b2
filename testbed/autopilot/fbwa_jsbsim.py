"""The FBWA autopilot of :mod:`.fbwa` as a JSBSim system: the same discrete controller, written
as JSBSim flight-control components that run inside the FDM's own step.

Why: at 60 Hz the Python FBWA (and the 60 Hz state publishing it needs) cost more than JSBSim
itself for small formations; inside the FDM the loop is C++ and Python only writes three PWM
values per aircraft when a new RC_CHANNELS_OVERRIDE frame arrives (issue 8: "run the inner loop
where it is cheapest"). The Python :class:`~.fbwa.FBWA` stays the reference; tests fly both and
compare.

The system is one channel executed every ``execrate`` physics frames (``physics_hz /
autopilot_hz``) while ``fcs/fbwa/engaged`` is 1. Each update is exactly :meth:`.fbwa.FBWA.step`:
PWM -> attitude targets (1.3), speed scaler (2.3), angle loop with turn coordination (2.2), rate
loop with the low-passed target, P, I (IMAX clamp; frozen at full surface unless shrinking, and
below AIRSPEED_MIN), filtered D and FF (2.1); throttle passed through. Internal states are
properties of their own components (a component reading its own output sees the value of the
previous update). It writes ``fcs/aileron-cmd-norm``, ``fcs/elevator-cmd-norm`` and
``fcs/throttle-cmd-norm``, the aircraft interface of aircraft/README.md, before the airframe's
own flight-control channels read them (the system is placed ahead of ``<flight_control>``).

Timing against the Python block: JSBSim's channel reads the state at the start of the frame (the
state the loop publishes before that frame) just as the Python block does, but a channel runs
for the first time one frame after it is engaged, so the updates fall on odd physics ticks
(1/120 s later than the Python block's for the default rates).

Properties (inputs: :class:`~.fbwa_block.RcInputBlock` decodes the frames to ``rc.pwm``, which
the fleet writes here): ``fcs/fbwa/engaged``, ``fcs/fbwa/roll-pwm``, ``fcs/fbwa/pitch-pwm``,
``fcs/fbwa/throttle-pwm`` (us). Outputs besides
the commands: ``fcs/fbwa/roll-target-rad``, ``fcs/fbwa/pitch-target-rad``.
"""

from __future__ import annotations

import math

from testbed.autopilot.fbwa import GRAVITY_MSS, FBWAParams
from testbed.units import DEG, FT

PREFIX = "fcs/fbwa/"
ENGAGED = PREFIX + "engaged"
PWM = (PREFIX + "roll-pwm", PREFIX + "pitch-pwm", PREFIX + "throttle-pwm")
TARGETS = (PREFIX + "roll-target-rad", PREFIX + "pitch-target-rad")


# -- a small builder for JSBSim <function> expressions -------------------------------------------


def _v(x: float) -> str:
    return f"<v>{float(x)!r}</v>"


def _p(name: str) -> str:
    return f"<p>{PREFIX}{name}</p>" if "/" not in name else f"<p>{name}</p>"


def _op(tag: str, *args: str) -> str:
    return f"<{tag}>{''.join(args)}</{tag}>"


def _sum(*a: str) -> str:
    return _op("sum", *a)


def _diff(a: str, b: str) -> str:
    return _op("difference", a, b)


def _prod(*a: str) -> str:
    return _op("product", *a)


def _quot(a: str, b: str) -> str:
    return _op("quotient", a, b)


def _if(cond: str, then: str, other: str) -> str:
    return _op("ifthen", cond, then, other)


def _clamp(x: str, lo: float, hi: float) -> str:
    return _op("min", _op("max", x, _v(lo)), _v(hi))


def _component(name: str, expression: str, *outputs: str) -> str:
    out = "".join(f"<output>{o if '/' in o else PREFIX + o}</output>" for o in outputs or (name,))
    return (
        f'      <fcs_function name="fbwa_{name.replace("-", "_")}">\n'
        f"        <function>{expression}</function>\n        {out}\n      </fcs_function>\n"
    )


def _norm_input(pwm: str, p: FBWAParams) -> str:
    """RC_Channel::norm_input of :func:`.fbwa.norm_input`."""
    lo, trim, hi = p.RC_MIN_US, p.RC_TRIM_US, p.RC_MAX_US
    centred = _diff(_p(pwm), _v(trim))
    return _clamp(
        _if(
            _op("lt", _p(pwm), _v(trim)),
            _quot(centred, _v(trim - lo)),
            _quot(centred, _v(hi - trim)),
        ),
        -1.0,
        1.0,
    )


def _rate_loop(axis: str, prefix: str, dt: float, p: FBWAParams, freeze: str) -> list[str]:
    """The components of one :class:`.fbwa._RateLoop` update; ``axis`` is 'roll' or 'pitch',
    reading ``{axis}-rate-dem-dps`` and the body rate ``{axis}-gyro``; output ``{axis}-out-deg``
    (degrees of the notional +-45 deg travel, clamped)."""
    g = {k: getattr(p, f"{prefix}_{k}") for k in ("P", "I", "D", "FF", "IMAX", "FLTT", "FLTD")}
    a_t = dt / (dt + 1.0 / (2 * math.pi * g["FLTT"]))
    a_d = dt / (dt + 1.0 / (2 * math.pi * g["FLTD"]))
    gyro = {"roll": "velocities/p-rad_sec", "pitch": "velocities/q-rad_sec"}[axis]
    x = f"{axis}-"
    started = _op("gt", _p("started"), _v(0.5))
    T = _prod(_p("scaler-sq"), _quot(_p(x + "rate-dem-dps"), _v(DEG)))
    target = _if(started, _sum(_p(x + "tgt"), _prod(_v(a_t), _diff(T, _p(x + "tgt")))), T)
    err = _diff(_p(x + "tgt"), _prod(_p("scaler-sq"), _p(gyro)))
    raw = _quot(_diff(_p(x + "err"), _p(x + "err-prev")), _v(dt))
    deriv = _if(
        started, _sum(_p(x + "deriv"), _prod(_v(a_d), _diff(raw, _p(x + "deriv")))), _p(x + "deriv")
    )
    new_i = _clamp(
        _sum(_p(x + "integ"), _prod(_v(g["I"]), _p(x + "err"), _v(dt))), -g["IMAX"], g["IMAX"]
    )
    limited = _op("ge", _op("abs", _p(x + "out-deg")), _v(45.0))
    shrink = _op("lt", _op("abs", _p(x + "new-i")), _op("abs", _p(x + "integ")))
    hold = _op("or", freeze, _op("and", limited, _op("not", shrink)))
    integ = _if(hold, _p(x + "integ"), _p(x + "new-i"))
    ff = _prod(_v(g["FF"]), _quot(_p(x + "tgt"), _p("scaler")))
    out = _prod(
        _sum(
            ff,
            _prod(_v(g["P"]), _p(x + "err")),
            _p(x + "integ"),
            _prod(_v(g["D"]), _p(x + "deriv")),
        ),
        _v(DEG),
    )
    return [
        _component(x + "tgt", target),
        _component(x + "err-prev", _p(x + "err")),  # before err is updated: the last error
        _component(x + "err", err),
        _component(x + "deriv", deriv),
        _component(x + "new-i", new_i),
        _component(x + "integ", integ),  # reads out-deg of the last update (AC_PID's limit)
        _component(x + "out-deg", _clamp(out, -45.0, 45.0)),
    ]


def fbwa_system_xml(
    params: FBWAParams | None = None, physics_hz: float = 120.0, rate_hz: float = 60.0
) -> str:
    """The ``<system>`` element of the FBWA autopilot, to be placed before the aircraft's
    ``<flight_control>``. ``rate_hz`` must divide ``physics_hz`` (checked by the scenario)."""
    p = params or FBWAParams()
    execrate = round(physics_hz / rate_hz)
    dt = 1.0 / rate_hz
    v_min = max(p.AIRSPEED_MIN, 5.0)
    s_min = min(0.5, p.SCALING_SPEED / (2 * p.AIRSPEED_MAX))
    s_max = max(2.0, p.SCALING_SPEED / (0.7 * v_min))
    airspeed = _p("airspeed-mps")
    phi, theta = _p("attitude/phi-rad"), _p("attitude/theta-rad")
    roll_rate = _quot(
        _prod(_diff(_p("roll-target-rad"), phi), _v(DEG)), _v(max(p.RLL2SRV_TCONST, 0.05))
    )
    if p.RLL2SRV_RMAX > 0:
        roll_rate = _clamp(roll_rate, -p.RLL2SRV_RMAX, p.RLL2SRV_RMAX)
    u_p = _p("pitch-norm")
    pitch_target = _if(
        _op("gt", u_p, _v(0.0)),
        _prod(u_p, _v(p.PTCH_LIM_MAX_DEG)),
        _prod(_v(-1.0), u_p, _v(p.PTCH_LIM_MIN_DEG)),
    )
    phi_c = _clamp(phi, math.radians(-80), math.radians(80))
    v_turn = _op("max", airspeed, _v(max(p.AIRSPEED_MIN, 1.0)))
    turn = _prod(
        _v(p.PTCH2SRV_RLL),
        _op(
            "abs",
            _prod(
                _quot(
                    _prod(_v(GRAVITY_MSS), _op("cos", theta), _op("tan", phi_c), _op("sin", phi_c)),
                    v_turn,
                ),
                _v(DEG),
            ),
        ),
    )
    turn = _if(_op("gt", _op("abs", theta), _v(math.radians(70))), _v(0.0), turn)
    pitch_rate = _sum(
        _quot(
            _prod(_diff(_p("pitch-target-rad"), theta), _v(DEG)), _v(max(p.PTCH2SRV_TCONST, 0.05))
        ),
        turn,
    )
    thr = _quot(
        _diff(_clamp(_p("throttle-pwm"), p.RC_MIN_US, p.RC_MAX_US), _v(p.RC_MIN_US)),
        _v(p.RC_MAX_US - p.RC_MIN_US),
    )
    components = [
        _component("airspeed-mps", _prod(_p("velocities/vt-fps"), _v(FT))),
        _component(
            "scaler",
            _clamp(
                _if(_op("gt", airspeed, _v(1e-3)), _quot(_v(p.SCALING_SPEED), airspeed), _v(s_max)),
                s_min,
                s_max,
            ),
        ),
        _component("scaler-sq", _prod(_p("scaler"), _p("scaler"))),
        _component(
            "roll-target-rad",
            _quot(_prod(_norm_input("roll-pwm", p), _v(p.ROLL_LIMIT_DEG)), _v(DEG)),
        ),
        _component("pitch-norm", _norm_input("pitch-pwm", p)),
        _component("pitch-target-rad", _quot(pitch_target, _v(DEG))),
        _component("roll-rate-dem-dps", roll_rate),
        _component("pitch-rate-dem-dps", pitch_rate),
        *_rate_loop("roll", "RLL_RATE", dt, p, _op("le", airspeed, _v(p.AIRSPEED_MIN))),
        *_rate_loop("pitch", "PTCH_RATE", dt, p, _op("le", airspeed, _v(0.5 * p.AIRSPEED_MIN))),
        _component("aileron", _quot(_p("roll-out-deg"), _v(45.0)), "fcs/aileron-cmd-norm"),
        _component("elevator", _quot(_p("pitch-out-deg"), _v(-45.0)), "fcs/elevator-cmd-norm"),
        _component(
            "throttle", _clamp(thr, p.THR_MIN / 100.0, p.THR_MAX / 100.0), "fcs/throttle-cmd-norm"
        ),
        _component("started", _v(1.0)),
    ]
    inputs = {
        "engaged": 0.0,
        "roll-pwm": p.RC_TRIM_US,
        "pitch-pwm": p.RC_TRIM_US,
        "throttle-pwm": p.RC_MIN_US,
    }
    states = (
        "started",
        "roll-tgt",
        "roll-err",
        "roll-deriv",
        "roll-integ",
        "roll-out-deg",
        "pitch-tgt",
        "pitch-err",
        "pitch-deriv",
        "pitch-integ",
        "pitch-out-deg",
    )
    declared = "".join(
        f'  <property value="{value!r}">{PREFIX}{name}</property>\n'
        for name, value in (*inputs.items(), *((s, 0.0) for s in states))
    )
    return (
        '<system name="testbed FBWA">\n'
        + declared
        + f'  <channel name="FBWA" execrate="{execrate}" execute="{ENGAGED}">\n'
        + "".join(components)
        + "  </channel>\n</system>\n"
    )
