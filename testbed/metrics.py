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


# ---------------------------------------------------------------------------------------------
# Safety: separation between aircraft and the follower-leader distance

LEADER_ID = "leader"
"""The id the safety figures give an aircraft leader (``leader.aircraft`` when a follower is
already called ``leader``), as the fleet and the tlogs name it."""

_BLOCK_ELEMENTS = 1 << 21
"""Pairwise differences are formed for this many floats of positions (K_block N m) at a time
(16 MB), whatever the number of samples and pairs: memory stays bounded for large formations."""


def sample_weights(t: Array) -> Array:
    """The time (s) each sample of ``t`` (K,) stands for under sample and hold: t_{k+1} - t_k,
    and 0 for the last sample (the run ends there). Sums over a set of samples are the time
    during which the held value is in that set."""
    w = np.zeros(len(t))
    if len(t) > 1:
        w[:-1] = np.diff(t)
    return w


def leader_id(follower_ids: list[str]) -> str:
    """The aircraft leader's id in the safety figures: :data:`LEADER_ID` unless a follower has
    that id (case-insensitively), then ``leader.aircraft``."""
    taken = {i.casefold() for i in follower_ids}
    return LEADER_ID if LEADER_ID not in taken else f"{LEADER_ID}.aircraft"


def pair_distances(positions: Array, i: NDArray[np.intp], j: NDArray[np.intp]) -> Array:
    """||p_i - p_j|| (m) per sample for the pairs (i[p], j[p]): positions (K, N, m) in E ->
    (K, P)."""
    with np.errstate(invalid="ignore", over="ignore"):  # a diverged run's inf/NaN -> NaN
        diff = positions[:, i] - positions[:, j]
        return np.sqrt(np.einsum("kpa,kpa->kp", diff, diff))


