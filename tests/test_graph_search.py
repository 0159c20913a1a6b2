"""The graph's connectivity search and edge sums without scipy (testbed/formation/graph.py, issue
17), against known graphs and, over random ones, against scipy as an independent oracle: its
``csgraph.connected_components`` and the CSR product the edge sums replaced."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from testbed.formation import GraphError, build_graph
from testbed.formation.graph import EdgeSum, connected_components


@pytest.mark.parametrize(
    ("n", "pairs", "parts"),
    [
        (1, [], [[0]]),
        (3, [], [[0], [1], [2]]),
        (4, [(0, 1), (1, 2), (2, 3)], [[0, 1, 2, 3]]),  # a path
        (4, [(3, 2), (2, 1), (1, 0), (0, 3)], [[0, 1, 2, 3]]),  # a ring, listed backwards
        (5, [(0, 4), (1, 3)], [[0, 4], [1, 3], [2]]),  # two pairs and an isolated agent
        (6, [(5, 4), (4, 3), (0, 1)], [[0, 1], [2], [3, 4, 5]]),
        (5, [(0, 1), (0, 2), (0, 3), (0, 4)], [[0, 1, 2, 3, 4]]),  # a star
    ],
)
def test_components_of_known_graphs(n, pairs, parts):
    assert connected_components(n, pairs) == parts


def _scipy_parts(n: int, pairs: list[tuple[int, int]]) -> list[list[int]]:
    """scipy's components, each sorted, in the order of their smallest agent."""
    rows, cols = zip(*pairs, strict=True) if pairs else ((), ())
    adjacency = sp.coo_matrix((np.ones(len(pairs)), (rows, cols)), shape=(n, n))
    count, labels = sp.csgraph.connected_components(adjacency, directed=False)
    parts = [sorted(np.flatnonzero(labels == c).tolist()) for c in range(count)]
    return sorted(parts, key=min)


def test_components_agree_with_scipy_over_random_graphs():
    rng = np.random.default_rng(2026)
    sizes = {True: 0, False: 0}
    for _ in range(400):
        n = int(rng.integers(1, 30))
        possible = [(i, j) for i in range(n) for j in range(i + 1, n)]
        k = int(rng.integers(0, min(len(possible), 2 * n) + 1))
        chosen = rng.permutation(len(possible))[:k]
        pairs = [possible[c][:: int(rng.choice([1, -1]))] for c in chosen]  # either direction
        parts = connected_components(n, pairs)
        assert parts == _scipy_parts(n, pairs)
        sizes[len(parts) == 1] += 1
    assert sizes[True] > 40 and sizes[False] > 40  # both connected and disconnected ones


def test_a_disconnected_formation_names_its_parts():
    one = np.ones(2)
    with pytest.raises(GraphError) as err:
        build_graph(["a", "b", "c", "d"], [("d", "b"), ("a", "c")], [one, one], 2)
    assert err.value.field == "edges"
    assert err.value.message == "the graph is not connected: 2 parts {a, c}; {b, d}"
    graph = build_graph(["a", "b", "c"], [("c", "b"), ("a", "c")], [one, 2 * one], 2)
    assert graph.n == 3


def test_edge_sums_are_the_scipy_product_bit_for_bit():
    """Over random receivers (repeated, missing, out of order) and values spanning many
    magnitudes, with signed zeros, infinities and NaN: the same bytes as the CSR matrix with ones
    at (receiver[e], e), for one column and for several."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        n, e = int(rng.integers(1, 12)), int(rng.integers(0, 40))
        receiver = rng.integers(0, n, size=e)
        gather = EdgeSum(receiver, n)
        csr = sp.csr_matrix((np.ones(e), (receiver, np.arange(e))), shape=(n, e))
        assert gather.shape == csr.shape
        for x in (rng.normal(size=e), rng.normal(size=(e, 3))):
            x = x * 10.0 ** rng.uniform(-8, 8, size=x.shape)
            special = rng.random(x.shape) < 0.05
            x[special] = rng.choice([0.0, -0.0, np.inf, -np.inf, np.nan], size=special.sum())
            with np.errstate(invalid="ignore"):  # inf - inf
                ours, theirs = gather @ x, np.asarray(csr @ x)
            assert ours.shape == theirs.shape and ours.dtype == theirs.dtype == np.float64
            assert ours.tobytes() == theirs.tobytes()
    with pytest.raises(ValueError, match="shape"):
        EdgeSum(np.array([0, 1]), 2) @ np.ones(3)


def test_the_graph_s_degree_weights_use_the_edge_sums():
    beta = [np.array([1.0, 2.0]), np.array([4.0, 8.0]), np.array([16.0, 32.0])]
    graph = build_graph(["a", "b", "c", "d"], [("a", "b"), ("b", "c"), ("d", "b")], beta, 2)
    expected = np.array([[1, 2], [21, 42], [4, 8], [16, 32]], dtype=float)  # b meets all three
    assert np.array_equal(graph.degree_weight(), expected)
