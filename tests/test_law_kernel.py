"""The compiled law (testbed/formation/law_kernel.py) against its numpy reference (law.py).

The kernel performs the reference's IEEE operations in the reference's order, without fastmath.
What can still differ is inside numpy's ``einsum``: for some shapes and strides its inner loops
fuse a multiply and an add (FMA, one rounding instead of two) or pair partial sums, so a dot
product of m <= 3 terms can come out 1 ulp of its largest term apart. About half the random
cases below, and 74 % of the periods of the 600 s flight, are bit-identical; in the rest the
outputs differ by a few ulps.

Tolerances (normwise: max |kernel - reference| over an output, divided by the magnitude of the
terms it is computed from, so that a difference of nearly equal terms is not held to its own
tiny size: ||q - q_g|| + ||d|| for zeta, ||p_d_dot|| for s_d_dot, ||R^T p_d|| ||w|| for Omega,
see ``_scales``; max |reference| for p_d, p_d_dot, s_d and b_d):

- ``RTOL = 1e-12`` (about 4500 eps) for zeta, p_d, p_d_dot, s_d, s_d_dot, b_d and Omega. A few
  ulps carried through the sums and quotients of (6)-(9) and (14) is ~1e-15; the worst seen over
  3400 random cases and three flights was 1.6e-15, so the bound leaves a wide margin for other
  numpy builds and CPUs while any change of a formula (an O(1) relative error) fails it.
- u: the speed control (13) itself is bit-identical to the reference's ``speed_control`` given
  the kernel's own s_d and s_d_dot (asserted exactly). End to end, the barrier (10)-(12)
  amplifies the ulps of s_d and s_d_dot by up to kappa = 1 + s (k_hi + k_lo), with k the inverse
  distances of s to the limits (the clamp margin keeps kappa finite), so u is held to
  ``RTOL * kappa`` (normwise over max |u|); the worst seen was 3.2e-14 (kappa aside), with
  speeds down to 1e-7 m/s from a limit.
- The flags outside_limits and a1_violated, and the NaN rows of zeta, are equal exactly.

Over whole flights (the unicycle plant, cheap) the reference flies and, every control period, the
kernel evaluates the same inputs; the same tolerances apply to every period.
"""

from __future__ import annotations

import copy
import json
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest
from conftest import make_gains, make_graph, random_rotation

from testbed.arrays import clamp
from testbed.assembly.unicycle import unicycle_simulation
from testbed.cli import main
from testbed.formation import (
    AgentStates,
    FormationLaw,
    Gains,
    LawOutput,
    LeaderSignals,
    NeighbourData,
    build_graph,
)
from testbed.formation import law as law_module
from testbed.formation.law import speed_control
from testbed.leaders import Circle
from testbed.plants.unicycle import UnicycleState

RTOL = 1e-12
VECTORS = ("zeta", "p_d", "p_d_dot", "s_d", "s_d_dot", "b_d", "Omega")


