"""Formation metrics of a run (the summary's figures), from sampled arrays.

All inputs are samples at the recorder's times ``t`` (s), shape (K,), with per-agent arrays
(K, n). Position errors are ||zeta_i|| = ||q_i - q_g - R_g d_i|| (m), the figure the paper reports
(RMS 8.80 m and 8.87 m in its flight, Fig. 3).
"""

from __future__ import annotations

from typing import Any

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


def a1_violated_at(t: Array, s_d: Array, low: float, high: float) -> float | None:
    """The first sample time (s) at which the desired speed s_d (m/s) is outside the open
    interval (low, high) of S_i, i.e. assumption (A1) of Theorem 1 fails, or None. Theorem 1
    (and the barrier h of (10)-(13)) then says nothing: the speed command may be arbitrary."""
    outside = np.flatnonzero(~((s_d > low) & (s_d < high)))
    return float(t[outside[0]]) if len(outside) else None


def interagent_rms(
    zeta_sq_sum: Array, zeta_sum: Array, n: int, counted: NDArray[np.int_] | None = None
) -> float | None:
    """RMS over all unordered pairs (i, j) and samples of ||R_g^T (q_i - q_j) - d_ij||.

    Since R_g^T (q_i - q_j) - d_ij = R_g^T (zeta_i - zeta_j) and R_g is orthogonal, the pair
    norms equal ||zeta_i - zeta_j||, and sum_{i<j} ||zeta_i - zeta_j||^2
    = n sum_i ||zeta_i||^2 - ||sum_i zeta_i||^2, which costs O(n) per sample instead of O(n^2).

    Args:
        zeta_sq_sum: (K,) sum_i ||zeta_i||^2 per sample, over the agents counted then.
        zeta_sum: (K, m) sum_i zeta_i per sample, over the same agents.
        n: number of agents.
        counted: (K,) how many agents the sums of each sample count (agents lost by then are
            left out); None: all n at every sample. The RMS is then over every pair of counted
            agents of every sample: sqrt(sum_k pairs_k^2 / sum_k P_k), P_k = n_k (n_k - 1) / 2.
    """
    if n < 2:
        return None
    if counted is None or np.all(counted == n):
        pair_sq = n * zeta_sq_sum - np.einsum("ka,ka->k", zeta_sum, zeta_sum)
        pairs = n * (n - 1) / 2
        return float(np.sqrt(max(float(np.mean(pair_sq)) / pairs, 0.0)))
    n_k = counted.astype(float)
    pair_sq = n_k * zeta_sq_sum - np.einsum("ka,ka->k", zeta_sum, zeta_sum)
    pairs = float(np.sum(n_k * (n_k - 1) / 2))
    if pairs == 0:
        return None
    return float(np.sqrt(max(float(np.sum(pair_sq)) / pairs, 0.0)))


STEADY_MIN_SAMPLES = 10
"""The fewest samples a window (the steady one, t >= ``metrics.steady_after_s``, or one of
``metrics.windows``) needs for an RMS."""
STEADY_MIN_SPAN_S = 1.0
"""The shortest time (s) from its first to its last sample a window needs for an RMS."""


def short_window(t: Array, mask: NDArray[np.bool_]) -> tuple[int, float] | None:
    """(samples, span in s) of the window ``mask`` of ``t`` when it is too short for an RMS
    (fewer than :data:`STEADY_MIN_SAMPLES` samples, or under :data:`STEADY_MIN_SPAN_S` from its
    first sample to its last); None when it is long enough."""
    n = int(np.count_nonzero(mask))
    span = float(t[mask][-1] - t[mask][0]) if n else 0.0
    if n >= STEADY_MIN_SAMPLES and span >= STEADY_MIN_SPAN_S:
        return None
    return n, span


def _too_short_text(what: str, n: int, span: float, t: Array, field: str) -> str:
    end = float(t[-1]) if len(t) else 0.0
    return (
        f"{what} leaves {n} sample{'' if n == 1 else 's'} over {span:g} s of a run that ends "
        f"at {end:g} s (at least {STEADY_MIN_SAMPLES} over {STEADY_MIN_SPAN_S:g} s needed): "
        f"{field} is null"
    )


