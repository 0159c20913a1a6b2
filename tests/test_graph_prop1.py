"""Graph checks of Section II and Proposition 1."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_gains, make_graph

from testbed.formation import (
    AgentStates,
    GraphError,
    LeaderSignals,
    NeighbourData,
    build_graph,
    check_proposition1,
)
from testbed.formation.law import desired_speed, desired_velocity
from testbed.leaders import Circle

ONE = np.ones(3)


def test_graph_directed_form_and_gather():
    g = build_graph(["a", "b", "c"], [("a", "b"), ("b", "c")], [ONE, 2 * ONE], 3)
    assert g.neighbours(0) == [1] and g.neighbours(1) == [0, 2] and g.neighbours(2) == [1]
    assert np.allclose(g.degree_weight()[:, 0], [1.0, 3.0, 2.0])


@pytest.mark.parametrize(
    ("ids", "edges", "field", "text"),
    [
        (["a", "b", "c"], [("a", "b")], "edges", "not connected"),
        (["a", "b"], [("a", "a"), ("a", "b")], "edges[0]", "self-loop"),
        (["a", "b"], [("a", "z")], "edges[0]", "'z' is not defined"),
        (["a", "b"], [("a", "b"), ("b", "a")], "edges[1]", "listed twice"),
        (["a", "a"], [("a", "a")], "agents[1].id", "used twice"),
    ],
)
def test_graph_errors(ids, edges, field, text):
    with pytest.raises(GraphError) as err:
        build_graph(ids, edges, [ONE] * len(edges), 3)
    assert err.value.field == field
    assert text in err.value.message


def test_graph_rejects_non_positive_beta():
    with pytest.raises(GraphError, match="must be > 0"):
        build_graph(["a", "b"], [("a", "b")], [np.array([1.0, 0.0, 1.0])], 3)


def test_proposition1_bound_is_sufficient_for_A1():
    """When Prop. 1 says (A1) holds, s_d stays inside the margin for any positions (sampled)."""
    rng = np.random.default_rng(3)
    n, m = 3, 3
    graph = make_graph(n, m, beta=0.3)
    alpha = np.zeros((n, m))
    alpha[0] = 0.5
    nu2 = 4.0  # sup ||rho|| = 0.5
    lo, hi = 10.0, 25.0
    gains = make_gains(n, m, alpha=alpha, nu1=100.0, nu2=nu2, s_low=lo, s_high=hi)
    d = np.array([[-10.0, 10, 0], [-10, -10, 0], [-20, 0, 0]])
    circle = Circle(m, 16.0, 200.0)
    env_lo, env_hi = circle.speed_envelope(d, 500.0)
    checks = check_proposition1(graph, alpha, nu2, gains.s_low, gains.s_high, env_lo, env_hi)
    assert all(c.guaranteed for c in checks)
    # the feedback can add at most (0.5 + 2 * 0.3) * 0.5 = 0.55 m/s to the leader-induced speed
    assert np.isclose(checks[0].gain_bound_mps, 0.55)
    kappa = min(c.kappa_mps for c in checks)
    for _ in range(200):
        t = rng.uniform(0, 100)
        q = rng.normal(scale=rng.choice([1.0, 100.0, 1e5]), size=(n, m))
        st = AgentStates(q=q, q_dot=np.zeros((n, m)), s=np.ones(n), R=np.eye(m)[None], v=ONE[None])
        lead = LeaderSignals.broadcast(n, *circle.sample(t).at(0))
        p_d, _ = desired_velocity(graph, gains, d, st, NeighbourData.ideal(graph, st), lead)
        s_d = desired_speed(p_d)
        eps = kappa - checks[0].gain_bound_mps
        assert np.all((s_d > lo + eps * 0.999) & (s_d < hi - eps * 0.999))


def test_proposition1_reports_when_not_guaranteed():
    n, m = 2, 3
    graph = make_graph(n, m, beta=np.array([50.0, 50.0, 15.0]))
    alpha = np.tile([105.0, 105.0, 31.5], (n, 1))
    inf = np.inf
    checks = check_proposition1(
        graph, alpha, 1.0, np.full(n, -inf), np.full(n, inf), np.full(n, 18.0), np.full(n, 18.0)
    )
    assert not any(c.guaranteed for c in checks)
    assert checks[0].gain_bound_mps == pytest.approx(155.0)
    assert checks[0].kappa_mps == pytest.approx(18.0)  # s_d must stay above 0 for (14)
    assert "does not guarantee" in checks[0].message()
    # a leader outside the limits cannot be helped by any gain
    bad = check_proposition1(
        graph,
        alpha * 0,
        1.0,
        np.full(n, 20.0),
        np.full(n, 30.0),
        np.full(n, 18.0),
        np.full(n, 18.0),
    )
    assert not bad[0].guaranteed and "not inside the speed limits" in bad[0].message()