def _random_case(rng: np.random.Generator):
    """A random formation satisfying the paper's assumptions, and random feedback.

    n in 1..12, m in 2..3; a connected graph (a random tree plus random chords) with per-axis
    beta_ij = beta_ji > 0; alpha_i >= 0 per axis with at least one agent measuring q_g; gamma,
    eta, nu1, nu2, g > 0, f <= 0; per agent no limits, both, or one; about 40 % of the agents
    within 1e-7..1e-1 m/s of a limit; neighbour data ideal or perturbed (a link's error); the
    leader's signals shared (broadcast) or each agent's own estimate, with q_g NaN for agents
    that do not measure it.
    """
    n = int(rng.integers(1, 13))
    m = int(rng.integers(2, 4))
    ids = [f"a{k}" for k in range(n)]
    pairs = {(int(rng.integers(0, k)), k) for k in range(1, n)}
    for _ in range(int(rng.integers(0, n + 1)) if n > 2 else 0):
        i, j = sorted(int(x) for x in rng.choice(n, 2, replace=False))
        pairs.add((i, j))
    order = rng.permutation(len(pairs))
    pairs_list = sorted(pairs)
    edges = [(ids[pairs_list[k][0]], ids[pairs_list[k][1]]) for k in order]
    graph = build_graph(ids, edges, [rng.uniform(0.1, 60.0, m) for _ in edges], m)

    alpha = rng.uniform(0.0, 100.0, (n, m)) * (rng.random((n, 1)) < 0.5)
    alpha[alpha < 5.0] = 0.0
    alpha[int(rng.integers(n))] = rng.uniform(0.1, 100.0, m)
    kind = rng.integers(4, size=n)  # 0: no limits, 1: both, 2: low only, 3: high only
    s_low = np.where((kind == 1) | (kind == 2), rng.uniform(8.0, 14.0, n), -np.inf)
    s_high = np.where((kind == 1) | (kind == 3), rng.uniform(22.0, 30.0, n), np.inf)
    gains = Gains(
        alpha=alpha,
        gamma=rng.uniform(0.1, 3.0, n),
        eta=rng.uniform(1e-4, 0.1, n),
        nu1=float(rng.uniform(1.0, 3e5)),
        nu2=float(rng.uniform(0.1, 3.0)),
        s_low=s_low,
        s_high=s_high,
        f_per_s=rng.uniform(-1.0, 0.0, n),
        g_per_s=rng.uniform(0.1, 1.0, n),
    )
    d = rng.normal(scale=30.0, size=(n, m))

    R = np.array([random_rotation(rng, m) for _ in range(n)])
    v = np.zeros((n, m))
    v[:, 0] = 1.0
    s = rng.uniform(14.0, 21.0, n)
    near = rng.random(n) < 0.4
    gap = 10.0 ** rng.uniform(-7.0, -1.0, n)
    s = np.where(near & np.isfinite(s_low), s_low + gap, s)
    s = np.where(near & np.isfinite(s_high) & ~np.isfinite(s_low), s_high - gap, s)
    q = rng.normal(scale=100.0, size=(n, m))
    q_dot = s[:, None] * np.einsum("nab,nb->na", R, v)
    states = AgentStates(q=q, q_dot=q_dot, s=s, R=R, v=v)
    nbrs = NeighbourData.ideal(graph, states)
    if rng.random() < 0.5:
        nbrs = NeighbourData(
            nbrs.q + rng.normal(scale=2.0, size=nbrs.q.shape),
            nbrs.q_dot + rng.normal(size=nbrs.q.shape),
        )

    R_g = random_rotation(rng, m)
    W = rng.normal(scale=0.05, size=(m, m))
    W = W - W.T
    speed = rng.uniform(12.0, 24.0)
    signals = (
        rng.normal(scale=50.0, size=m),
        speed * R_g[:, 0] + rng.normal(scale=0.5, size=m),
        rng.normal(size=m),
        R_g,
        R_g @ W,
        R_g @ (W @ W + 0.01 * W),
    )
    if rng.random() < 0.5:
        leader = LeaderSignals.broadcast(n, *signals)
    else:
        own = [np.broadcast_to(a, (n, *a.shape)) + rng.normal(scale=1e-2, size=(n, *a.shape))
               for a in signals]  # fmt: skip
        own[0][~(alpha > 0).any(axis=1)] = np.nan  # agents without q_g do not measure it
        leader = LeaderSignals(*own)
    return FormationLaw(graph, d, gains, backend="kernel"), states, nbrs, leader


# The comparisons below take a batch of evaluations: every array has a leading axis of periods
# (length 1 for a single evaluation), and every figure is one value per period.


def _batch(items: list, cls):
    """Dataclass instances of one type stacked along a new leading (period) axis."""
    return cls(
        *(np.stack([np.asarray(getattr(x, f)) for x in items]) for f in cls.__dataclass_fields__)
    )


def _per_period_max(x: np.ndarray) -> np.ndarray:
    return x.reshape(len(x), -1).max(axis=1, initial=0.0)


