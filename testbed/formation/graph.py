"""The communication graph G = (I, E) of Section II and the checks the law's theorems need.

Agents are numbered 0..n-1 in the order given; ``ids`` keeps their names for messages. The graph
must be undirected (each edge is stored once and used in both directions), connected, free of
self-loops, and every edge weight beta_ij = beta_ji must be positive (per axis when beta is a
diagonal matrix, Sec. VI).

Pure numpy and Python: the connectivity check is a breadth-first search and the edge sums of the
law are :class:`EdgeSum` (``np.add.at``), so building a scenario's graph (``testbed validate``,
every run) imports no scipy (whose ``scipy.sparse`` costs 0.2-0.5 s of start-up here).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


class GraphError(ValueError):
    """A graph that breaks the paper's assumptions. ``field`` names the offending entry."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field
        self.message = message


@dataclass(frozen=True)
class EdgeSum:
    """The (n, 2E) matrix summing directed-edge terms into their receiver: ``gather @ x`` of an
    (2E,) or (2E, k) array is the (n,) or (n, k) array whose row i is the sum of the rows e of
    ``x`` with ``receiver[e] == i`` (zero for an agent without edges), accumulated from zero in
    edge order. That is the order, and so the bits, of the product by the scipy CSR matrix with
    ones at (receiver[e], e) that it replaces (scipy adds ``1.0 * x[e]`` row by row in column
    order; ``1.0 * x`` is ``x`` exactly), and of the law's compiled kernel (:mod:`.law_kernel`).
    """

    receiver: NDArray[np.int64]
    n: int

    @property
    def shape(self) -> tuple[int, int]:
        """(n agents, 2E directed edges)."""
        return (self.n, len(self.receiver))

    def __matmul__(self, x: NDArray) -> NDArray[np.float64]:
        x = np.asarray(x)
        if x.ndim not in (1, 2) or x.shape[0] != len(self.receiver):
            raise ValueError(f"EdgeSum of shape {self.shape} @ an array of shape {x.shape}")
        out = np.zeros((self.n, *x.shape[1:]), dtype=np.result_type(x.dtype, np.float64))
        np.add.at(out, self.receiver, x)  # unbuffered, in index order
        return out


@dataclass(frozen=True)
class Graph:
    """An undirected, connected graph with per-edge diagonal weights.

    Attributes:
        ids: agent names, index i -> ids[i].
        edges: (E, 2) int array, each undirected edge (i, j) once, i != j.
        beta: (E, m) per-axis diagonal of beta_ij = beta_ji (> 0).
    Derived (directed form used by the vectorised law, 2E rows: each edge in both directions):
        receiver, neighbour: (2E,) int arrays, row e means "agent receiver[e] uses neighbour[e]".
        beta_directed: (2E, m).
        gather: the (n, 2E) :class:`EdgeSum` summing directed-edge terms into their receiver.
    """

    ids: tuple[str, ...]
    edges: NDArray[np.int64]
    beta: NDArray[np.float64]
    receiver: NDArray[np.int64] = field(init=False, repr=False)
    neighbour: NDArray[np.int64] = field(init=False, repr=False)
    beta_directed: NDArray[np.float64] = field(init=False, repr=False)
    gather: EdgeSum = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.ids)
        e = np.asarray(self.edges, dtype=np.int64).reshape(-1, 2)
        receiver = np.concatenate([e[:, 0], e[:, 1]])
        neighbour = np.concatenate([e[:, 1], e[:, 0]])
        beta = np.asarray(self.beta, dtype=float)
        beta_directed = np.concatenate([beta, beta])
        gather = EdgeSum(receiver, n)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "receiver", receiver)
        object.__setattr__(self, "neighbour", neighbour)
        object.__setattr__(self, "beta_directed", beta_directed)
        object.__setattr__(self, "gather", gather)

    @property
    def n(self) -> int:
        """Number of agents."""
        return len(self.ids)

    def neighbours(self, i: int) -> list[int]:
        """The neighbour set N_i (sorted agent indices)."""
        return sorted(int(j) for j in self.neighbour[self.receiver == i])

    def degree_weight(self) -> NDArray[np.float64]:
        """sum_{j in N_i} beta_ij per agent and axis, shape (n, m)."""
        return np.asarray(self.gather @ self.beta_directed)


def build_graph(
    ids: list[str],
    edges: list[tuple[str, str]],
    beta_of_edge: list[NDArray[np.float64]],
    m: int,
) -> Graph:
    """Check the edge list against the paper's assumptions and build a :class:`Graph`.

    Args:
        ids: agent names (unique).
        edges: undirected edges as pairs of agent names.
        beta_of_edge: the per-axis weight of each edge, each of shape (m,).
        m: the dimension (number of axes of each weight).

    Raises:
        GraphError: duplicate agent ids, an edge naming an unknown agent, a self-loop, an edge
            listed twice, a non-positive weight, or a graph that is not connected. ``field`` is
            relative to the formation block, e.g. ``edges[2]``.
    """
    index: dict[str, int] = {}
    for k, name in enumerate(ids):
        if name in index:
            raise GraphError(f"agents[{k}].id", f"agent id '{name}' is used twice")
        index[name] = k
    pairs: list[tuple[int, int]] = []
    seen: dict[frozenset[int], int] = {}
    for k, (a, b) in enumerate(edges):
        for name in (a, b):
            if name not in index:
                known = ", ".join(ids)
                raise GraphError(f"edges[{k}]", f"agent '{name}' is not defined (agents: {known})")
        i, j = index[a], index[b]
        if i == j:
            raise GraphError(
                f"edges[{k}]", f"self-loop on '{a}': an agent is not its own neighbour"
            )
        key = frozenset((i, j))
        if key in seen:
            raise GraphError(
                f"edges[{k}]", f"edge {a}-{b} is listed twice (first as edges[{seen[key]}])"
            )
        seen[key] = k
        beta = np.asarray(beta_of_edge[k], dtype=float)
        if not np.all(beta > 0):
            raise GraphError(
                f"edges[{k}]", f"beta on edge {a}-{b} must be > 0, got {beta.tolist()}"
            )
        pairs.append((i, j))
    n = len(ids)
    if n > 1:
        parts = connected_components(n, pairs)
        if len(parts) > 1:
            names = "; ".join("{" + ", ".join(ids[i] for i in p) + "}" for p in parts)
            raise GraphError("edges", f"the graph is not connected: {len(parts)} parts {names}")
    return Graph(
        ids=tuple(ids),
        edges=np.array(pairs, dtype=np.int64).reshape(-1, 2),
        beta=np.array(beta_of_edge, dtype=float).reshape(len(pairs), m),
    )


def connected_components(n: int, pairs: list[tuple[int, int]]) -> list[list[int]]:
    """Connected components of an undirected graph on 0..n-1, each sorted, in the order of
    their smallest agent (a breadth-first search from each agent not yet reached)."""
    adjacency: list[list[int]] = [[] for _ in range(n)]
    for i, j in pairs:
        adjacency[i].append(j)
        adjacency[j].append(i)
    part_of = [-1] * n
    parts: list[list[int]] = []
    for start in range(n):
        if part_of[start] >= 0:
            continue
        part_of[start] = len(parts)
        members, queue = [start], deque([start])
        while queue:
            for j in adjacency[queue.popleft()]:
                if part_of[j] < 0:
                    part_of[j] = len(parts)
                    members.append(j)
                    queue.append(j)
        parts.append(sorted(members))
    return parts