def steady_window(t: Array, steady_after_s: float) -> tuple[NDArray[np.bool_], str | None]:
    """The samples of the steady window, and why it is too short for an RMS (None: it is not).

    Too short: see :func:`short_window` (an RMS over the run's last sample alone is that
    sample, not a steady figure). The message is the summary's warning.
    """
    steady = t >= steady_after_s
    short = short_window(t, steady)
    if short is None:
        return steady, None
    return steady, _too_short_text(
        f"metrics.steady_after_s = {steady_after_s:g} s", *short, t, "rms_position_error_steady_m"
    )


def window_mask(t: Array, start_s: float, end_s: float | None) -> NDArray[np.bool_]:
    """The samples of ``t`` (s) with start_s <= t <= end_s (end_s None: to the run's end)."""
    inside = t >= start_s
    if end_s is not None:
        inside &= t <= end_s
    return inside


def named_windows(
    t: Array, windows: dict[str, tuple[float, float | None]]
) -> tuple[dict[str, NDArray[np.bool_] | None], list[str]]:
    """The samples of each of ``metrics.windows`` (name -> (start_s, end_s or None)), None for a
    window too short for an RMS (:func:`short_window`), and one warning per such window."""
    masks: dict[str, NDArray[np.bool_] | None] = {}
    problems = []
    for name, (start, end) in windows.items():
        mask = window_mask(t, start, end)
        short = short_window(t, mask)
        masks[name] = mask if short is None else None
        if short is not None:
            bounds = f"[{start:g}, {'end' if end is None else f'{end:g}'}] s"
            problems.append(_too_short_text(f"metrics.windows.{name} = {bounds}", *short, t,
                                            f"rms_position_error_windows_m.{name}"))  # fmt: skip
    return masks, problems


def formed_at(
    t: Array, zeta_norm: Array, counted: NDArray[np.bool_], threshold: float
) -> float | None:
    """When the formation first forms: the first sample at which every counted agent (``counted``
    (K, n): not yet lost) is within ``threshold`` of its slot, ||zeta_i|| < threshold; None if
    it never does. The paper's "by t = 40 s, the UAVs have achieved the formation" (Sec. VII)
    is of this kind: the first time, not that it never leaves again (:func:`converged_at`)."""
    within = (zeta_norm < threshold) | ~counted
    ok = np.all(within, axis=1) & np.any(counted, axis=1)
    first = np.flatnonzero(ok)
    return float(t[first[0]]) if len(first) else None


def masked_rms(x: Array, mask: NDArray[np.bool_] | None) -> float | None:
    """RMS of the entries of ``x`` where ``mask`` is true (same shape); None for no mask or an
    empty one."""
    if mask is None or not np.any(mask):
        return None
    return float(np.sqrt(np.mean(np.square(x[mask]))))


def agent_metrics(
    t: Array,
    zeta_norm: Array,
    s: Array,
    s_low: float,
    s_high: float,
    threshold_m: float,
    steady_after_s: float,
    formed_at_s: float | None = None,
    windows: dict[str, tuple[float, float | None]] | None = None,
) -> dict[str, Any]:
    """The per-agent summary fields of the run-directory contract for one agent (arrays (K,)).

    RMS of ||zeta_i|| over three windows and any named ones: the whole run
    (``rms_position_error_m``), from ``formed_at_s`` (the formation first formed, see
    :func:`formed_at`; null if it never did), from ``steady_after_s`` (null when too short,
    :func:`steady_window`) and each of ``windows`` (``rms_position_error_windows_m``, name ->
    RMS or null when too short, :func:`named_windows`). A lost agent's arrays stop at its
    loss."""
    steady, too_short = steady_window(t, steady_after_s)
    outside = (s <= s_low) | (s >= s_high)
    masks, _ = named_windows(t, windows or {})
    formed = None if formed_at_s is None else masked_rms(zeta_norm, t >= formed_at_s)
    return {
        "rms_position_error_m": float(rms(zeta_norm)),
        "rms_position_error_formed_m": formed,
        "rms_position_error_steady_m": None if too_short else float(rms(zeta_norm[steady])),
        "rms_position_error_windows_m": {k: masked_rms(zeta_norm, m) for k, m in masks.items()},
        "final_position_error_m": float(zeta_norm[-1]),
        "converged_at_s": converged_at(t, zeta_norm, threshold_m),
        "first_within_threshold_s": first_within(t, zeta_norm, threshold_m),
        "min_speed_mps": float(np.min(s)),
        "max_speed_mps": float(np.max(s)),
        "speed_limit_violations": int(np.count_nonzero(outside)),
    }
