"""The law (6)-(9), (13), (14) as one compiled kernel (numba, nopython): the fast path of
:meth:`~testbed.formation.law.FormationLaw.evaluate`.

:mod:`.law` is the reference. This kernel performs the same floating-point operations in the same
order: sums over an axis run from index 0 up, starting from zero; the consensus sums of (6) and
(8) run over the directed edges in their order, as the sparse product ``gather @`` does;
``sigma**3`` calls ``pow`` as numpy does; no ``fastmath`` (no reassociation, no fused
multiply-add). The results are bit-identical except where numpy's ``einsum`` inner loops fuse a
multiply-add or pair partial sums, which moves a dot product by about an ulp;
``tests/test_law_kernel.py`` holds the two to round-off. ``error_model="numpy"`` gives IEEE
results (inf, NaN) where numpy would warn.

One signature is compiled, with every input a read-only array of any layout (``"A"``: broadcast,
strided and read-only arrays are accepted without copies) and every output a C-contiguous array
the caller allocates, so one machine-code object serves every call. ``cache=True`` stores it next
to this file (``__pycache__``, or numba's user-wide cache where that is not writable): only the
first process after an install or an edit of this file compiles (about 5 s on an idle core);
later ones load it (about 50 ms, plus numba's import and set-up, about 0.9 s), once per process.

A run too short for that to pay runs the same function interpreted (``TESTBED_KERNELS``, see
:mod:`testbed.arrays`), with the same bits, and never imports numba. ``sd * sd`` is spelled out
for that: numba computes ``sd**2`` as that product, CPython as ``pow(sd, 2.0)``.

This module imports no numba: the kernel is loaded (compiled or interpreted) on the first access
of ``evaluate_kernel``, which :mod:`.law` makes on its first kernel evaluation, so ``import
testbed.formation`` (and the command line's start-up) does not.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from testbed.arrays import KernelSet

KERNEL_SET = KernelSet(__name__)
"""This module's kernel (compiled or interpreted on its first access, :mod:`testbed.arrays`)."""

# codes of testbed.arrays.numba_signature: F read-only float64 inputs of any layout, I2 int64,
# O C-contiguous float64 outputs, OB1 boolean
SIGNATURE = (
    "int64",
    # agents: q, q_dot, s, R, v
    "F2", "F2", "F1", "F3", "F2",
    # neighbour data per directed edge: q, q_dot
    "F2", "F2",
    # leader signals per agent: q_g, q_g_dot, q_g_ddot, R_g, R_g_dot, R_g_ddot
    "F2", "F2", "F2", "F3", "F3", "F3",
    # the law's constants: nu1, nu2, per agent (see ``PER_AGENT``), per directed edge
    # (receiver, neighbour) and beta
    "float64", "float64", "F2", "I2", "F2",
    # outputs: zeta, p_d, p_d_dot, b_d, s_d, s_d_dot, u, Omega, outside_limits, a1_violated
    "O2", "O2", "O2", "O2", "O1", "O1", "O1", "O3", "OB1", "OB1",
)  # fmt: skip

#: the columns of the per-agent constants, then alpha (m columns) and d (m columns); ``lo`` and
#: ``hi`` are the limits s_low + margin, s_high - margin that s and s_d are clamped to in (13)
PER_AGENT = ("gamma", "eta", "s_low", "s_high", "f_per_s", "g_per_s", "lo", "hi")

# What the status returned by the kernel means (0: evaluated; k > 0: argument k has a bad shape).
ARGUMENTS = (
    "states.q", "states.q_dot", "states.s", "states.R", "states.v", "nbrs.q", "nbrs.q_dot",
    "leader.q_g", "leader.q_g_dot", "leader.q_g_ddot", "leader.R_g", "leader.R_g_dot",
    "leader.R_g_ddot",
)  # fmt: skip


