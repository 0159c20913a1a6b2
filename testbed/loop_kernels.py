"""Kernels (numba, nopython; or interpreted) for the fixed per-control-period arithmetic of the
loop's blocks outside the formation law: the Sec. VI middle loop, the leader estimator bank, the
GNSS/INS estimate, the neighbour table's snapshot, the turbulence interpolation and a GNSS epoch.

Each kernel is the fast path of a numpy function that stays in its own module as the reference
(``TESTBED_KERNELS=numpy`` in the environment selects the references everywhere, see
:data:`testbed.arrays.KERNELS`), and computes the same outputs with the same floating-point
operations in the same order, so the two agree bit for bit: elementwise IEEE arithmetic is
exact either way, the transcendental functions are the C library's in both (numpy's float64
``sin``, ``cos``, ``arctan2``, ``arcsin``... call libm on this platform: ``tests/
test_loop_kernels.py`` checks that, and the kernels against the references over random inputs),
a sum over three components runs from index 0 up as numpy's ``add.reduce`` does, and numpy's
``maximum``/``minimum`` (NaN first, else the second argument on a tie) are spelled out. There is
no ``fastmath`` (no reassociation, no fused multiply-add) and ``error_model="numpy"`` gives IEEE
results (inf, NaN) where numpy would warn. Nothing here uses einsum or matmul, whose results
(fused multiply-adds in a library-chosen order) the kernels could not reproduce: the callers keep
those in numpy.

Every kernel has one explicit signature: inputs are read-only arrays of any layout (``"A"``:
strided views are accepted without copies), outputs and states are C-contiguous arrays the
caller owns, so one machine-code object serves every call. ``cache=True`` stores them next to
this file (``__pycache__``, or numba's user-wide cache where that is not writable), so only the
first process after an install or an edit of this file compiles them (a few seconds in all).

Each kernel is loaded on its first access as an attribute of this module, ``from
testbed.loop_kernels import ins_kernel`` included (:func:`__getattr__`), not at import: a run
loads only the kernels its blocks use, and :func:`loaded_kernels` says which were. How it is
loaded is the process's choice (:func:`testbed.arrays.kernel_execution`): compiled, from
numba's cache (about 10 ms of CPU a kernel here; the first load of the process also pays
numba's import and its typing and target set-up, about 0.9 s in all, which imports
scipy.linalg for numba's BLAS check), or, in a run too short for that to pay, interpreted: the
function below run by CPython, with the same bits (:mod:`testbed.arrays` says why), and numba
never imported. Then the module attribute is the dispatcher (or the interpreted function)
itself, so a call pays nothing for the laziness. This module imports no numba; the classes that
use a kernel load it when they are built (when a run is assembled, so that no control period
pays the load), so the command line's start-up (``--help``, ``validate``) does not either.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from testbed.arrays import KernelSet

# Signature codes (testbed.arrays.numba_signature): F1-F3 read-only float64 arrays of any layout,
# I1 int64, B1 boolean; O1-O4 C-contiguous float64 outputs, OI1 int64, OB1 boolean.
RAD2DEG = 180.0 / math.pi  # numpy's degrees(x) is x * (180.0 / pi)
TWO_PI = 2.0 * math.pi

KERNEL_SET = KernelSet(__name__)
"""This module's kernels (compiled or interpreted on their first access, :mod:`testbed.arrays`)."""
_KERNELS = KERNEL_SET.declared  # name -> (function, signature)
_kernel = KERNEL_SET.kernel
_helper = KERNEL_SET.helper


@_helper
def _maximum(a, b):
    """numpy's ``maximum`` of two floats: NaN if either is (the first NaN), else the larger,
    the second on a tie (so the sign of a zero is the second's)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a > b else b


@_helper
def _minimum(a, b):
    """numpy's ``minimum`` of two floats (see :func:`_maximum`)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a < b else b


@_helper
def _mod(a, b):
    """numpy's (and Python's) float ``mod``: fmod, moved into the sign of ``b``; a zero result
    takes the sign of ``b``."""
    m = np.fmod(a, b)
    if m != 0.0:
        if (b < 0.0) != (m < 0.0):
            m += b
    else:
        m = math.copysign(0.0, b)
    return m


