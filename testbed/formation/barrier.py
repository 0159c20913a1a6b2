"""The speed barrier h (10) and its partial derivatives (11)-(12).

``s`` is the agent speed s_i and ``s_d`` the desired speed s_d,i (m/s); ``s_low`` and ``s_high`` are
the limits of S_i = (s_low, s_high). Either limit may be infinite (no constraint on that side): the
functions then return the limit of (10)-(12) as the bound goes to infinity, never NaN.

The trick is to write h as a product of one factor per bound,

    h = H_hi * H_lo,   H_hi = (s_high - s_d)/(s_high - s) = 1 + (s - s_d) k_hi,
                       H_lo = (s_d - s_low)/(s - s_low)   = 1 - (s - s_d) k_lo,

with k_hi = 1/(s_high - s) and k_lo = 1/(s - s_low). An infinite bound has k = 0 exactly in IEEE
arithmetic, so its factor is 1, which is the limit of (10). Multiplying out gives (10)-(12):

    dh/ds   = h (k_hi - k_lo)                         (11)
    dh/ds_d = H_hi k_lo - H_lo k_hi                   (12)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _gaps(s: NDArray, s_low: NDArray, s_high: NDArray) -> tuple[NDArray, NDArray]:
    """k_hi = 1/(s_high - s) and k_lo = 1/(s - s_low) (1/(m/s)); 0 where the bound is infinite."""
    return 1.0 / (s_high - s), 1.0 / (s - s_low)


def _arrays(*args: ArrayLike) -> list[NDArray[np.float64]]:
    return [np.asarray(a, dtype=float) for a in args]


def barrier(s: ArrayLike, s_d: ArrayLike, s_low: ArrayLike, s_high: ArrayLike) -> NDArray:
    """Equation (10): h(s, s_d) = (s_high - s_d)(s_d - s_low) / ((s_high - s)(s - s_low))."""
    s, s_d, s_low, s_high = _arrays(s, s_d, s_low, s_high)
    k_hi, k_lo = _gaps(s, s_low, s_high)
    e = s - s_d
    return (1.0 + e * k_hi) * (1.0 - e * k_lo)


def barrier_ds(s: ArrayLike, s_d: ArrayLike, s_low: ArrayLike, s_high: ArrayLike) -> NDArray:
    """Equation (11): dh/ds = -(s_high + s_low - 2 s) / ((s_high - s)(s - s_low)) h."""
    s, s_d, s_low, s_high = _arrays(s, s_d, s_low, s_high)
    k_hi, k_lo = _gaps(s, s_low, s_high)
    return barrier(s, s_d, s_low, s_high) * (k_hi - k_lo)


def barrier_dsd(s: ArrayLike, s_d: ArrayLike, s_low: ArrayLike, s_high: ArrayLike) -> NDArray:
    """Equation (12): dh/ds_d = (s_high + s_low - 2 s_d) / ((s_high - s)(s - s_low))."""
    s, s_d, s_low, s_high = _arrays(s, s_d, s_low, s_high)
    k_hi, k_lo = _gaps(s, s_low, s_high)
    e = s - s_d
    return (1.0 + e * k_hi) * k_lo - (1.0 - e * k_lo) * k_hi


def barrier_denominator(
    s: ArrayLike, s_d: ArrayLike, s_low: ArrayLike, s_high: ArrayLike
) -> NDArray:
    """h + (s - s_d) dh/ds, the denominator of (13); positive on S x S_d (Proposition 2)."""
    s, s_d, s_low, s_high = _arrays(s, s_d, s_low, s_high)
    k_hi, k_lo = _gaps(s, s_low, s_high)
    return barrier(s, s_d, s_low, s_high) * (1.0 + (s - s_d) * (k_hi - k_lo))
