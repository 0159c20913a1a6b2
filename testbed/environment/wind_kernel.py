"""Compiled kernel (numba, nopython) of :meth:`testbed.environment.wind_block.WindBlock.step`:
the gust at every aircraft, the values written into the FDMs (ft/s) and the recorded columns
(m/s), in one call instead of a dozen numpy calls on (k, 3) arrays.

The numpy code of :class:`~testbed.environment.wind_block.WindBlock` stays the reference
(``TESTBED_KERNELS=numpy``, :data:`testbed.arrays.KERNELS`). The kernel makes the same IEEE
additions and divisions (x + y is y + x bit for bit; nothing is multiplied, so nothing can be
fused, and there is no ``fastmath``), so the two agree bit for bit (tests/test_wind_block.py).
The turbulence field's sample (a matrix product, which stays in numpy) is its input.

This module imports numba: the wind block imports it when it is built (``cache=True``: compiled
once per install, then loaded from ``__pycache__``).
"""

from __future__ import annotations

from numba import njit
from numba import types as nt

from testbed.units import FT

# steady (1 or k, 3) m/s NED; gust (3,) m/s, the 1-cosine gusts; sample (k, 3) m/s, the
# turbulence at each aircraft, or (0, 3) for none; outputs fps (k, 6), columns (3, n)
WIND_SIGNATURE = nt.int64(
    nt.Array(nt.float64, 2, "A", readonly=True),
    nt.Array(nt.float64, 1, "A", readonly=True),
    nt.Array(nt.float64, 2, "A", readonly=True),
    nt.Array(nt.float64, 2, "C"),
    nt.Array(nt.float64, 2, "C"),
)


@njit(WIND_SIGNATURE, cache=True, error_model="numpy", nogil=True)
def wind_kernel(steady, gust, sample, fps, columns):  # pragma: no cover - numba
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
