"""Two numpy idioms for the per-tick path, with the same results as the numpy functions they
replace but without their dispatch overhead (2-3 us a call on the small arrays of a formation,
measured on the CI machine; the loop makes dozens of such calls every control period).

- :func:`clamp` is ``np.clip`` (numpy defines clip as ``minimum(maximum(x, lo), hi)``);
- :func:`row_norms` is ``np.linalg.norm(v, axis=1)`` (which numpy computes as
  ``sqrt(add.reduce(v * v, axis=1))`` for real input), bit for bit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def clamp(x: Array, lo: float | Array, hi: float | Array) -> Array:
    """``x`` limited to [lo, hi] elementwise (NaN stays NaN), as ``np.clip(x, lo, hi)``."""
    return np.minimum(np.maximum(x, lo), hi)


def row_norms(v: Array) -> Array:
    """Euclidean norm of each row of a real (n, k) array, as ``np.linalg.norm(v, axis=1)``."""
    return np.sqrt(np.add.reduce(v * v, axis=1))
