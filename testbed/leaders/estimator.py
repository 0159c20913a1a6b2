"""What followers make of a leader's broadcast: q_g, q_g_dot as received, and q_g_ddot, R_g,
R_g_dot, R_g_ddot by filtered differentiation (Sec. VI: R_g from the leader's velocity, phi_g = 0).

Every sample period T the estimator takes the leader's position and velocity (E, NED; m, m/s).
R_g has its first column along the velocity, zero roll (yaw then pitch). Derivatives are
backward-Euler differences through first-order low-pass filters of time constant ``tau_s``:
q_g_ddot from q_g_dot, R_g_dot from R_g, R_g_ddot from the filtered R_g_dot. The filters trade
noise for lag; the first samples (no history yet) give zero derivatives.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed.arrays import use_kernels
from testbed.so_m import velocity_frames

Array = NDArray[np.float64]


class LeaderEstimator:
    """Filtered differentiation of the leader's state, one sample every ``period_s``.

    :meth:`update` runs as a one-row :class:`LeaderEstimatorBank` (its compiled kernel, the
    same bits) unless ``kernels="numpy"`` (default: :data:`testbed.arrays.KERNELS`);
    :meth:`update_reference` is the numpy reference. One estimator takes one of the two paths
    throughout."""

    def __init__(self, period_s: float, tau_s: float = 0.3, kernels: str | None = None) -> None:
        self._bank = (
            LeaderEstimatorBank(1, period_s, tau_s, kernels) if use_kernels(kernels) else None
        )
        self.T = float(period_s)
        self.tau = float(tau_s)
        self.a = self.T / (self.T + tau_s)  # backward-Euler first-order low-pass
        self._dt = np.empty(1)  # the time since the previous sample, handed to the bank
        self._v = None
        self._R = None
        self._R_dot_raw = None
        self.q_g_ddot = np.zeros(3)
        self.R_g_dot = np.zeros((3, 3))
        self.R_g_ddot = np.zeros((3, 3))

    def update(
        self, q_g: Array, q_g_dot: Array, dt: float | None = None
    ) -> tuple[Array, Array, Array, Array, Array, Array]:
        """Take a sample; return (q_g, q_g_dot, q_g_ddot, R_g, R_g_dot, R_g_ddot).

        ``dt`` (s) is the time since the previous sample when it is not the nominal period (a
        lossy link delivers irregularly); the differences and the filter gain use it.
        """
        bank = self._bank
        if bank is None:
            return self.update_reference(q_g, q_g_dot, dt)
        d = self.T if dt is None else float(dt)  # the nominal period where none is given
        dts = self._dt
        dts[0] = d  # (an input of the update only: the bank keeps no reference to it)
        bank.update(_ROW_0, np.asarray(q_g, dtype=float)[None],
                    np.asarray(q_g_dot, dtype=float)[None], dts)  # fmt: skip
        out = (bank.q_g[0].copy(), bank.q_g_dot[0].copy(), bank.q_g_ddot[0].copy(),
               bank.R_g[0].copy(), bank.R_g_dot[0].copy(), bank.R_g_ddot[0].copy())  # fmt: skip
        self._v, self._R = out[1], out[3]
        self.q_g_ddot, self.R_g_dot, self.R_g_ddot = out[2], out[4], out[5]
        return out

    def update_reference(
        self, q_g: Array, q_g_dot: Array, dt: float | None = None
    ) -> tuple[Array, Array, Array, Array, Array, Array]:
        """:meth:`update` in numpy (the reference)."""
        T, a = self.T, self.a
        if dt is not None and dt != self.T:
            T, a = float(dt), float(dt) / (float(dt) + self.tau)
        R = velocity_frames(np.asarray(q_g_dot, dtype=float)[None])[0]
        if self._v is not None:
            acc = (q_g_dot - self._v) / T
            self.q_g_ddot = self.q_g_ddot + a * (acc - self.q_g_ddot)
            R_dot = (R - self._R) / T
            previous = self.R_g_dot.copy()
            self.R_g_dot = self.R_g_dot + a * (R_dot - self.R_g_dot)
            if self._R_dot_raw is not None:
                R_ddot = (self.R_g_dot - previous) / T
                self.R_g_ddot = self.R_g_ddot + a * (R_ddot - self.R_g_ddot)
            self._R_dot_raw = R_dot
        self._v = np.array(q_g_dot, dtype=float)
        self._R = R
        return (np.array(q_g, dtype=float), self._v.copy(), self.q_g_ddot.copy(), R,
                self.R_g_dot.copy(), self.R_g_ddot.copy())  # fmt: skip


_ROW_0 = np.zeros(1, dtype=np.int64)
"""The one row of a :class:`LeaderEstimator`'s bank."""