@_helper
def _pid(e, ff, state, k, i, gains, g):
    """One loop ``i`` of PID ``k`` (:meth:`testbed.autopilot.pid.PID.step`, the same operations
    in the same order). ``state[k]`` rows: integral, deriv, prev_error, and row 3 column 0 is 1
    once a previous error is held; ``gains[g]``: kp, ki, kd, lo, hi, dt, alpha_d."""
    kp, ki, kd = gains[g, 0], gains[g, 1], gains[g, 2]
    lo, hi, dt, alpha_d = gains[g, 3], gains[g, 4], gains[g, 5], gains[g, 6]
    e = e * 1.0
    if state[k, 3, 0] != 0.0:
        raw = (e - state[k, 2, i]) / dt
        state[k, 1, i] = state[k, 1, i] + alpha_d * (raw - state[k, 1, i])
    state[k, 2, i] = e
    base = ff + kp * e + kd * state[k, 1, i]
    command = base + state[k, 0, i]
    pushing_high = (command >= hi) and (ki * e > 0)
    pushing_low = (command <= lo) and (ki * e < 0)
    if not (pushing_high or pushing_low):
        state[k, 0, i] = state[k, 0, i] + ki * e * dt
    return _minimum(_maximum(base + state[k, 0, i], lo), hi)


@_helper
def _pwm_for(v, limit_lo, limit_hi, trim, rc_min, rc_max):
    """:func:`testbed.autopilot.fbwa.pwm_for` of one value."""
    if v >= 0:
        return trim + (rc_max - trim) * v / limit_hi
    return trim - (trim - rc_min) * v / limit_lo


MIDDLE_LOOP_SIGNATURE = (
    "int64",
    # p_d, p_d_dot, s_d, u, velocity, airspeed, phi_hat, theta_hat
    "F2", "F2", "F1", "F1", "F2", "F1", "F1", "F1",
    # PID states (3: pitch, roll, throttle; 4: integral, deriv, prev_error, has_prev; n),
    # gains (3, 7), constants (see MIDDLE_LOOP_CONSTANTS)
    "O3", "F2", "F1",
    # outputs: (roll, pitch, throttle, airspeed demand) (4, n), pwm (n, 3)
    "O2", "O2",
)  # fmt: skip

#: the middle loop's constants, in the kernel's order
MIDDLE_LOOP_CONSTANTS = (
    "G", "TRIM_THROTTLE", "s0", "T1", "TECS_RLL2THR", "AIRSPEED_MIN", "AIRSPEED_MAX",
    "RC_MIN_US", "RC_TRIM_US", "RC_MAX_US", "ROLL_LIMIT_DEG", "PTCH_LIM_MIN_DEG",
    "PTCH_LIM_MAX_DEG",
)  # fmt: skip


