"""Formation metrics of a run (the summary's figures), from sampled arrays.

All inputs are samples at the recorder's times ``t`` (s), shape (K,), with per-agent arrays
(K, n). Position errors are ||zeta_i|| = ||q_i - q_g - R_g d_i|| (m), the figure the paper reports
(RMS 8.80 m and 8.87 m in its flight, Fig. 3).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def rms(x: Array, axis: int = 0) -> Array:
    """Root mean square along ``axis``."""
    return np.sqrt(np.mean(np.square(x), axis=axis))


def converged_at(t: Array, err: Array, threshold: float) -> float | None:
    """First time after which ``err`` (K,) stays below ``threshold``; None if it ends above.

    Returns t[0] when the error never reaches the threshold at all.
    """
    above = np.flatnonzero(~(err < threshold))
    if len(above) == 0:
        return float(t[0])
    last = above[-1]
    return None if last == len(t) - 1 else float(t[last + 1])


def first_within(t: Array, err: Array, threshold: float) -> float | None:
    """First time ``err`` (K,) is below ``threshold`` (the formation first reached), or None.

    With noisy sensing the error may leave the threshold again later, so this is reported beside
    :func:`converged_at` (which needs it to stay below); the paper's "about 40 s" is of this kind.
    """
    below = np.flatnonzero(err < threshold)
    return float(t[below[0]]) if len(below) else None


def interagent_rms(zeta_sq_sum: Array, zeta_sum: Array, n: int) -> float | None:
    """RMS over all unordered pairs (i, j) and samples of ||R_g^T (q_i - q_j) - d_ij||.

    Since R_g^T (q_i - q_j) - d_ij = R_g^T (zeta_i - zeta_j) and R_g is orthogonal, the pair
    norms equal ||zeta_i - zeta_j||, and sum_{i<j} ||zeta_i - zeta_j||^2
    = n sum_i ||zeta_i||^2 - ||sum_i zeta_i||^2, which costs O(n) per sample instead of O(n^2).

    Args:
        zeta_sq_sum: (K,) sum_i ||zeta_i||^2 per sample.
        zeta_sum: (K, m) sum_i zeta_i per sample.
        n: number of agents.
    """
    if n < 2:
        return None
    pair_sq = n * zeta_sq_sum - np.einsum("ka,ka->k", zeta_sum, zeta_sum)
    pairs = n * (n - 1) / 2
    return float(np.sqrt(max(float(np.mean(pair_sq)) / pairs, 0.0)))


STEADY_MIN_SAMPLES = 10
"""The fewest samples the steady window (t >= ``metrics.steady_after_s``) needs for an RMS."""
STEADY_MIN_SPAN_S = 1.0
"""The shortest time (s) from its first to its last sample the steady window needs."""


def steady_window(t: Array, steady_after_s: float) -> tuple[NDArray[np.bool_], str | None]:
    """The samples of the steady window, and why it is too short for an RMS (None: it is not).

    Too short: fewer than :data:`STEADY_MIN_SAMPLES` samples, or less than
    :data:`STEADY_MIN_SPAN_S` between its first and last (an RMS over the run's last sample
    alone is that sample, not a steady figure). The message is the summary's warning.
    """
    steady = t >= steady_after_s
    n = int(np.count_nonzero(steady))
    span = float(t[steady][-1] - t[steady][0]) if n else 0.0
    if n >= STEADY_MIN_SAMPLES and span >= STEADY_MIN_SPAN_S:
        return steady, None
    end = float(t[-1]) if len(t) else 0.0
    return steady, (
        f"metrics.steady_after_s = {steady_after_s:g} s leaves {n} sample{'' if n == 1 else 's'} "
        f"over {span:g} s of a run that ends at {end:g} s (at least {STEADY_MIN_SAMPLES} over "
        f"{STEADY_MIN_SPAN_S:g} s needed): rms_position_error_steady_m is null"
    )


def agent_metrics(
    t: Array,
    zeta_norm: Array,
    s: Array,
    s_low: float,
    s_high: float,
    threshold_m: float,
    steady_after_s: float,
) -> dict[str, float | int | None]:
    """The per-agent summary fields of the run-directory contract for one agent (arrays (K,)).

    ``rms_position_error_steady_m`` is None when the steady window is too short
    (:func:`steady_window`)."""
    steady, too_short = steady_window(t, steady_after_s)
    outside = (s <= s_low) | (s >= s_high)
    return {
        "rms_position_error_m": float(rms(zeta_norm)),
        "rms_position_error_steady_m": None if too_short else float(rms(zeta_norm[steady])),
        "final_position_error_m": float(zeta_norm[-1]),
        "converged_at_s": converged_at(t, zeta_norm, threshold_m),
        "first_within_threshold_s": first_within(t, zeta_norm, threshold_m),
        "min_speed_mps": float(np.min(s)),
        "max_speed_mps": float(np.max(s)),
        "speed_limit_violations": int(np.count_nonzero(outside)),
    }
