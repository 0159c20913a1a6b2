"""A lossy, delayed, possibly reordering packet channel between agents, on integer physics ticks.

Each directed link (sender -> receiver) is independent: its own :class:`LinkParams`, its own
``np.random.Generator`` and its own loss state, so changing one link's parameters or traffic never
changes another link's draws. Within a link every packet consumes exactly :data:`DRAWS_PER_PACKET`
uniforms (loss, range, jitter, duplicate, duplicate lag) whatever happens to it, so a parameter
sweep on one quantity (say, the loss probability) keeps the other quantities' draws packet for
packet (common random numbers), and an ideal link's outcome does not depend on its draws at all.

What happens to one packet on one link, in order:

1. Channel loss. ``burst is None``: Bernoulli, lost with probability ``loss``. Otherwise a
   Gilbert-Elliott chain stepped once per packet on that link, packets lost in Bad and delivered in
   Good (facts sheet 3.3: mean loss = p / (p + r), mean burst = 1 / r, mean gap = 1 / p), so
   ``r = 1 / burst`` and ``p = loss * r / (1 - loss)``; the first packet's state is drawn from the
   stationary law. Feasible only when p <= 1, i.e. ``loss <= burst / (1 + burst)``.
2. Range loss (needs the positions at send time; distance d = |p_receiver - p_sender|, m):
   lost if ``range_m`` is set and d > range_m (hard cut-off, facts sheet 4.7: 75 m for COTS
   built-in antennas, >= 300 m with external ones); else, if ``pdr_range_m`` (d50) is set, delivered
   with probability ``PDR(d) = Q(10 n log10(d / d50) / sigma)``: log-distance path loss with
   exponent n (``path_loss_exponent``) and log-normal shadowing sigma (``shadowing_db``) against a
   fixed receiver threshold, which is met with probability 1/2 at d = d50. Shadowing is drawn
   independently per packet (no spatial or temporal correlation; burstiness is the GE chain's job).
3. Delay: ``latency_ms + J`` with J >= 0 of mean ``jitter_ms``: exponential (default; a CSMA/CA
   contention and retry queue has a geometric-like tail, and one parameter that is the mean keeps
   it interpretable) or uniform on [0, 2 jitter_ms] (a TDM radio waiting for its slot, facts sheet
   3.1/4.8). The delay is rounded to the nearest whole physics tick (so 0 ticks = same tick, and
   the rounding error is at most half a tick, zero-mean for delays spread over several ticks).
4. FIFO (``reorder=False``): the delivery tick is at least the link's latest scheduled delivery,
   and ties keep send order, so no packet overtakes an earlier one (a duplicate copy counts too).
5. Duplicate: a delivered packet arrives a second time with probability ``duplicate``, the copy
   ``1 .. duplicate_lag_ticks`` ticks (uniform) after the original.

Tick protocol: in each physics tick call :meth:`Network.send` for every broadcast of that tick,
then :meth:`Network.deliver` with the same tick: a 0-tick delay is delivered in that same tick.
"""

from __future__ import annotations

import heapq
import math
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

DRAWS_PER_PACKET = 5  # uniforms per packet per link: loss, range, jitter, duplicate, lag
_BLOCK = 256  # packets' worth of uniforms drawn at once (the stream is identical to one by one)
_U_LOSS, _U_RANGE, _U_JITTER, _U_DUP, _U_LAG = range(DRAWS_PER_PACKET)