@_kernel(MIDDLE_LOOP_SIGNATURE)
def middle_loop_kernel(
    p_d, p_d_dot, s_d, u, velocity, airspeed, phi_hat, theta_hat, state, gains, c, targets, pwm
):  # fmt: skip
    """:meth:`testbed.autopilot.middle_loop.MiddleLoop.step` (the PID states advance in
    ``state``); returns the number of aircraft whose PWM is not finite (0: all are), or -1 when
    an input has the wrong shape (nothing is written then)."""
    n = targets.shape[1]
    if (p_d.shape[0] != n or p_d_dot.shape[0] != n or velocity.shape[0] != n
            or p_d.shape[1] != 3 or p_d_dot.shape[1] != 3 or velocity.shape[1] != 3
            or s_d.shape[0] != n or u.shape[0] != n or airspeed.shape[0] != n
            or phi_hat.shape[0] != n or theta_hat.shape[0] != n):  # fmt: skip
        return -1
    if n == 0:
        return 0
    bad = 0
    G, trim_thr, s0, T1, rll2thr = c[0], c[1], c[2], c[3], c[4]
    v_min, v_max, rc_min, rc_trim, rc_max = c[5], c[6], c[7], c[8], c[9]
    roll_lim, ptch_min, ptch_max = c[10], c[11], c[12]
    for i in range(n):
        vx, vy, vz = velocity[i, 0], velocity[i, 1], velocity[i, 2]
        # course_angles (row_norms: the squares summed from index 0) and theta_d
        s = math.sqrt(vx * vx + vy * vy + vz * vz)
        theta_i = math.asin(_minimum(_maximum(-vz / s, -1.0), 1.0))
        psi_i = math.atan2(vy, vx)
        px, py, pz = p_d[i, 0], p_d[i, 1], p_d[i, 2]
        theta_d = math.asin(_minimum(_maximum(-pz / s_d[i], -1.0), 1.0))
        pitch_cmd = _pid(theta_d - theta_i, theta_d, state, 0, i, gains, 0)
        # CourseLoop.step
        psi_d = math.atan2(py, px)
        rate = (px * p_d_dot[i, 1] - py * p_d_dot[i, 0]) / (px * px + py * py)
        ff_roll = math.atan(rate * s / G) * math.cos(theta_hat[i])
        x = math.pi - (psi_d - psi_i)
        roll_cmd = _pid(math.pi - _mod(x, TWO_PI), ff_roll, state, 1, i, gains, 1)
        # the throttle loop
        u1 = u[i] + airspeed[i] - s
        u2 = _minimum(_maximum(u1, v_min), v_max)
        cp = math.cos(phi_hat[i])
        ff_thr = trim_thr + T1 * (u2 - s0) + rll2thr * (1.0 / (cp * cp) - 1)
        thr_cmd = _pid(u2 - airspeed[i], ff_thr, state, 2, i, gains, 2)
        targets[0, i] = roll_cmd
        targets[1, i] = pitch_cmd
        targets[2, i] = thr_cmd
        targets[3, i] = u2
        # rc_frames: the FBWA's PWM, rounded
        pwm[i, 0] = np.rint(_pwm_for(roll_cmd * RAD2DEG, -roll_lim, roll_lim, rc_trim, rc_min,
                                     rc_max))  # fmt: skip
        pwm[i, 1] = np.rint(_pwm_for(pitch_cmd * RAD2DEG, ptch_min, ptch_max, rc_trim, rc_min,
                                     rc_max))  # fmt: skip
        pwm[i, 2] = np.rint(rc_min + (rc_max - rc_min) * thr_cmd)
        if not (math.isfinite(pwm[i, 0]) and math.isfinite(pwm[i, 1])
                and math.isfinite(pwm[i, 2])):  # fmt: skip
            bad += 1
    for k in range(3):
        state[k, 3, 0] = 1.0
    return bad


# -- velocity frames (testbed.so_m.velocity_frames) --------------------------------------------


@_helper
def _velocity_frame(vx, vy, vz, R, i):
    """Row ``i`` of :func:`testbed.so_m.velocity_frames`: R[i] from one velocity (NED); returns
    the speed (``row_norms``)."""
    psi = math.atan2(vy, vx)
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    theta = math.asin(_minimum(_maximum(-vz / (speed if speed > 0 else 1.0), -1.0), 1.0))
    cp, sp, ct, st = math.cos(psi), math.sin(psi), math.cos(theta), math.sin(theta)
    R[i, 0, 0] = cp * ct
    R[i, 0, 1] = -sp
    R[i, 0, 2] = cp * st
    R[i, 1, 0] = sp * ct
    R[i, 1, 1] = cp
    R[i, 1, 2] = sp * st
    R[i, 2, 0] = -st
    R[i, 2, 1] = 0.0
    R[i, 2, 2] = ct
    return speed


@_kernel(("int64", "F2", "O3", "O1"))
def velocity_frames_kernel(velocity, R, speed):
    """:func:`testbed.so_m.velocity_frames` of (n, 3) velocities into R (n, 3, 3), and their
    norms (``row_norms``) into ``speed`` (n,); returns 0, or 1 for a wrong shape."""
    n = velocity.shape[0]
    if velocity.shape[1] != 3 or R.shape[0] != n or speed.shape[0] != n:
        return 1
    for i in range(n):
        speed[i] = _velocity_frame(velocity[i, 0], velocity[i, 1], velocity[i, 2], R, i)
    return 0


# -- the leader estimator bank (testbed.leaders.estimator.LeaderEstimatorBank) -----------------


