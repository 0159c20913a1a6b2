"""What each receiver knows of each sender: the newest decoded :class:`StateSample` per pair.

Indices: receivers are 0-based agent indices; senders are 0-based slots, slot j holding MAVLink
system id ``first_system_id + j`` (default: system id = slot + 1), so the (receiver, neighbour)
arrays of :class:`testbed.formation.Graph` index the table directly.

"Newest" is by send time: a sample sent before the one held (a reordered packet) is dropped and
counted as ``stale``; one with the same send time (a duplicate) is dropped and counted as
``duplicate``. Ages are ``t_now - t_send`` (s) on the simulation clock shared by all agents,
clamped at 0 (the 1 ms send-time quantisation of the codec can put a same-tick sample up to
0.5 ms "in the future").

With ``extrapolate=True`` the accessor dead-reckons positions to now at constant velocity,
``p + v * age`` (NED, m), and holds the velocity: a first-order prediction whose error grows like
a * age**2 / 2 for an acceleration a (about 0.3 m at 1 m/s^2 for a 0.8 s old sample).

:meth:`NeighbourTable.snapshot` runs in a compiled kernel (:func:`testbed.loop_kernels.
snapshot_kernel`, the same bits) unless ``TESTBED_KERNELS=numpy``; :meth:`NeighbourTable.
snapshot_reference` is the numpy reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.arrays import frozen_from, use_kernels
from testbed.environment.network.codec import StateSample

Array = NDArray[np.float64]


@dataclass(frozen=True)
class NeighbourSnapshot:
    """Per requested (receiver, sender) row k: what the receiver holds at ``t_now``.

    position_ned_m, velocity_ned_mps, euler_rad: (K, 3) in E (m, m/s, rad); NaN where no sample.
    t_send_s, t_receive_s: (K,) send and receive time of the held sample (s); NaN where none.
    age_s: (K,) t_now - t_send (s, >= 0); inf where none.
    valid: (K,) True where a sample is held and (if max_age_s was given) age_s <= max_age_s. Rows
        that are only too old keep their data, so a caller can still inspect them.
    """

    position_ned_m: Array
    velocity_ned_mps: Array
    euler_rad: Array
    t_send_s: Array
    t_receive_s: Array
    age_s: Array
    valid: NDArray[np.bool_]


@dataclass
class TableCounters:
    """Cumulative outcome of :meth:`NeighbourTable.update` calls."""

    accepted: int = 0
    stale: int = 0  # older than the held sample (reordered)
    duplicate: int = 0  # same send time as the held sample
    unknown_sender: int = 0  # system id outside the table's slots


def _indices(values: ArrayLike) -> NDArray[np.int64]:
    """``values`` as a 1-D int64 array (itself when it already is one)."""
    if type(values) is np.ndarray and values.dtype == np.int64 and values.ndim == 1:
        return values
    return np.asarray(values, dtype=np.int64).reshape(-1)


class NeighbourTable:
    """Newest sample per (receiver, sender), and an age-aware vectorised accessor for the law."""

    def __init__(
        self,
        n_receivers: int,
        n_senders: int,
        first_system_id: int = 1,
        kernels: str | None = None,
    ) -> None:
        """``kernels``: ``"kernel"`` or ``"numpy"`` for :meth:`snapshot` (None: the default
        :data:`testbed.arrays.KERNELS`)."""
        for name, value, low in (
            ("n_receivers", n_receivers, 1),
            ("n_senders", n_senders, 1),
            ("first_system_id", first_system_id, 1),
        ):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
        if first_system_id + n_senders - 1 > 255:
            raise ValueError("first_system_id + n_senders - 1 must be a system id <= 255")
        self.n_receivers = int(n_receivers)
        self.n_senders = int(n_senders)
        self.first_system_id = int(first_system_id)
        shape = (self.n_receivers, self.n_senders)
        self._position = np.full((*shape, 3), np.nan)
        self._velocity = np.full((*shape, 3), np.nan)
        self._euler = np.full((*shape, 3), np.nan)
        self._t_send = np.full(shape, -np.inf)
        self._t_receive = np.full(shape, np.nan)
        self._samples: list[list[StateSample | None]] = [
            [None] * self.n_senders for _ in range(self.n_receivers)
        ]
        self.counters = TableCounters()
        self.last_invalid = 0  # the number of rows of the last snapshot that were not valid
        self.kernel = use_kernels(kernels)
        self._kernel = None  # the compiled snapshot
        if self.kernel:  # loaded (or compiled, once) now: not inside the first control period
            from testbed.loop_kernels import snapshot_kernel  # numba: imported here

            self._kernel = snapshot_kernel

    def column(self, sender: int) -> tuple[Array, Array, Array]:
        """Views of what every receiver holds from sender slot ``sender``: send times (R,) (s;
        -inf where nothing was received), positions and velocities (R, 3) (NED; NaN where
        none). For a caller that reads the same column every period (the leader's); read-only
        by convention."""
        return self._t_send[:, sender], self._position[:, sender], self._velocity[:, sender]

    def sender_slot(self, system_id: int) -> int:
        """The slot of MAVLink system id ``system_id``; ValueError if the table has none."""
        slot = int(system_id) - self.first_system_id
        if not 0 <= slot < self.n_senders:
            raise ValueError(f"system id {system_id} has no slot in this table")
        return slot

    def _check_receiver(self, receiver: int) -> int:
        if not 0 <= receiver < self.n_receivers:
            raise ValueError(f"receiver {receiver} outside 0..{self.n_receivers - 1}")
        return int(receiver)

    def update(self, receiver: int, sample: StateSample, t_receive_s: float) -> bool:
        """Offer ``sample`` (received at ``t_receive_s``, s) to ``receiver``; True if kept."""
        i = receiver if type(receiver) is int else self._check_receiver(receiver)
        if not 0 <= i < self.n_receivers:
            self._check_receiver(receiver)  # raises
        j = sample.sender - self.first_system_id
        counters = self.counters
        if not 0 <= j < self.n_senders:
            counters.unknown_sender += 1
            return False
        held = self._t_send[i, j]
        t_send = sample.t_send_s
        if t_send < held:
            counters.stale += 1
            return False
        if t_send == held:
            counters.duplicate += 1
            return False
        self._position[i, j] = sample.position_ned_m
        self._velocity[i, j] = sample.velocity_ned_mps
        self._euler[i, j] = sample.euler_rad
        self._t_send[i, j] = t_send
        self._t_receive[i, j] = float(t_receive_s)
        self._samples[i][j] = sample
        counters.accepted += 1
        return True

    def latest(
        self, receiver: int, sender: int, t_now_s: float
    ) -> tuple[StateSample | None, float]:
        """The sample ``receiver`` holds from sender slot ``sender``, and its age (s) at t_now_s.

        (None, inf) if nothing has arrived yet.
        """
        i = self._check_receiver(receiver)
        if not 0 <= sender < self.n_senders:
            raise ValueError(f"sender slot {sender} outside 0..{self.n_senders - 1}")
        sample = self._samples[i][sender]
        if sample is None:
            return None, math.inf
        return sample, max(0.0, float(t_now_s) - sample.t_send_s)

    def snapshot(
        self,
        receivers: ArrayLike,
        senders: ArrayLike,
        t_now_s: float,
        extrapolate: bool = False,
        max_age_s: float | None = None,
    ) -> NeighbourSnapshot:
        """Rows for the (receivers[k], senders[k]) pairs (sender slots), at time ``t_now_s`` (s).

        ``extrapolate``: positions propagated to t_now by velocity * age (velocities held).
        ``max_age_s``: rows with an older sample are marked invalid (their data is kept).
        """
        if self.kernel:
            r, s = _indices(receivers), _indices(senders)
            if r.shape == s.shape:
                k = len(r)
                vectors, scalars, valid = np.empty((3, k, 3)), np.empty((3, k)), np.empty(k, bool)
                limit = math.inf if max_age_s is None else float(max_age_s)
                status = self._kernel(
                    self._t_send, self._position, self._velocity, self._euler, self._t_receive,
                    r, s, float(t_now_s), bool(extrapolate), limit, vectors, scalars, valid,
                )  # fmt: skip
                if status >= 0:
                    self.last_invalid = status
                    snap = frozen_from(
                        NeighbourSnapshot,
                        position_ned_m=vectors[0],
                        velocity_ned_mps=vectors[1],
                        euler_rad=vectors[2],
                        t_send_s=scalars[0],
                        t_receive_s=scalars[1],
                        age_s=scalars[2],
                        valid=valid,
                    )
                    return snap
        return self.snapshot_reference(receivers, senders, t_now_s, extrapolate, max_age_s)

    def snapshot_reference(
        self,
        receivers: ArrayLike,
        senders: ArrayLike,
        t_now_s: float,
        extrapolate: bool = False,
        max_age_s: float | None = None,
    ) -> NeighbourSnapshot:
        """:meth:`snapshot` in numpy (the reference; it also raises for bad arguments)."""
        r = np.asarray(receivers, dtype=np.int64).reshape(-1)
        s = np.asarray(senders, dtype=np.int64).reshape(-1)
        if r.shape != s.shape:
            raise ValueError(f"receivers {r.shape} and senders {s.shape} must have equal length")
        if r.size and (r.min() < 0 or r.max() >= self.n_receivers):
            raise ValueError(f"receivers must be in 0..{self.n_receivers - 1}")
        if s.size and (s.min() < 0 or s.max() >= self.n_senders):
            raise ValueError(f"senders must be sender slots in 0..{self.n_senders - 1}")
        t_send = self._t_send[r, s]
        held = np.isfinite(t_send)
        age = np.where(held, np.maximum(float(t_now_s) - t_send, 0.0), np.inf)
        position = self._position[r, s]
        velocity = self._velocity[r, s]
        if extrapolate:
            position = np.where(
                held[:, None], position + velocity * np.where(held, age, 0.0)[:, None], np.nan
            )
        valid = held if max_age_s is None else held & (age <= max_age_s)
        self.last_invalid = int(np.count_nonzero(~valid))
        return NeighbourSnapshot(
            position_ned_m=position,
            velocity_ned_mps=velocity,
            euler_rad=self._euler[r, s],
            t_send_s=np.where(held, t_send, np.nan),
            t_receive_s=self._t_receive[r, s],
            age_s=age,
            valid=valid,
        )
