"""Two numpy idioms for the per-tick path, with the same results as the numpy functions they
replace but without their dispatch overhead (2-3 us a call on the small arrays of a formation,
measured on the CI machine; the loop makes dozens of such calls every control period).

- :func:`clamp` is ``np.clip`` (numpy defines clip as ``minimum(maximum(x, lo), hi)``);
- :func:`row_norms` is ``np.linalg.norm(v, axis=1)`` (which numpy computes as
  ``sqrt(add.reduce(v * v, axis=1))`` for real input), bit for bit.

And the switch between the compiled kernels of the loop's blocks (:mod:`testbed.loop_kernels`)
and their numpy references: :data:`KERNELS`.
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def clamp(x: Array, lo: float | Array, hi: float | Array) -> Array:
    """``x`` limited to [lo, hi] elementwise (NaN stays NaN), as ``np.clip(x, lo, hi)``."""
    return np.minimum(np.maximum(x, lo), hi)


def row_norms(v: Array) -> Array:
    """Euclidean norm of each row of a real (n, k) array, as ``np.linalg.norm(v, axis=1)``."""
    return np.sqrt(np.add.reduce(v * v, axis=1))


KERNEL_CHOICES = ("kernel", "numpy")
#: how the blocks outside the formation law (middle loop, leader estimator bank, GNSS/INS
#: estimate, neighbour table) compute their per-period arithmetic: ``"kernel"`` (default), the
#: compiled kernels of :mod:`testbed.loop_kernels`, or ``"numpy"``, the numpy reference code;
#: ``TESTBED_KERNELS`` in the environment, read at import. Both give the same bits.
KERNELS = os.environ.get("TESTBED_KERNELS", "kernel").strip().lower() or "kernel"


def use_kernels(choice: str | None = None) -> bool:
    """True when the compiled kernels are to be used: ``choice`` (``"kernel"`` or ``"numpy"``),
    None for the default :data:`KERNELS`; ValueError for anything else."""
    choice = KERNELS if choice is None else choice
    if choice not in KERNEL_CHOICES:
        raise ValueError(
            f"unknown kernel choice {choice!r} (TESTBED_KERNELS or kernels=): "
            f"choose one of {', '.join(KERNEL_CHOICES)}"
        )
    return choice == "kernel"