@_helper
def _bank_row(i, k, q_g, q_g_dot, d, T_nom, a_nom, tau, seen, v, Rb, bq, bqd, bR, bqdd, bRd,
              bRdd, R):  # fmt: skip
    """One row ``i`` of :meth:`LeaderEstimatorBank.update` from sample ``k`` of the inputs (its
    frame already in ``R[k]``, ``d`` the time since the row's previous sample), the same
    operations in the same order."""
    if seen[i] >= 1:
        if d == T_nom:
            T, a = T_nom, a_nom
        else:
            T, a = d, d / (d + tau)
        for c in range(3):
            acc = (q_g_dot[k, c] - v[i, c]) / T
            bqdd[i, c] = bqdd[i, c] + a * (acc - bqdd[i, c])
        third = seen[i] >= 2
        for r in range(3):
            for c in range(3):
                R_dot = (R[k, r, c] - Rb[i, r, c]) / T
                previous = bRd[i, r, c]
                bRd[i, r, c] = bRd[i, r, c] + a * (R_dot - bRd[i, r, c])
                if third:
                    R_ddot = (bRd[i, r, c] - previous) / T
                    bRdd[i, r, c] = bRdd[i, r, c] + a * (R_ddot - bRdd[i, r, c])
    for c in range(3):
        v[i, c] = q_g_dot[k, c]
        bq[i, c] = q_g[k, c]
        bqd[i, c] = q_g_dot[k, c]
    for r in range(3):
        for c in range(3):
            Rb[i, r, c] = R[k, r, c]
            bR[i, r, c] = R[k, r, c]
    seen[i] += 1


BANK_SIGNATURE = (
    "int64",
    # rows, q_g, q_g_dot, dt, (T, a, tau)
    "I1", "F2", "F2", "F1", "float64", "float64", "float64",
    # the bank's state: seen, _v, _R, q_g, q_g_dot, R_g, q_g_ddot, R_g_dot, R_g_ddot; scratch R
    "OI1", "O2", "O3", "O2", "O2", "O3", "O2", "O3", "O3", "O3",
)  # fmt: skip


@_kernel(BANK_SIGNATURE)
def bank_update_kernel(rows, q_g, q_g_dot, dt, T_nom, a_nom, tau, seen, v, Rb, bq, bqd, bR, bqdd,
                       bRd, bRdd, R):  # fmt: skip
    """:meth:`testbed.leaders.estimator.LeaderEstimatorBank.update` (``R``: (k, 3, 3) scratch
    for the samples' frames); returns 0, 1 for a wrong shape or a row out of range, or 2 (and
    writes nothing) when a row repeats (the caller takes the numpy reference then)."""
    k = rows.shape[0]
    n = seen.shape[0]
    if (q_g.shape[0] != k or q_g_dot.shape[0] != k or dt.shape[0] != k or R.shape[0] != k
            or q_g.shape[1] != 3 or q_g_dot.shape[1] != 3):  # fmt: skip
        return 1
    for j in range(k):
        if rows[j] < 0 or rows[j] >= n:
            return 1
        for jj in range(j):
            if rows[jj] == rows[j]:
                return 2
    for j in range(k):
        _velocity_frame(q_g_dot[j, 0], q_g_dot[j, 1], q_g_dot[j, 2], R, j)
    for j in range(k):
        _bank_row(rows[j], j, q_g, q_g_dot, dt[j], T_nom, a_nom, tau, seen, v, Rb, bq, bqd, bR,
                  bqdd, bRd, bRdd, R)  # fmt: skip
    return 0


LEADER_SIGNATURE = (
    "int64",
    # the table's send times (n,), positions and velocities (n, 3) of the leader column
    "F1", "F2", "F2",
    # the send time of the sample each row used last (n,), t, physics_hz, extrapolate, the age
    # beyond which a row is stale (inf: never)
    "O1", "float64", "float64", "boolean", "float64",
    # the bank (T, a, tau, seen, _v, _R, q_g, q_g_dot, R_g, q_g_ddot, R_g_dot, R_g_ddot)
    "float64", "float64", "float64", "OI1", "O2", "O3", "O2", "O2", "O3", "O2", "O3", "O3",
    # outputs: the snapshot's ages (n,), the age since the last sample used (n,), the signals
    # (q_g, q_g_dot, q_g_ddot) (3, n, 3) and (R_g, R_g_dot, R_g_ddot) (3, n, 3, 3); scratch R
    "O1", "O1", "O3", "O4", "O3",
)  # fmt: skip