def _kappa(law: FormationLaw, s: np.ndarray) -> np.ndarray:
    """The barrier's amplification of a relative change of s_d in u, 1 + s (k_hi + k_lo)."""
    g = law.gains
    s_in = clamp(s, g.s_low + law._margin, g.s_high - law._margin)
    k = 1.0 / (g.s_high - s_in) + 1.0 / (s_in - g.s_low)
    return np.maximum(_per_period_max(np.nan_to_num(1.0 + np.abs(s_in) * k)), 1.0)


def _normwise(fast: np.ndarray, ref: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """max |fast - ref| over the finite entries of ref, over ``scale`` (default max |ref|)."""
    finite = np.isfinite(ref)
    diff = _per_period_max(np.where(finite, np.abs(np.where(finite, fast - ref, 0.0)), 0.0))
    if scale is None:
        scale = _per_period_max(np.where(finite, np.abs(ref), 0.0))
    return np.divide(diff, scale, out=np.zeros_like(diff), where=diff > 0)


def _scales(law: FormationLaw, states: AgentStates, q_g: np.ndarray, ref: LawOutput) -> dict:
    """The magnitude of the terms of the outputs that are differences of larger terms.

    zeta = (q - q_g) - R_g d: ||q - q_g|| + ||d|| (zeta -> 0 as the formation converges);
    s_d_dot = p_d . p_d_dot / s_d: ||p_d_dot||; Omega = a w^T - w a^T with a = R^T p_d,
    w = eta s_d v - R^T p_d_dot / s_d^2: ||a|| ||w|| (Omega -> 0 as R v -> b_d).
    """
    rows = np.isfinite(ref.zeta).all(axis=-1)
    terms = np.linalg.norm(np.where(rows[..., None], states.q - q_g, 0.0), axis=-1)
    terms = np.where(rows, terms + np.linalg.norm(law.d, axis=-1), 0.0)
    b = np.einsum("...ba,...b->...a", states.R, ref.p_d_dot)
    w = (law.gains.eta * ref.s_d)[..., None] * states.v - b / (ref.s_d**2)[..., None]
    return {
        "zeta": _per_period_max(terms),
        "s_d_dot": _per_period_max(np.linalg.norm(ref.p_d_dot, axis=-1)),
        "Omega": _per_period_max(ref.s_d * np.linalg.norm(w, axis=-1)),
    }


def _compare(
    law: FormationLaw, states: AgentStates, q_g: np.ndarray, fast: LawOutput, ref: LawOutput
) -> dict[str, float]:
    """Assert the tolerances of the module docstring over a batch of evaluations (leading
    period axis); return the worst normwise error of each output."""
    errors = {}
    scales = _scales(law, states, q_g, ref)
    for name in VECTORS:
        a, b = getattr(fast, name), getattr(ref, name)
        assert a.shape == b.shape, name
        assert np.array_equal(np.isnan(a), np.isnan(b)), name
        err = _normwise(a, b, scales.get(name))
        errors[name] = float(err.max())
        assert (err <= RTOL).all(), (name, errors[name])
    assert np.array_equal(np.isnan(fast.u), np.isnan(ref.u))
    err = _normwise(fast.u, ref.u)
    errors["u"] = float(err.max())
    assert (err <= RTOL * _kappa(law, states.s)).all(), ("u", errors["u"])
    assert np.array_equal(fast.outside_limits, ref.outside_limits)
    assert np.array_equal(fast.a1_violated, ref.a1_violated)
    # (13) given the kernel's own s_d and s_d_dot: the same operations, bit for bit
    g = law.gains
    lo, hi = g.s_low + law._margin, g.s_high - law._margin
    u = speed_control(clamp(states.s, lo, hi), clamp(fast.s_d, lo, hi), fast.s_d_dot, g)
    assert np.array_equal(u, fast.u, equal_nan=True)
    return errors


def _compare_one(law, states, leader, fast, ref) -> dict[str, float]:
    return _compare(law, _batch([states], AgentStates), np.asarray(leader.q_g)[None],
                    _batch([fast], LawOutput), _batch([ref], LawOutput))  # fmt: skip


def test_kernel_matches_reference_over_random_states():
    rng = np.random.default_rng(20260517)
    worst = dict.fromkeys((*VECTORS, "u"), 0.0)
    identical = 0
    cases = 400
    for _ in range(cases):
        law, states, nbrs, leader = _random_case(rng)
        fast = law.evaluate(states, nbrs, leader)
        ref = law.evaluate_reference(states, nbrs, leader)
        for name, err in _compare_one(law, states, leader, fast, ref).items():
            worst[name] = max(worst[name], err)
        identical += all(
            np.array_equal(getattr(fast, f), getattr(ref, f), equal_nan=True)
            for f in LawOutput.__dataclass_fields__
        )
    # most differences are none at all; the rest are round-off (a formula change is O(1))
    assert identical > cases // 4, identical
    assert max(worst.values()) < 1e-11, worst


def _small_case(n=4, m=3, alpha_rows=(0,), limits=(12.0, 25.0)):
    rng = np.random.default_rng(7)
    ids = [f"a{k}" for k in range(n)]
    edges = [(ids[k], ids[k + 1]) for k in range(n - 1)]
    graph = build_graph(ids, edges, [np.full(m, 2.0) for _ in edges], m)
    alpha = np.zeros((n, m))
    alpha[list(alpha_rows)] = 3.0
    gains = Gains(alpha=alpha, gamma=np.full(n, 1.0), eta=np.full(n, 0.01), nu1=100.0, nu2=1.0,
                  s_low=np.full(n, limits[0]), s_high=np.full(n, limits[1]),
                  f_per_s=np.full(n, -0.4), g_per_s=np.full(n, 0.4))  # fmt: skip
    R = np.array([random_rotation(rng, m) for _ in range(n)])
    v = np.zeros((n, m))
    v[:, 0] = 1.0
    s = rng.uniform(14.0, 20.0, n)
    q = rng.normal(scale=40.0, size=(n, m))
    states = AgentStates(q=q, q_dot=s[:, None] * R[:, :, 0], s=s, R=R, v=v)
    R_g = random_rotation(rng, m)
    leader = LeaderSignals.broadcast(
        n, np.zeros(m), 18.0 * R_g[:, 0], np.zeros(m), R_g, np.zeros((m, m)), np.zeros((m, m))
    )
    d = rng.normal(scale=15.0, size=(n, m))
    return FormationLaw(graph, d, gains), states, NeighbourData.ideal(graph, states), leader


def _both(law, states, nbrs, leader):
    return law.evaluate(states, nbrs, leader), law.evaluate_reference(states, nbrs, leader)


def test_single_agent_without_edges_and_agents_without_q_g():
    law, states, nbrs, leader = _small_case(n=1, alpha_rows=(0,))
    fast, ref = _both(law, states, nbrs, leader)
    _compare_one(law, states, leader, fast, ref)
    law, states, nbrs, leader = _small_case(n=5, alpha_rows=(2,))
    q_g = leader.q_g.copy()
    q_g[[0, 1, 3, 4]] = np.nan  # only agent 2 measures q_g
    leader = LeaderSignals(q_g, leader.q_g_dot, leader.q_g_ddot, leader.R_g, leader.R_g_dot,
                           leader.R_g_ddot)  # fmt: skip
    fast, ref = _both(law, states, nbrs, leader)
    _compare_one(law, states, leader, fast, ref)
    assert np.isnan(fast.zeta[[0, 1, 3, 4]]).all() and np.isfinite(fast.p_d).all()


def test_speeds_at_and_beyond_the_limits_and_nan_feedback():
    law, states, nbrs, leader = _small_case(n=4, limits=(12.0, 25.0))
    s = np.array([12.0, 25.0, 30.0, np.nan])  # at each limit, beyond one, and no estimate
    states = AgentStates(states.q, states.q_dot, s, states.R, states.v)
    fast, ref = _both(law, states, nbrs, leader)
    assert fast.outside_limits.tolist() == [True, True, True, False]
    assert np.isfinite(fast.u[:3]).all() and np.isnan(fast.u[3])
    _compare_one(law, states, leader, fast, ref)


def test_any_layout_read_only_strided_and_integer_inputs_are_accepted():
    law, states, nbrs, leader = _small_case(n=4)
    ref = law.evaluate_reference(states, nbrs, leader)
    wide = np.zeros((4, 6))
    wide[:, ::2] = states.q  # a strided view
    frozen = states.q_dot.copy()
    frozen.setflags(write=False)
    odd = AgentStates(wide[:, ::2], frozen, states.s, states.R, states.v)
    _compare_one(law, odd, leader, law.evaluate(odd, nbrs, leader), ref)
    # integer feedback (converted to float, as the reference's arithmetic does)
    q_int = np.round(states.q).astype(np.int64)
    rounded = AgentStates(q_int, states.q_dot, states.s, states.R, states.v)
    _compare_one(law, rounded, leader, law.evaluate(rounded, nbrs, leader),
             law.evaluate_reference(rounded, nbrs, leader))  # fmt: skip


def test_outputs_are_fresh_arrays_every_call():
    law, states, nbrs, leader = _small_case(n=3)
    one = law.evaluate(states, nbrs, leader)
    kept = one.p_d.copy()
    moved = AgentStates(states.q + 5.0, states.q_dot, states.s, states.R, states.v)
    two = law.evaluate(moved, NeighbourData.ideal(law.graph, moved), leader)
    assert np.array_equal(one.p_d, kept)  # the bus and the recorder keep the first call's
    assert not np.shares_memory(one.p_d, two.p_d)
    for name in LawOutput.__dataclass_fields__:
        assert getattr(two, name).flags.c_contiguous


def test_a_law_pickles_and_copies_without_its_kernel():
    law, states, nbrs, leader = _small_case(n=3)
    before = law.evaluate(states, nbrs, leader)
    for twin in (pickle.loads(pickle.dumps(law)), copy.deepcopy(law)):
        assert twin._constants is None
        after = twin.evaluate(states, nbrs, leader)
        assert np.array_equal(after.u, before.u) and np.array_equal(after.Omega, before.Omega)


def test_wrong_shapes_raise_instead_of_reading_out_of_bounds():
    law, states, nbrs, leader = _small_case(n=4)
    short = NeighbourData(nbrs.q[:-1], nbrs.q_dot[:-1])
    with pytest.raises(ValueError, match=r"nbrs\.q has shape \(5, 3\)"):
        law.evaluate(states, short, leader)
    bad = AgentStates(states.q, states.q_dot, states.s[:2], states.R, states.v)
    with pytest.raises(ValueError, match=r"states\.s has shape \(2,\)"):
        law.evaluate(bad, nbrs, leader)


def test_backend_selection(monkeypatch):
    law, states, nbrs, leader = _small_case(n=3)
    assert law.backend == "kernel"
    assert FormationLaw(law.graph, law.d, law.gains, backend="numpy").backend == "numpy"
    monkeypatch.setattr(law_module, "BACKEND", "numpy")
    ref_law = FormationLaw(law.graph, law.d, law.gains)
    assert ref_law.backend == "numpy"
    assert ref_law._constants is None  # the reference never touches the kernel
    ref_law.evaluate(states, nbrs, leader)
    assert ref_law._constants is None
    with pytest.raises(ValueError, match="unknown formation-law backend 'fortran'"):
        FormationLaw(law.graph, law.d, law.gains, backend="fortran")


def test_the_environment_variable_and_lazy_import():
    """TESTBED_LAW=numpy selects the reference; importing the law does not import numba."""
    code = (
        "import sys, json; from testbed.formation import law; "
        "print(json.dumps([law.BACKEND, 'numba' in sys.modules]))"
    )
    for value, expected in (("numpy", "numpy"), ("", "kernel"), ("Kernel", "kernel")):
        env = {**os.environ, "TESTBED_LAW": value}
        out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                             capture_output=True, text=True).stdout  # fmt: skip
        assert json.loads(out) == [expected, False]