def pairwise_separation(
    t: Array, positions: Array, counted: NDArray[np.bool_], threshold_m: float
) -> dict[str, Any]:
    """Minimum separation of every pair of aircraft over the samples, and the time below the
    threshold.

    Args:
        t: (K,) sample times (s).
        positions: (K, N, m) true positions of the N aircraft in E (m).
        counted: (K, N) whether each aircraft counts at each sample (False after an agent was
            lost, ``lost_at_s``); a pair counts at a sample when both of its aircraft do, and
            a non-finite distance (a diverged run's last sample) never counts.
        threshold_m: the separation threshold (m).

    Returns a dict of arrays over the P = N (N - 1) / 2 pairs i < j (``np.triu_indices``
    order): ``i``, ``j`` (P,) aircraft indices; ``min_m`` (P,) each pair's smallest distance
    (NaN: never counted); ``at_k`` (P,) the first sample index of that minimum (-1: never);
    ``below_s`` (P,) the time the pair was closer than ``threshold_m`` (strictly), summed with
    :func:`sample_weights`; and ``any_below_s`` (float), the time during which at least one
    pair was closer than the threshold (not the sum of the pairs' times: two pairs below at the
    same sample count that sample once). The samples are taken in blocks
    (:data:`_BLOCK_ELEMENTS` floats of positions at a time), so memory is bounded for any N
    and K.
    """
    k_all, n_all, m = positions.shape
    i, j = np.triu_indices(n_all, 1)
    p = len(i)
    min_m = np.full(p, np.inf)
    at_k = np.full(p, -1, dtype=np.int64)
    below = np.zeros(p)
    any_below = 0.0
    w = sample_weights(t)
    # the pairs (a, b > a) of each first member a are a contiguous run of the triu order, and
    # their differences a slice minus a column (no gather); blocks of samples bound the memory
    first = np.concatenate([[0], np.cumsum(np.arange(n_all - 1, 0, -1))]).astype(np.int64)
    step = max(1, _BLOCK_ELEMENTS // max(n_all * m, 1))
    for k0 in range(0, k_all if p else 0, step):
        k1 = min(k_all, k0 + step)
        block, alive, wk = positions[k0:k1], counted[k0:k1], w[k0:k1]
        under_any = np.zeros(k1 - k0, dtype=bool)
        for a in range(n_all - 1):
            run = slice(int(first[a]), int(first[a + 1]))
            with np.errstate(invalid="ignore", over="ignore"):  # a diverged run's inf/NaN
                diff = block[:, a + 1 :] - block[:, a : a + 1]
                dist = np.sqrt(np.einsum("kpa,kpa->kp", diff, diff))
            ok = alive[:, a + 1 :] & alive[:, a : a + 1] & np.isfinite(dist)
            dist = np.where(ok, dist, np.inf)
            kb = np.argmin(dist, axis=0)
            best = dist[kb, np.arange(dist.shape[1])]
            better = best < min_m[run]
            min_m[run] = np.where(better, best, min_m[run])
            at_k[run] = np.where(better, k0 + kb, at_k[run])
            under = dist < threshold_m
            below[run] += wk @ under
            under_any |= np.any(under, axis=1)
        any_below += float(wk[under_any].sum())
    min_m[~np.isfinite(min_m)] = np.nan
    return {"i": i, "j": j, "min_m": min_m, "at_k": at_k, "below_s": below,
            "any_below_s": any_below}  # fmt: skip


def leader_distance(
    q: Array, q_g: Array, counted: NDArray[np.bool_]
) -> tuple[Array, NDArray[np.int64]]:
    """Each follower's smallest distance ||q_i - q_g|| (m) to the leader over the samples it
    counts (``counted`` (K, n): not yet lost; non-finite distances left out), and the first
    sample index of it: q (K, n, m), q_g (K, m) true positions in E -> (n,) metres (NaN: no
    sample) and (n,) indices (-1: none). q_g is the leader's position, the virtual leader's for
    a virtual one."""
    with np.errstate(invalid="ignore", over="ignore"):  # a diverged run's inf/NaN -> NaN
        diff = q - q_g[:, None, :]
        dist = np.sqrt(np.einsum("kna,kna->kn", diff, diff))
    dist = np.where(counted & np.isfinite(dist), dist, np.inf)
    if len(dist) == 0:
        return np.full(q.shape[1], np.nan), np.full(q.shape[1], -1, dtype=np.int64)
    k = np.argmin(dist, axis=0)
    best = dist[k, np.arange(dist.shape[1])]
    found = np.isfinite(best)
    return np.where(found, best, np.nan), np.where(found, k, -1).astype(np.int64)


def _num(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def safety_metrics(
    t: Array,
    q: Array,
    q_g: Array,
    counted: NDArray[np.bool_],
    ids: list[str],
    leader_is_aircraft: bool,
    threshold_m: float,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The summary's ``safety`` section and each follower's safety fields, from the true
    positions at the recorded samples.

    The aircraft are the n followers and, when ``leader_is_aircraft``, the leader (id
    :func:`leader_id`, last); a virtual leader is a point, not an aircraft: it enters only the
    follower-leader distance. The minima are over the recorded samples (the control rate,
    T_s): between two samples a pair closing at v m/s can be up to about v T_s / 2 closer than
    the recorded minimum.

    Args:
        t: (K,) sample times (s); q: (K, n, m) followers' true positions in E (m); q_g: (K, m)
            the leader's true position (the virtual leader's for a virtual one).
        counted: (K, n) whether each follower counts at each sample (not yet lost: a lost agent
            leaves every figure after ``lost_at_s``); the leader always counts.
        ids: the followers' ids (n).
        threshold_m: ``metrics.separation_threshold_m`` (m).

    Returns ``(safety, agents)``. ``safety``: ``min_separation_m`` (null with fewer than two
    aircraft), ``min_separation_pair`` [id, id], ``min_separation_at_s``,
    ``separation_threshold_m``, ``time_below_separation_threshold_s`` (the time during which
    at least one pair is closer than the threshold, sample and hold, :func:`sample_weights`;
    null with fewer than two aircraft), ``min_leader_distance_m``, ``min_leader_distance_agent``,
    ``min_leader_distance_at_s``, and ``pairs``: per pair ``{id, pair, min_separation_m, at_s,
    time_below_separation_threshold_s}`` (``id`` "a-b", so that batch tables name the columns).
    ``agents``: per follower ``min_separation_m`` (to any other aircraft; null when none),
    ``min_separation_to``, ``min_separation_at_s``, ``min_leader_distance_m``,
    ``min_leader_distance_at_s``.
    """
    n = len(ids)
    names = list(ids)
    positions, alive = q, counted
    if leader_is_aircraft:
        names.append(leader_id(ids))
        positions = np.concatenate([q, q_g[:, None, :]], axis=1)
        alive = np.concatenate([counted, np.ones((len(t), 1), dtype=bool)], axis=1)
    sep = pairwise_separation(t, positions, alive, threshold_m)
    i, j, min_m, at_k = sep["i"], sep["j"], sep["min_m"], sep["at_k"]

    def at_s(k: int) -> float | None:
        return float(t[k]) if k >= 0 else None

    pairs = [
        {
            "id": f"{names[a]}-{names[b]}",
            "pair": [names[a], names[b]],
            "min_separation_m": _num(min_m[p]),
            "at_s": at_s(int(at_k[p])),
            "time_below_separation_threshold_s": float(sep["below_s"][p]),
        }
        for p, (a, b) in enumerate(zip(i, j, strict=True))
    ]
    have_pair = bool(np.any(np.isfinite(min_m)))
    best = int(np.nanargmin(min_m)) if have_pair else -1
    lead_m, lead_k = leader_distance(q, q_g, counted)
    have_lead = bool(np.any(np.isfinite(lead_m)))
    closest = int(np.nanargmin(lead_m)) if have_lead else -1
    safety = {
        "min_separation_m": _num(min_m[best]) if have_pair else None,
        "min_separation_pair": [names[i[best]], names[j[best]]] if have_pair else None,
        "min_separation_at_s": at_s(int(at_k[best])) if have_pair else None,
        "separation_threshold_m": float(threshold_m),
        "time_below_separation_threshold_s": sep["any_below_s"] if len(i) else None,
        "min_leader_distance_m": _num(lead_m[closest]) if have_lead else None,
        "min_leader_distance_agent": ids[closest] if have_lead else None,
        "min_leader_distance_at_s": at_s(int(lead_k[closest])) if have_lead else None,
        "pairs": pairs,
    }
    agents = []
    for a in range(n):
        mine = np.flatnonzero((i == a) | (j == a))
        values = min_m[mine]
        row: dict[str, Any] = {"min_separation_m": None, "min_separation_to": None,
                               "min_separation_at_s": None}  # fmt: skip
        if np.any(np.isfinite(values)):
            p = int(mine[np.nanargmin(values)])
            other = int(j[p]) if i[p] == a else int(i[p])
            row = {"min_separation_m": float(min_m[p]), "min_separation_to": names[other],
                   "min_separation_at_s": at_s(int(at_k[p]))}  # fmt: skip
        row["min_leader_distance_m"] = _num(lead_m[a])
        row["min_leader_distance_at_s"] = at_s(int(lead_k[a]))
        agents.append(row)
    return safety, agents
