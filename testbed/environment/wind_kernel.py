"""Compiled kernel (numba, nopython) of :meth:`testbed.environment.wind_block.WindBlock.step`:
the gust at every aircraft, the values written into the FDMs (ft/s) and the recorded columns
(m/s), in one call instead of a dozen numpy calls on (k, 3) arrays.

The numpy code of :class:`~testbed.environment.wind_block.WindBlock` stays the reference
(``TESTBED_KERNELS=numpy``, :data:`testbed.arrays.KERNELS`). The kernel makes the same IEEE
additions and divisions (x + y is y + x bit for bit; nothing is multiplied, so nothing can be
fused, and there is no ``fastmath``), so the two agree bit for bit (tests/test_wind_block.py).
The turbulence field's sample (a matrix product, which stays in numpy) is its input.

The kernel is loaded when the wind block is built (its first access as a module attribute),
compiled by numba (``cache=True``: compiled once per install, then loaded from ``__pycache__``)
or, in a run too short for numba to pay, interpreted with the same bits (``TESTBED_KERNELS``,
:mod:`testbed.arrays`); this module imports no numba.
"""

from __future__ import annotations

from typing import Any

from testbed.arrays import KernelSet
from testbed.units import FT

KERNEL_SET = KernelSet(__name__)

# steady (1 or k, 3) m/s NED; gust (3,) m/s, the 1-cosine gusts; sample (k, 3) m/s, the
# turbulence at each aircraft, or (0, 3) for none; outputs fps (k, 6), columns (3, n) (codes of
# testbed.arrays.numba_signature: F read-only of any layout, O C-contiguous outputs)
WIND_SIGNATURE = ("int64", "F2", "F1", "F2", "O2", "O2")


@KERNEL_SET.kernel(WIND_SIGNATURE)
def wind_kernel(steady, gust, sample, fps, columns):
    """For each of the k aircraft (rows of ``fps``), with its gust ``gust + sample`` (``gust``
    alone without a sample): ``fps`` row, its steady wind (row 0 of ``steady`` when it has one
    row) then its gust, in ft/s (value / FT); ``columns[:, i]``: steady wind + gust (m/s) of the
    first n aircraft (n = columns.shape[1] <= k). Returns 0, or 1 (nothing written) for
    inconsistent shapes."""
    k = fps.shape[0]
    n = columns.shape[1]
    turbulence = sample.shape[0] > 0
    if (
        fps.shape[1] != 6 or columns.shape[0] != 3 or n > k or gust.shape[0] != 3
        or steady.shape[1] != 3 or not (steady.shape[0] == 1 or steady.shape[0] == k)
        or (turbulence and (sample.shape[0] != k or sample.shape[1] != 3))
    ):  # fmt: skip
        return 1
    rows = steady.shape[0]
    for i in range(k):
        r = i if rows > 1 else 0
        for c in range(3):
            g = gust[c]
            if turbulence:
                g = g + sample[i, c]
            s = steady[r, c]
            fps[i, c] = s / FT
            fps[i, 3 + c] = g / FT
            if i < n:
                columns[c, i] = s + g
    return 0


KERNEL_SET.unbind(globals())


def __getattr__(name: str) -> Any:
    """``wind_kernel``, compiled or interpreted as :func:`testbed.arrays.kernel_execution`
    says, on its first access (then a module attribute); AttributeError for anything else."""
    return KERNEL_SET.attribute(name)