FLIGHTS = {
    # the whole flight: 600 s, ideal sensing, m = 3 (6000 periods)
    "unicycle_m3": [],
    # GNSS estimates, a lossy link (stale neighbours dropped, per-agent leader estimates, so the
    # leader arrays are not broadcast), 120 s
    "unicycle_m3_gnss_network": [
        "--duration", "120",
        "--set", "environment.gps={position_sigma_m: 1.5, vertical_sigma_m: 3.0, "
        "correlation_time_s: 300, latency_ms: 120}",
        "--set", "environment.network={latency_ms: 20, jitter_ms: 5, loss: 0.2, burst: 3}",
    ],
}  # fmt: skip


class _Both:
    """Stands in for ``FormationLaw.evaluate``: the reference flies and, every period, the kernel
    evaluates the very same inputs; :meth:`check` asserts the tolerances for every period."""

    def __init__(self) -> None:
        self.laws: set[FormationLaw] = set()
        self.states: list[AgentStates] = []
        self.q_g: list[np.ndarray] = []
        self.fast: list[LawOutput] = []
        self.ref: list[LawOutput] = []

    def __call__(self, law, states, nbrs, leader):
        ref = law.evaluate_reference(states, nbrs, leader)
        self.laws.add(law)
        self.states.append(AgentStates(*(np.array(getattr(states, f), dtype=float)
                                         for f in AgentStates.__dataclass_fields__)))  # fmt: skip
        self.q_g.append(np.array(leader.q_g, dtype=float))
        self.fast.append(law._evaluate_kernel(states, nbrs, leader))
        self.ref.append(ref)
        return ref

    def check(self) -> tuple[dict[str, float], float]:
        """The worst normwise errors, and the closest any speed came to its limits (m/s)."""
        (law,) = self.laws
        states = _batch(self.states, AgentStates)
        worst = _compare(law, states, np.stack(self.q_g), _batch(self.fast, LawOutput),
                         _batch(self.ref, LawOutput))  # fmt: skip
        g = law.gains
        closest = float(np.min(np.minimum(states.s - g.s_low, g.s_high - states.s)))
        return worst, closest