def _check_number(name: str, value: object, low: float, high: float) -> float:
    """``value`` as a finite float in [low, high]; ValueError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x) or not low <= x <= high:
        raise ValueError(f"{name} must be in [{low}, {high}], got {value!r}")
    return x


def gilbert_elliott_problem(loss: float, burst: float | None) -> str | None:
    """Why no Gilbert-Elliott chain has stationary loss ``loss`` (probability, 0..1) with mean
    bursts of ``burst`` packets, or None when one does (always with ``burst`` None: Bernoulli).

    The chain has r = 1 / burst and p = loss / (burst (1 - loss)) per packet, a probability only
    when loss <= burst / (1 + burst). The one feasibility check of the package: used by
    :class:`LinkParams` and by the scenario's ``environment.network`` (testbed.scenario).
    """
    if burst is None or loss <= burst / (1.0 + burst):
        return None
    p = math.inf if loss >= 1.0 else loss / (burst * (1.0 - loss))
    need = loss / (1.0 - loss) if loss < 1.0 else math.inf
    return (
        f"loss {loss:g} is infeasible with mean bursts of {burst:g} packets: a Gilbert-Elliott "
        f"chain with that burst length loses at most burst/(1 + burst) = "
        f"{burst / (1.0 + burst):.4g} (its p = loss / (burst (1 - loss)) = {p:.4g} > 1); give a "
        f"burst >= loss / (1 - loss) = {need:.4g}, or no burst for Bernoulli loss"
    )


@dataclass(frozen=True)
class LinkParams:
    """Statistics of one directed link (or of every link, when one instance is shared).

    Defaults: the WiFi ad-hoc profile of the facts sheet, section 4 item 7, with 802.11 power
    saving off. The delay, latency_ms + Exp(mean jitter_ms), is fitted to the ESP32 UDP bench
    data of section 3.2 (12 B, power save off: median 9.2 ms, p95 18.2 ms): median L + J ln 2 and
    p95 L + J ln 20 give L = 6.5 ms, J = 3.9 ms, whose p99 (24.5 ms) matches the observed ~25 ms
    maximum. Burstiness: mean burst 2 packets (section 4.7, r = 0.5; unmeasured for UAVs). Loss 0,
    no range loss and FIFO by default: a scenario sets them (single-hop 802.11 keeps one transmit
    queue per link, hence FIFO). These are also the defaults of the scenario's
    ``environment.network`` (:class:`testbed.scenario.NetworkSpec` reads them from here).

    Attributes:
        latency_ms: fixed one-way delay (ms), >= 0.
        jitter_ms: mean of the non-negative random extra delay (ms), >= 0.
        jitter_dist: "exponential" (mean jitter_ms) or "uniform" (on [0, 2 jitter_ms]).
        loss: channel loss probability in [0, 1] (the stationary loss of the GE chain with burst).
        burst: mean length (packets, >= 1) of runs of lost packets (Gilbert-Elliott), or None for
            Bernoulli loss (whose mean run length is 1 / (1 - loss)).
        range_m: hard cut-off distance (m, > 0): every packet beyond it is lost; None = none.
        pdr_range_m: d50 (m, > 0) of the smooth packet-delivery ratio; None = no smooth range loss.
        path_loss_exponent: n of the log-distance path loss (> 0; facts sheet 3.2: 2.0-2.6).
        shadowing_db: log-normal shadowing sigma (dB, > 0; facts sheet 3.2: 2.8-5.3 dB).
        reorder: False: FIFO link; True: each packet's delay is independent (may overtake).
        duplicate: probability in [0, 1] that a delivered packet arrives twice.
        duplicate_lag_ticks: the copy arrives 1..this many ticks after the original (int >= 1).
    """

    latency_ms: float = 6.5
    jitter_ms: float = 3.9
    jitter_dist: Literal["exponential", "uniform"] = "exponential"
    loss: float = 0.0
    burst: float | None = 2.0
    range_m: float | None = None
    pdr_range_m: float | None = None
    path_loss_exponent: float = 2.2
    shadowing_db: float = 4.0
    reorder: bool = False
    duplicate: float = 0.0
    duplicate_lag_ticks: int = 3

    def __post_init__(self) -> None:
        for name in ("latency_ms", "jitter_ms"):
            object.__setattr__(self, name, _check_number(name, getattr(self, name), 0.0, 1e7))
        if self.jitter_dist not in ("exponential", "uniform"):
            raise ValueError(
                f"jitter_dist must be 'exponential' or 'uniform', got {self.jitter_dist!r}"
            )
        for name in ("loss", "duplicate"):
            object.__setattr__(self, name, _check_number(name, getattr(self, name), 0.0, 1.0))
        for name in ("range_m", "pdr_range_m"):
            value = getattr(self, name)
            if value is not None:
                x = _check_number(name, value, 0.0, 1e9)
                if x <= 0.0:
                    raise ValueError(f"{name} must be > 0 (or None), got {value!r}")
                object.__setattr__(self, name, x)
        for name in ("path_loss_exponent", "shadowing_db"):
            x = _check_number(name, getattr(self, name), 0.0, 1e3)
            if x <= 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, x)
        if not isinstance(self.reorder, bool | np.bool_):
            raise ValueError(f"reorder must be a bool, got {self.reorder!r}")
        object.__setattr__(self, "reorder", bool(self.reorder))
        lag = self.duplicate_lag_ticks
        if isinstance(lag, bool) or not isinstance(lag, int | np.integer) or lag < 1:
            raise ValueError(f"duplicate_lag_ticks must be an int >= 1, got {lag!r}")
        object.__setattr__(self, "duplicate_lag_ticks", int(lag))
        if self.burst is not None:
            burst = _check_number("burst", self.burst, 1.0, 1e9)
            object.__setattr__(self, "burst", burst)
            problem = gilbert_elliott_problem(self.loss, burst)
            if problem is not None:
                raise ValueError(problem)

    def _ge_p_unchecked(self, burst: float) -> float:
        return math.inf if self.loss >= 1.0 else self.loss / (burst * (1.0 - self.loss))

    @property
    def ge_p(self) -> float | None:
        """GE P(Good -> Bad) per packet, loss / (burst (1 - loss)); None if Bernoulli."""
        return None if self.burst is None else self._ge_p_unchecked(self.burst)

    @property
    def ge_r(self) -> float | None:
        """Gilbert-Elliott P(Bad -> Good) per packet, 1 / burst; None if Bernoulli."""
        return None if self.burst is None else 1.0 / self.burst

    @property
    def ideal_link(self) -> bool:
        """True if every packet is delivered once, in the tick it was sent."""
        return (
            self.latency_ms == 0.0
            and self.jitter_ms == 0.0
            and self.loss == 0.0
            and self.range_m is None
            and self.pdr_range_m is None
            and self.duplicate == 0.0
        )

    def pdr(self, distance_m: float) -> float:
        """Probability (0..1) that the range model lets a packet over ``distance_m`` (m) through.

        Hard cut-off first (0 beyond range_m), then the smooth log-normal-shadowing PDR; 1 when
        neither is configured. Channel loss (Bernoulli / GE) comes on top.
        """
        if self.range_m is not None and distance_m > self.range_m:
            return 0.0
        if self.pdr_range_m is None:
            return 1.0
        if distance_m <= 0.0:
            return 1.0
        margin_db = 10.0 * self.path_loss_exponent * math.log10(distance_m / self.pdr_range_m)
        return 0.5 * math.erfc(margin_db / (self.shadowing_db * math.sqrt(2.0)))

    @classmethod
    def ideal(cls) -> LinkParams:
        """No delay, no loss, no duplicates: the paper's perfect communication."""
        return cls(latency_ms=0.0, jitter_ms=0.0, loss=0.0, burst=None)

    @classmethod
    def wifi_power_save(cls, **overrides: object) -> LinkParams:
        """802.11 with power saving on (facts sheet 3.2/4.7: median ~77 ms, p95 ~124 ms).

        Same fit as the default: J = (124 - 77) / (ln 20 - ln 2) = 20.4 ms,
        L = 77 - J ln 2 = 62.9 ms.
        """
        return cls(**{"latency_ms": 62.9, "jitter_ms": 20.4, **overrides})  # type: ignore[arg-type]

    @classmethod
    def sik_915(cls, **overrides: object) -> LinkParams:
        """SiK 915 MHz telemetry radio, 128 B payloads (facts sheet 3.1/4.8: U(38, 166) ms)."""
        values = {"latency_ms": 38.0, "jitter_ms": 64.0, "jitter_dist": "uniform", **overrides}
        return cls(**values)  # type: ignore[arg-type]