@KERNEL_SET.kernel(SIGNATURE)
def evaluate_kernel(
    q, q_dot, s, R, v, nq, nq_dot, q_g, q_g_dot, q_g_ddot, R_g, R_g_dot, R_g_ddot,
    nu1, nu2, per_agent, edges, beta,
    zeta, p_d, p_d_dot, b_d, s_d, s_d_dot, u, Omega, outside, a1,
):  # fmt: skip
    """Fill the outputs for all agents; returns 0, or k > 0 when input ``ARGUMENTS[k - 1]`` has
    the wrong shape (nothing is written then). The constants and outputs are the caller's
    (:class:`~testbed.formation.law.FormationLaw` builds them) and are not checked.
    """
    n = per_agent.shape[0]
    m = Omega.shape[1]
    n_e = edges.shape[0]
    gamma = per_agent[:, 0]
    eta = per_agent[:, 1]
    s_low = per_agent[:, 2]
    s_high = per_agent[:, 3]
    f_per_s = per_agent[:, 4]
    g_per_s = per_agent[:, 5]
    lo = per_agent[:, 6]
    hi = per_agent[:, 7]
    alpha = per_agent[:, 8 : 8 + m]
    d = per_agent[:, 8 + m : 8 + 2 * m]
    receiver = edges[:, 0]
    neighbour = edges[:, 1]
    # -- shapes of the per-call inputs (a wrong one would read out of bounds)
    if q.shape[0] != n or q.shape[1] != m:
        return 1
    if q_dot.shape[0] != n or q_dot.shape[1] != m:
        return 2
    if s.shape[0] != n:
        return 3
    if R.shape[0] != n or R.shape[1] != m or R.shape[2] != m:
        return 4
    if v.shape[0] != n or v.shape[1] != m:
        return 5
    if nq.shape[0] != n_e or nq.shape[1] != m:
        return 6
    if nq_dot.shape[0] != n_e or nq_dot.shape[1] != m:
        return 7
    if q_g.shape[0] != n or q_g.shape[1] != m:
        return 8
    if q_g_dot.shape[0] != n or q_g_dot.shape[1] != m:
        return 9
    if q_g_ddot.shape[0] != n or q_g_ddot.shape[1] != m:
        return 10
    if R_g.shape[0] != n or R_g.shape[1] != m or R_g.shape[2] != m:
        return 11
    if R_g_dot.shape[0] != n or R_g_dot.shape[1] != m or R_g_dot.shape[2] != m:
        return 12
    if R_g_ddot.shape[0] != n or R_g_ddot.shape[1] != m or R_g_ddot.shape[2] != m:
        return 13

    x = np.empty(m)
    y = np.empty(m)
    w = np.empty(m)
    rd = np.empty(m)
    rdd = np.empty(m)
    rddd = np.empty(m)

    # -- the consensus sums of (6) and (8), sum_j beta_ij rho(x_ij) and sum_j beta_ij rho'(x_ij)
    # y_ij, gathered into p_d and p_d_dot (from zero, in edge order: ``gather @`` in the reference)
    for i in range(n):
        for a in range(m):
            p_d[i, a] = 0.0
            p_d_dot[i, a] = 0.0
    for e in range(n_e):
        i = receiver[e]
        j = neighbour[e]
        for b in range(m):
            w[b] = d[i, b] - d[j, b]  # d_ij
        for a in range(m):
            acc = 0.0
            acc_dot = 0.0
            for b in range(m):
                acc += R_g[i, a, b] * w[b]
                acc_dot += R_g_dot[i, a, b] * w[b]
            x[a] = (nq[e, a] - q[i, a]) + acc  # q_j - q_i + R_g d_ij
            y[a] = (nq_dot[e, a] - q_dot[i, a]) + acc_dot  # q_j_dot - q_i_dot + R_g_dot d_ij
        xx = 0.0
        for a in range(m):
            xx += x[a] * x[a]
        sig = 1.0 / np.sqrt(nu1 + nu2 * xx)  # (4)
        xy = 0.0
        for a in range(m):
            xy += x[a] * y[a]
        c = nu2 * sig**3.0 * xy
        for a in range(m):
            p_d[i, a] += beta[e, a] * (sig * x[a])
            p_d_dot[i, a] += beta[e, a] * (sig * y[a] - c * x[a])

    for i in range(n):
        # -- (6) and (8): the leader terms and the leader-position feedback alpha_i rho(zeta_i)
        for a in range(m):
            acc = 0.0
            acc_dot = 0.0
            acc_ddot = 0.0
            for b in range(m):
                acc += R_g[i, a, b] * d[i, b]
                acc_dot += R_g_dot[i, a, b] * d[i, b]
                acc_ddot += R_g_ddot[i, a, b] * d[i, b]
            rd[a] = acc
            rdd[a] = acc_dot
            rddd[a] = acc_ddot
        measures = False
        for a in range(m):
            if alpha[i, a] > 0.0:
                measures = True
        if measures:
            for a in range(m):
                x[a] = (q[i, a] - q_g[i, a]) - rd[a]  # zeta_i
                y[a] = (q_dot[i, a] - q_g_dot[i, a]) - rdd[a]  # zeta_i_dot
            xx = 0.0
            for a in range(m):
                xx += x[a] * x[a]
            sig = 1.0 / np.sqrt(nu1 + nu2 * xx)
            xy = 0.0
            for a in range(m):
                xy += x[a] * y[a]
            c = nu2 * sig**3.0 * xy
            for a in range(m):
                zeta[i, a] = x[a]
                pd = (q_g_dot[i, a] + rdd[a]) - alpha[i, a] * (sig * x[a])
                pdd = (q_g_ddot[i, a] + rddd[a]) - alpha[i, a] * (sig * y[a] - c * x[a])
                if n_e > 0:
                    p_d[i, a] = pd + p_d[i, a]
                    p_d_dot[i, a] = pdd + p_d_dot[i, a]
                else:
                    p_d[i, a] = pd
                    p_d_dot[i, a] = pdd
        else:
            for a in range(m):
                zeta[i, a] = np.nan
                pd = q_g_dot[i, a] + rdd[a]
                pdd = q_g_ddot[i, a] + rddd[a]
                if n_e > 0:
                    p_d[i, a] = pd + p_d[i, a]
                    p_d_dot[i, a] = pdd + p_d_dot[i, a]
                else:
                    p_d[i, a] = pd
                    p_d_dot[i, a] = pdd

        # -- (7), (9)
        pp = 0.0
        for a in range(m):
            pp += p_d[i, a] * p_d[i, a]
        sd = np.sqrt(pp)
        pq = 0.0
        for a in range(m):
            pq += p_d[i, a] * p_d_dot[i, a]
        sd_dot = pq / sd
        s_d[i] = sd
        s_d_dot[i] = sd_dot
        si = s[i]
        outside[i] = (si <= s_low[i]) or (si >= s_high[i])
        a1[i] = (sd <= s_low[i]) or (sd >= s_high[i])

        # -- (13) with the barrier (10)-(12), at s and s_d clamped inside S_i (NaN stays NaN)
        s_in = si
        if s_in < lo[i]:
            s_in = lo[i]
        if s_in > hi[i]:
            s_in = hi[i]
        sd_in = sd
        if sd_in < lo[i]:
            sd_in = lo[i]
        if sd_in > hi[i]:
            sd_in = hi[i]
        k_hi = 1.0 / (s_high[i] - s_in)
        k_lo = 1.0 / (s_in - s_low[i])
        err = s_in - sd_in
        h_hi = 1.0 + err * k_hi
        h_lo = 1.0 - err * k_lo
        h = h_hi * h_lo
        dh_dsd = h_hi * k_lo - h_lo * k_hi
        den = h * (1.0 + err * (k_hi - k_lo))
        num = gamma[i] * err * h + (err * dh_dsd - h) * sd_dot
        f = f_per_s[i] * s_in
        u[i] = -(f + num / den) / g_per_s[i]

        # -- (14): Omega = a w^T - w a^T with a = R^T p_d, w = eta s_d v - R^T p_d_dot / s_d^2
        for a in range(m):
            acc = 0.0
            acc_dot = 0.0
            for b in range(m):
                acc += R[i, b, a] * p_d[i, b]
                acc_dot += R[i, b, a] * p_d_dot[i, b]
            x[a] = acc
            y[a] = acc_dot
        es = eta[i] * sd
        sd2 = sd * sd  # numba's sd**2 (CPython's ** is pow(), which may round otherwise)
        for a in range(m):
            w[a] = es * v[i, a] - y[a] / sd2
        for a in range(m):
            for b in range(m):
                Omega[i, a, b] = x[a] * w[b] - x[b] * w[a]
            b_d[i, a] = p_d[i, a] / sd
    return 0


KERNEL_SET.unbind(globals())


def __getattr__(name: str) -> Any:
    """``evaluate_kernel``, compiled or interpreted as :func:`testbed.arrays.kernel_execution`
    says, on its first access (then a module attribute); AttributeError for anything else."""
    return KERNEL_SET.attribute(name)