@_kernel(LEADER_SIGNATURE)
def leader_kernel(t_send, pos, vel, leader_t, t, physics_hz, extrapolate, stale_after, T_nom,
                  a_nom, tau, seen, v, Rb, bq, bqd, bR, bqdd, bRd, bRdd, snap_age, age, vectors,
                  frames, R):  # fmt: skip
    """The estimator-bank part of ``EnvironmentSensingBlock._leader``: the leader column of the
    neighbour table as its ``snapshot`` gives it, a bank update for every row with a sample
    newer than the one it used last (its spacing rounded to whole ticks), the age of each row's
    estimate, and the six signals (the position dead-reckoned when ``extrapolate``). The
    stale-policy and never-heard replacements are the caller's: returns their flags, 1 when a
    row is stale (a finite age above ``stale_after``), 2 when a row never had a sample (or
    both, 3), 0 when neither; -1 for a wrong shape."""
    n = seen.shape[0]
    if (t_send.shape[0] != n or pos.shape[0] != n or vel.shape[0] != n or leader_t.shape[0] != n
            or snap_age.shape[0] != n or age.shape[0] != n or vectors.shape[1] != n
            or frames.shape[1] != n or R.shape[0] != n):  # fmt: skip
        return -1
    flags = 0
    for i in range(n):
        ts = t_send[i]
        held = math.isfinite(ts)
        snap_age[i] = _maximum(t - ts, 0.0) if held else math.inf
        if held and ts > leader_t[i]:  # a newer sample: one bank update for this row
            gap = ts - leader_t[i]
            d = np.rint(gap * physics_hz) / physics_hz if math.isfinite(gap) else 0.0
            _velocity_frame(vel[i, 0], vel[i, 1], vel[i, 2], R, i)
            _bank_row(i, i, pos, vel, d, T_nom, a_nom, tau, seen, v, Rb, bq, bqd, bR, bqdd, bRd,
                      bRdd, R)  # fmt: skip
            leader_t[i] = ts
        a = _maximum(t - leader_t[i], 0.0)
        age[i] = a
        if math.isfinite(a) and a > stale_after:
            flags |= 1
        if seen[i] == 0:
            flags |= 2
        moving = extrapolate and math.isfinite(a) and a != 0.0
        for c in range(3):
            vectors[0, i, c] = bq[i, c] + bqd[i, c] * a if moving else bq[i, c]
            vectors[1, i, c] = bqd[i, c]
            vectors[2, i, c] = bqdd[i, c]
        for r in range(3):
            for c in range(3):
                frames[0, i, r, c] = bR[i, r, c]
                frames[1, i, r, c] = bRd[i, r, c]
                frames[2, i, r, c] = bRdd[i, r, c]
    return flags


# -- the neighbour table's snapshot (testbed.environment.network.receiver) --------------------

SNAPSHOT_SIGNATURE = (
    "int64",
    # the table: send times (R, S), positions, velocities, euler (R, S, 3), receive times (R, S)
    "F2", "F3", "F3", "F3", "F2",
    # the requested rows (receivers, senders), t_now, extrapolate, max_age_s (inf: none)
    "I1", "I1", "float64", "boolean", "float64",
    # outputs: (position, velocity, euler) (3, K, 3), (t_send, t_receive, age) (3, K), valid (K,)
    "O3", "O2", "OB1",
)  # fmt: skip


@_kernel(SNAPSHOT_SIGNATURE)
def snapshot_kernel(t_send, position, velocity, euler, t_receive, receivers, senders, t_now,
                    extrapolate, max_age_s, vectors, scalars, valid):  # fmt: skip
    """:meth:`testbed.environment.network.receiver.NeighbourTable.snapshot`: returns the number
    of rows that are not valid (>= 0), or -1 when a receiver is out of range, -2 when a sender
    is (nothing is written then), -3 for a wrong shape."""
    k = receivers.shape[0]
    if senders.shape[0] != k or vectors.shape[1] != k or scalars.shape[1] != k:
        return -3
    if valid.shape[0] != k:
        return -3
    n_r, n_s = t_send.shape[0], t_send.shape[1]
    for j in range(k):
        if receivers[j] < 0 or receivers[j] >= n_r:
            return -1
    for j in range(k):
        if senders[j] < 0 or senders[j] >= n_s:
            return -2
    invalid = 0
    for j in range(k):
        r, s = receivers[j], senders[j]
        ts = t_send[r, s]
        held = math.isfinite(ts)
        age = _maximum(t_now - ts, 0.0) if held else math.inf
        for c in range(3):
            p = position[r, s, c]
            v = velocity[r, s, c]
            if extrapolate:
                p = p + v * (age if held else 0.0) if held else np.nan
            vectors[0, j, c] = p
            vectors[1, j, c] = v
            vectors[2, j, c] = euler[r, s, c]
        scalars[0, j] = ts if held else np.nan
        scalars[1, j] = t_receive[r, s]
        scalars[2, j] = age
        valid[j] = held and age <= max_age_s
        if not valid[j]:
            invalid += 1
    return invalid