@dataclass(frozen=True)
class LinkStats:
    """Counters of one directed link since the network was built.

    sent = delivered + lost + in_flight. ``duplicated`` counts the extra copies delivered (not in
    ``delivered``); ``lost_range`` is the part of ``lost`` due to the range model. ``delays_ticks``
    are the delays (deliver tick - send tick) of the delivered originals, in delivery order.
    """

    sender: int
    receiver: int
    sent: int
    delivered: int
    lost: int
    lost_range: int
    duplicated: int
    in_flight: int
    delays_ticks: NDArray[np.int64]
    physics_hz: float
    lost_blackout: int = 0  # the part of ``lost`` sent while the link was down (a fault)

    @property
    def delays_s(self) -> Array:
        """The delivered originals' delays (s)."""
        return self.delays_ticks / self.physics_hz

    @property
    def loss_fraction(self) -> float:
        """lost / (lost + delivered); NaN before any packet has been resolved."""
        done = self.lost + self.delivered
        return self.lost / done if done else math.nan


@dataclass
class _Link:
    """Mutable state of one directed link."""

    sender: int
    receiver: int
    params: LinkParams
    rng: np.random.Generator
    uniforms: Array = field(default_factory=lambda: np.empty((0, DRAWS_PER_PACKET)))
    next_row: int = 0
    bad: bool | None = None  # GE state of the previous packet (None before the first)
    last_due: int = -1  # latest scheduled delivery tick (FIFO)
    sent: int = 0
    delivered: int = 0
    lost: int = 0
    lost_range: int = 0
    duplicated: int = 0
    lost_blackout: int = 0
    # one 4-byte entry per delivered packet (a Python list costs 36 bytes each: 1.3 MB per
    # hour of the paper scenario, found by the soak script)
    delays: array = field(default_factory=lambda: array("i"))

    def __post_init__(self) -> None:
        # the chain's per-packet probabilities, computed once (the same expressions as
        # LinkParams.ge_r / ge_p, so the same values)
        p = self.params
        self._ge = None if p.burst is None else (p.ge_r, p.ge_p)
        self._rows: list[list[float]] = self.uniforms.tolist()

    def draws(self) -> list[float]:
        """This packet's :data:`DRAWS_PER_PACKET` uniforms (a block of :data:`_BLOCK` rows is
        drawn at once and kept as Python floats: the same values as row by row)."""
        if self.next_row >= len(self._rows):
            self.uniforms = self.rng.random((_BLOCK, DRAWS_PER_PACKET))
            self._rows = self.uniforms.tolist()
            self.next_row = 0
        row = self._rows[self.next_row]
        self.next_row += 1
        return row

    def channel_lost(self, u: float) -> bool:
        ge = self._ge
        if ge is None:
            return u < self.params.loss
        if self.bad is None:
            self.bad = u < self.params.loss  # stationary P(Bad) = loss
        elif self.bad:
            self.bad = u >= ge[0]  # stays Bad with probability 1 - r
        else:
            self.bad = u < ge[1]
        return self.bad