class FdmLeaderSignals:
    """The leader's signals straight from its FDM (the ``signals: truth`` option), for comparison
    with :class:`LeaderEstimator`: q_g, q_g_dot and q_g_ddot as the FDM has them; R_g from the
    velocity (phi_g = 0); R_g_dot exactly, as the derivative of R_g(v) along the true
    acceleration (central difference in v with a step of ``eps_s`` seconds of acceleration, error
    O(eps^2)); R_g_ddot as the backward difference of consecutive R_g_dot over the sample period,
    since the FDM gives no jerk (the one lagged signal, by T/2).
    """

    def __init__(self, period_s: float, eps_s: float = 1e-4) -> None:
        self.T = float(period_s)
        self.eps = float(eps_s)
        self._R_dot: Array | None = None

    def update(
        self, q_g: Array, q_g_dot: Array, q_g_ddot: Array
    ) -> tuple[Array, Array, Array, Array, Array, Array]:
        """Take a sample (E, NED; m, m/s, m/s^2); return the six signals."""
        v = np.asarray(q_g_dot, dtype=float)
        a = np.asarray(q_g_ddot, dtype=float)
        frames = velocity_frames(np.stack([v, v + self.eps * a, v - self.eps * a]))
        R_dot = (frames[1] - frames[2]) / (2 * self.eps)
        R_ddot = np.zeros((3, 3)) if self._R_dot is None else (R_dot - self._R_dot) / self.T
        self._R_dot = R_dot
        return (np.array(q_g, dtype=float), v.copy(), a.copy(), frames[0], R_dot, R_ddot)


class LeaderEstimatorBank:
    """n independent :class:`LeaderEstimator` (one per follower, each fed the leader packets it
    received) evaluated together: the same arithmetic, row by row, so row i equals what a
    single estimator fed the same samples gives, bit for bit.

    :meth:`update` runs in a compiled kernel (:func:`testbed.loop_kernels.bank_update_kernel`,
    the same bits) unless ``kernels="numpy"`` (default: :data:`testbed.arrays.KERNELS`);
    :meth:`update_reference` is the numpy reference."""

    def __init__(self, n: int, period_s: float, tau_s: float = 0.3, kernels: str | None = None):
        self.n = n
        self.kernel = use_kernels(kernels)
        self._kernel = None  # the compiled update
        if self.kernel:  # loaded (or compiled, once) now: not inside the first control period
            from testbed.loop_kernels import bank_update_kernel  # numba: imported here

            self._kernel = bank_update_kernel
        self.T = float(period_s)
        self.tau = float(tau_s)
        self.a = self.T / (self.T + tau_s)
        self.seen = np.zeros(n, dtype=np.int64)  # samples taken per row
        self._v = np.zeros((n, 3))
        self._R = np.zeros((n, 3, 3))
        self.q_g = np.zeros((n, 3))
        self.q_g_dot = np.zeros((n, 3))
        self.R_g = np.zeros((n, 3, 3))
        self.q_g_ddot = np.zeros((n, 3))
        self.R_g_dot = np.zeros((n, 3, 3))
        self.R_g_ddot = np.zeros((n, 3, 3))

    def state(self) -> tuple[Array, ...]:
        """The arrays the kernels advance in place, in their order: seen, _v, _R, q_g, q_g_dot,
        R_g, q_g_ddot, R_g_dot, R_g_ddot."""
        return (self.seen, self._v, self._R, self.q_g, self.q_g_dot, self.R_g, self.q_g_ddot,
                self.R_g_dot, self.R_g_ddot)  # fmt: skip

    def update(self, rows: NDArray[np.int64], q_g: Array, q_g_dot: Array, dt: Array) -> None:
        """Take one sample for each of ``rows``: positions and velocities (k, 3) in E, and the
        time since that row's previous sample (k,) in s (ignored for a row's first sample)."""
        if len(rows) == 0:
            return
        if self.kernel:
            k = len(rows)
            try:
                status = self._kernel(
                    np.asarray(rows, dtype=np.int64), q_g, q_g_dot, np.asarray(dt, dtype=float),
                    self.T, self.a, self.tau, *self.state(), np.empty((k, 3, 3)),
                )  # fmt: skip
            except TypeError:  # not float64 arrays: the reference converts them
                status = 1
            if status == 0:
                return
        self.update_reference(rows, q_g, q_g_dot, dt)

    def update_reference(
        self, rows: NDArray[np.int64], q_g: Array, q_g_dot: Array, dt: Array
    ) -> None:
        """:meth:`update` in numpy (the reference; also any input the kernel does not take:
        repeated or negative rows, other dtypes)."""
        if len(rows) == 0:
            return
        R = velocity_frames(q_g_dot)
        old = self.seen[rows] >= 1
        if old.any():
            r = rows[old]
            d = dt[old]
            nominal = d == self.T
            T = np.where(nominal, self.T, d)
            a = np.where(nominal, self.a, d / (d + self.tau))
            T1, a1 = T[:, None], a[:, None]
            T2, a2 = T[:, None, None], a[:, None, None]
            acc = (q_g_dot[old] - self._v[r]) / T1
            self.q_g_ddot[r] = self.q_g_ddot[r] + a1 * (acc - self.q_g_ddot[r])
            R_dot = (R[old] - self._R[r]) / T2
            previous = self.R_g_dot[r].copy()
            self.R_g_dot[r] = self.R_g_dot[r] + a2 * (R_dot - self.R_g_dot[r])
            third = self.seen[r] >= 2
            if third.any():
                rr = r[third]
                R_ddot = (self.R_g_dot[rr] - previous[third]) / T2[third]
                self.R_g_ddot[rr] = self.R_g_ddot[rr] + a2[third] * (R_ddot - self.R_g_ddot[rr])
        self._v[rows] = q_g_dot
        self._R[rows] = R
        self.q_g[rows] = q_g
        self.q_g_dot[rows] = q_g_dot
        self.R_g[rows] = R
        self.seen[rows] += 1