# -- the GNSS/INS estimate (testbed.environment.sensing.StateSource._ins) ---------------------


@_kernel(("int64", "F2", "F2", "float64", "F1", "B1", "F2", "F2", "O2", "O2"))
def ins_kernel(pos, vel, t, t_fix, valid, err_pos, err_vel, est_pos, est_vel):
    """The INS estimate of ``StateSource.at``: where a node has a fix, its truth plus the fix's
    error (the position error grown by the velocity error times the fix's age); elsewhere the
    truth. Returns 0, or 1 for a wrong shape."""
    n = pos.shape[0]
    if (vel.shape[0] != n or t_fix.shape[0] != n or valid.shape[0] != n
            or err_pos.shape[0] != n or err_vel.shape[0] != n or est_pos.shape[0] != n
            or est_vel.shape[0] != n):  # fmt: skip
        return 1
    for i in range(n):
        if valid[i]:
            age = t - t_fix[i]
            for c in range(3):
                est_pos[i, c] = pos[i, c] + (err_pos[i, c] + err_vel[i, c] * age)
                est_vel[i, c] = vel[i, c] + err_vel[i, c]
        else:
            for c in range(3):
                est_pos[i, c] = pos[i, c]
                est_vel[i, c] = vel[i, c]
    return 0


@_kernel(("int64", "O1", "I1", "F1"))
def scatter_max_kernel(out, index, values):
    """``np.maximum.at(out, index, values)``: returns 0, or 1 for an index out of range."""
    n = out.shape[0]
    if index.shape[0] != values.shape[0]:
        return 1
    for j in range(index.shape[0]):
        if index[j] < 0 or index[j] >= n:
            return 1
    for j in range(index.shape[0]):
        out[index[j]] = _maximum(out[index[j]], values[j])
    return 0


@_kernel(("int64", "F2", "F2", "O1"))
def difference_norms_kernel(a, b, out):
    """``row_norms(a - b)`` of (n, 3) arrays into ``out`` (n,); returns 0, or 1 for a wrong
    shape."""
    n = a.shape[0]
    if b.shape[0] != n or out.shape[0] != n or a.shape[1] != 3 or b.shape[1] != 3:
        return 1
    for i in range(n):
        x, y, z = a[i, 0] - b[i, 0], a[i, 1] - b[i, 1], a[i, 2] - b[i, 2]
        out[i] = math.sqrt(x * x + y * y + z * z)
    return 0


# -- the coherent turbulence field (testbed.environment.turbulence) ----------------------------


@_helper
def _bilinear(field, n, dx, x, y):
    """``CoherentTurbulenceField._components_scalar`` of one component at (x, y)."""
    gx, gy = x / dx, y / dx
    fx0, fy0 = np.floor(gx), np.floor(gy)
    fx, fy = gx - fx0, gy - fy0
    i0, j0 = np.int64(fx0) % n, np.int64(fy0) % n
    i1, j1 = (i0 + 1) % n, (j0 + 1) % n
    return (
        field[i0, j0] * ((1 - fx) * (1 - fy))
        + field[i1, j0] * (fx * (1 - fy))
        + field[i0, j1] * ((1 - fx) * fy)
        + field[i1, j1] * (fx * fy)
    )


TURBULENCE_SIGNATURE = (
    "int64",
    # positions (k, 3) NED, the mean wind's north and east (m/s), t
    "F2", "float64", "float64", "float64",
    # the u, v, w grids (read-only, C-contiguous), their sizes (3,) and spacings (3,); output
    "G2", "G2", "G2", "I1", "F1", "O2",
)  # fmt: skip