class Network:
    """Directed links between ``n_nodes`` nodes (0-based indices), one generator per link.

    Args:
        n_nodes: number of nodes (agents and leader), >= 1.
        links: the directed links, (sender, receiver) node indices, distinct, sender != receiver.
        params: one :class:`LinkParams` for every link, or a sequence of one per link.
        physics_hz: physics tick rate (Hz), > 0; delays are rounded to whole ticks of 1/physics_hz.
        rngs: one ``np.random.Generator`` per link, in the order of ``links`` (e.g.
            ``testbed.seeds.generators(seed, "network", len(links))``).
    """

    def __init__(
        self,
        n_nodes: int,
        links: Sequence[tuple[int, int]],
        params: LinkParams | Sequence[LinkParams],
        physics_hz: float,
        rngs: Sequence[np.random.Generator],
    ) -> None:
        if isinstance(n_nodes, bool) or not isinstance(n_nodes, int | np.integer) or n_nodes < 1:
            raise ValueError(f"n_nodes must be an int >= 1, got {n_nodes!r}")
        self.n_nodes = int(n_nodes)
        self.physics_hz = _check_number("physics_hz", physics_hz, 0.0, 1e9)
        if self.physics_hz <= 0.0:
            raise ValueError(f"physics_hz must be > 0, got {physics_hz!r}")
        pairs = [(int(s), int(r)) for s, r in links]
        for s, r in pairs:
            if not (0 <= s < self.n_nodes and 0 <= r < self.n_nodes):
                raise ValueError(f"links: ({s}, {r}) has a node outside 0..{self.n_nodes - 1}")
            if s == r:
                raise ValueError(f"links: ({s}, {r}) is a self-link")
        if len(set(pairs)) != len(pairs):
            raise ValueError("links: a directed link is listed twice")
        if isinstance(params, LinkParams):
            per_link = [params] * len(pairs)
        else:
            per_link = list(params)
            if len(per_link) != len(pairs) or not all(isinstance(p, LinkParams) for p in per_link):
                raise ValueError(
                    f"params: need one LinkParams or {len(pairs)} of them (one a link)"
                )
        rng_list = list(rngs)
        if len(rng_list) != len(pairs):
            raise ValueError(
                f"rngs: need one generator per link ({len(pairs)}), got {len(rng_list)}"
            )
        if not all(isinstance(g, np.random.Generator) for g in rng_list):
            raise ValueError("rngs: every entry must be a numpy.random.Generator")
        if len({id(g) for g in rng_list}) != len(rng_list):
            raise ValueError("rngs: links must not share a generator")
        self._links = [
            _Link(s, r, p, g) for (s, r), p, g in zip(pairs, per_link, rng_list, strict=True)
        ]
        self._down = np.zeros(len(pairs), dtype=bool)  # links in a blackout (set_down)
        self._down_list = self._down.tolist()  # the same, read per packet
        self._outgoing: list[list[int]] = [[] for _ in range(self.n_nodes)]
        for k, (s, _r) in enumerate(pairs):
            self._outgoing[s].append(k)
        # (due tick, order, link index, send tick, is copy, payload); order breaks ties: FIFO
        self._heap: list[tuple[int, int, int, int, bool, bytes]] = []
        self._order = 0
        self._now = -1  # the latest tick seen by send or deliver

    @property
    def links(self) -> list[tuple[int, int]]:
        """The directed links, (sender, receiver), in construction order."""
        return [(lk.sender, lk.receiver) for lk in self._links]

    def set_down(self, link_mask: NDArray[np.bool_] | None) -> None:
        """Put links in a blackout: (n_links,) bool in the order of :attr:`links`, True = every
        packet sent on it is lost (None clears all). Packets already in flight still arrive. A
        link in a blackout draws its random numbers (and steps its Gilbert-Elliott chain) as
        usual, so the draws after the blackout are those of a run without it."""
        if link_mask is None:
            self._down = np.zeros(len(self._links), dtype=bool)
            self._down_list = self._down.tolist()
            return
        mask = np.asarray(link_mask)
        if mask.shape != (len(self._links),) or mask.dtype != np.bool_:
            raise ValueError(
                f"link_mask must be a bool array of shape ({len(self._links)},), "
                f"got {mask.dtype} {mask.shape}"
            )
        self._down = mask.copy()
        self._down_list = self._down.tolist()

    @property
    def down(self) -> NDArray[np.bool_]:
        """(n_links,) bool: links currently in a blackout (a copy)."""
        return self._down.copy()

    @property
    def pending(self) -> int:
        """Packets (originals and duplicate copies) scheduled but not yet delivered."""
        return len(self._heap)

    def _tick(self, tick: int, what: str) -> int:
        if type(tick) is int and tick >= self._now >= 0:  # the usual case: a plain int, on time
            self._now = tick
            return tick
        if isinstance(tick, bool) or not isinstance(tick, int | np.integer) or tick < 0:
            raise ValueError(f"{what}: tick must be an int >= 0, got {tick!r}")
        if tick < self._now:
            raise ValueError(f"{what}: tick {tick} is before tick {self._now} already seen")
        self._now = int(tick)
        return self._now

    def _push(self, due: int, link: int, sent_tick: int, copy: bool, payload: bytes) -> None:
        heapq.heappush(self._heap, (due, self._order, link, sent_tick, copy, payload))
        self._order += 1

    def send(
        self,
        tick: int,
        sender: int,
        payload: bytes,
        positions_ned_m: Array | None = None,
    ) -> None:
        """Broadcast ``payload`` from node ``sender`` on all its outgoing links at ``tick``.

        ``positions_ned_m`` (n_nodes, 3), m in E, are the true positions at send time; they are
        required when a link of this sender has range-dependent loss and ignored otherwise.
        """
        tick = self._tick(tick, "send")
        if not 0 <= sender < self.n_nodes:
            raise ValueError(f"send: sender {sender} outside 0..{self.n_nodes - 1}")
        if type(payload) is not bytes:
            if not isinstance(payload, bytes | bytearray):
                raise ValueError(f"send: payload must be bytes, got {type(payload).__name__}")
            payload = bytes(payload)
        positions = None
        if positions_ned_m is not None:
            positions = np.asarray(positions_ned_m, dtype=np.float64)
            if positions.shape != (self.n_nodes, 3):
                raise ValueError(
                    f"send: positions_ned_m must have shape ({self.n_nodes}, 3), "
                    f"got {positions.shape}"
                )
        for k in self._outgoing[sender]:
            self._send_one(k, tick, payload, positions)

    def _send_one(self, k: int, tick: int, payload: bytes, positions: Array | None) -> None:
        link = self._links[k]
        p = link.params
        u = link.draws()
        link.sent += 1
        lost = link.channel_lost(u[_U_LOSS])
        if self._down_list[k]:
            link.lost += 1
            link.lost_blackout += 1
            return
        if lost:
            link.lost += 1
            return
        if p.range_m is not None or p.pdr_range_m is not None:
            if positions is None:
                raise ValueError(
                    f"send: link {link.sender}->{link.receiver} has range-dependent loss, "
                    "so positions_ned_m is required"
                )
            d = float(np.linalg.norm(positions[link.receiver] - positions[link.sender]))
            if u[_U_RANGE] >= p.pdr(d):
                link.lost += 1
                link.lost_range += 1
                return
        if p.jitter_dist == "exponential":
            jitter_ms = -p.jitter_ms * math.log1p(-u[_U_JITTER])
        else:
            jitter_ms = 2.0 * p.jitter_ms * u[_U_JITTER]
        delay_ticks = math.floor((p.latency_ms + jitter_ms) * 1e-3 * self.physics_hz + 0.5)
        due = tick + delay_ticks
        if not p.reorder and due < link.last_due:
            due = link.last_due
        if due > link.last_due:
            link.last_due = due
        heapq.heappush(self._heap, (due, self._order, k, tick, False, payload))  # as _push
        self._order += 1
        if u[_U_DUP] < p.duplicate:
            copy_due = (
                due + 1 + min(int(u[_U_LAG] * p.duplicate_lag_ticks), p.duplicate_lag_ticks - 1)
            )
            link.last_due = max(link.last_due, copy_due)
            self._push(copy_due, k, tick, True, payload)

    def deliver(self, tick: int) -> list[tuple[int, int, bytes]]:
        """Everything due at or before ``tick``: (receiver, sender, payload), in arrival order."""
        tick = self._tick(tick, "deliver")
        out: list[tuple[int, int, bytes]] = []
        heap = self._heap
        if not heap or heap[0][0] > tick:
            return out
        links, pop = self._links, heapq.heappop
        while heap and heap[0][0] <= tick:
            due, _order, k, sent_tick, copy, payload = pop(heap)
            link = links[k]
            if copy:
                link.duplicated += 1
            else:
                link.delivered += 1
                link.delays.append(due - sent_tick)  # its arrival, not when it was read
            out.append((link.receiver, link.sender, payload))
        return out

    def stats(self) -> list[LinkStats]:
        """One :class:`LinkStats` per link, in the order of ``links``."""
        in_flight = [0] * len(self._links)
        for entry in self._heap:
            if not entry[4]:
                in_flight[entry[2]] += 1
        return [
            LinkStats(
                sender=lk.sender,
                receiver=lk.receiver,
                sent=lk.sent,
                delivered=lk.delivered,
                lost=lk.lost,
                lost_range=lk.lost_range,
                duplicated=lk.duplicated,
                in_flight=in_flight[k],
                delays_ticks=np.frombuffer(lk.delays, dtype=np.int32).astype(np.int64),
                physics_hz=self.physics_hz,
                lost_blackout=lk.lost_blackout,
            )
            for k, lk in enumerate(self._links)
        ]