def _install(monkeypatch) -> _Both:
    both = _Both()
    monkeypatch.setattr(FormationLaw, "evaluate", lambda self, *a: both(self, *a))
    return both


@pytest.mark.parametrize("flight", sorted(FLIGHTS))
def test_kernel_matches_reference_every_period_of_a_flight(flight, tmp_path, monkeypatch):
    both = _install(monkeypatch)
    args = ["run", "unicycle_m3", "--out", str(tmp_path / "run"), "--quiet", "--no-rrd",
            "--no-tlog", *FLIGHTS[flight]]  # fmt: skip
    assert main(args) == 0
    duration = 120 if "--duration" in FLIGHTS[flight] else 600
    assert len(both.ref) >= duration * 10
    worst, _ = both.check()
    assert max(worst.values()) < 1e-11, worst


def test_kernel_matches_reference_while_the_speed_barrier_binds(monkeypatch):
    """test_theorem1's barrier flight: speeds start 0.1 and 0.3 m/s inside S = (12, 20) and
    stay inside only through the barrier (the same gains without it leave S); the law runs at
    every physics tick (50 Hz) for 60 s."""
    both = _install(monkeypatch)
    m, n = 3, 2
    leader = Circle(m, 16.0, 150.0, altitude_m=100)
    d = np.array([[0.0, -30.0, 0.0], [0.0, 30.0, 0.0]])
    alpha = np.zeros((n, m))
    alpha[0] = 4.0
    gains = make_gains(n, m, alpha=alpha, nu1=400.0, gamma=0.05, eta=0.01, s_low=12.0,
                       s_high=20.0)  # fmt: skip
    law = FormationLaw(make_graph(n, m, beta=0.5), d, gains)
    smp = leader.sample(0.0)
    q0 = smp.q_g[0] + d @ smp.R_g[0].T + np.array([[60.0, 0, 0], [40.0, 0, 0]])
    state = UnicycleState(q0, np.array([19.9, 12.3]), np.array([np.eye(m)] * n))
    sim, _ = unicycle_simulation(law, leader, state, np.eye(m)[[0, 0]], 50.0, 1, 3000)
    assert sim.run().status == "completed"
    assert len(both.ref) >= 3000
    worst, closest = both.check()
    assert closest < 0.15, closest  # within 0.15 m/s of a limit: the barrier binds
    assert max(worst.values()) < 1e-11, worst