@_kernel(TURBULENCE_SIGNATURE)
def turbulence_kernel(p, wind_n, wind_e, t, field_u, field_v, field_w, sizes, spacings, out):
    """``CoherentTurbulenceField.components``: the (u, v, w) gust components at k positions
    (the field frozen in the mean wind: each point's x - W t, bilinear on the periodic grids).
    Returns 0, 1 for a wrong shape, or 2 (nothing written) when a grid coordinate is not finite
    or beyond 2**62 cells (the caller's reference then raises or computes it)."""
    k = p.shape[0]
    if p.shape[1] != 3 or out.shape[0] != k or sizes.shape[0] != 3 or spacings.shape[0] != 3:
        return 1
    for c in range(3):
        if sizes[c] < 1:
            return 1
    shift_n, shift_e = wind_n * t, wind_e * t
    for i in range(k):
        x, y = p[i, 0] - shift_n, p[i, 1] - shift_e
        for c in range(3):
            gx, gy = x / spacings[c], y / spacings[c]
            if not (abs(gx) < 4.0e18 and abs(gy) < 4.0e18):  # also false for NaN
                return 2
    for i in range(k):
        x, y = p[i, 0] - shift_n, p[i, 1] - shift_e
        out[i, 0] = _bilinear(field_u, sizes[0], spacings[0], x, y)
        out[i, 1] = _bilinear(field_v, sizes[1], spacings[1], x, y)
        out[i, 2] = _bilinear(field_w, sizes[2], spacings[2], x, y)
    return 0


# -- a GNSS epoch (testbed.environment.sensors.gps.GpsReceiver.measure) ------------------------

GPS_SIGNATURE = (
    "int64",
    # the agents' unit Gauss-Markov states (n, 3), advanced in place; the epoch's draws (n, 9);
    # the common-mode state (3,) (already advanced); phi, drive, the independent and common
    # weights; the GM, white-position and velocity sigmas (3,) each
    "O2", "F2", "F1", "float64", "float64", "float64", "float64", "F1", "F1", "F1",
    # the true positions and velocities (n, 3); outputs: the fix's positions and velocities
    "F2", "F2", "O2", "O2",
)  # fmt: skip


@_kernel(GPS_SIGNATURE)
def gps_fix_kernel(z, w, z_common, phi, drive, w_ind, w_com, gm_sigma, white_sigma, vel_sigma,
                   pos, vel, fix_pos, fix_vel):  # fmt: skip
    """One epoch of ``GpsReceiver._step_epoch`` (the agents' part) and the fix ``measure``
    takes from it: truth + error, exactly the truth where the error is 0 (``add_error``).
    Returns 0, or 1 for a wrong shape (nothing written)."""
    n = z.shape[0]
    if (z.shape[1] != 3 or w.shape[0] != n or w.shape[1] < 9 or pos.shape[0] != n
            or vel.shape[0] != n or fix_pos.shape[0] != n or fix_vel.shape[0] != n
            or pos.shape[1] != 3 or vel.shape[1] != 3):  # fmt: skip
        return 1
    for i in range(n):
        for c in range(3):
            zi = phi * z[i, c] + drive * w[i, c]
            z[i, c] = zi
            gm = gm_sigma[c] * (w_ind * zi + w_com * z_common[c])
            pos_err = gm + white_sigma[c] * w[i, 3 + c]
            vel_err = vel_sigma[c] * w[i, 6 + c]
            fix_pos[i, c] = pos[i, c] + pos_err if pos_err != 0.0 else pos[i, c]
            fix_vel[i, c] = vel[i, c] + vel_err if vel_err != 0.0 else vel[i, c]
    return 0


KERNEL_SET.unbind(globals())  # only the declarations stay: the kernels come on first access


def __getattr__(name: str) -> Any:
    """The kernel ``name``, compiled (a numba dispatcher of its one signature, loaded from
    numba's cache or compiled) or interpreted, as :func:`testbed.arrays.kernel_execution`
    says, on the first access; then a module attribute like any other (PEP 562: Python calls
    this only for a name the module does not have). AttributeError for anything else."""
    return KERNEL_SET.attribute(name)


def loaded_kernels() -> set[str]:
    """The names of the kernels this process has loaded (or compiled) so far."""
    return KERNEL_SET.loaded()


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(KERNEL_SET.declared))
