"""Per-call time of the formation law's evaluate: the numpy reference against the compiled kernel.

Usage: python scripts/bench_law.py [--sizes 3 10 30 100] [--m 3] [--calls 2000] [--repeats 7]

For each n: a ring graph (plus chords every 3rd agent), one agent with alpha > 0, finite speed
limits, random states, the paper's leader circle shared by all agents (a broadcast array, as the
ideal sensing passes it). Each figure is the best of ``--repeats`` batches of ``--calls`` calls
(the minimum is the least disturbed by other load on the machine); the kernel's first call
(compile or cache load) is timed apart. Prints a table; ``--json`` writes the figures.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from testbed.formation import AgentStates, FormationLaw, Gains, LeaderSignals, NeighbourData
from testbed.formation.graph import build_graph
from testbed.leaders import Circle


def _formation(n: int, m: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    ids = [f"a{k}" for k in range(n)]
    pairs = {tuple(sorted((k, (k + 1) % n))) for k in range(n)} if n > 1 else set()
    pairs |= {tuple(sorted((k, (k + n // 2) % n))) for k in range(0, n, 3) if n > 3}
    pairs = sorted(p for p in pairs if p[0] != p[1])
    edges = [(ids[i], ids[j]) for i, j in pairs]
    graph = build_graph(ids, edges, [np.full(m, 0.5) for _ in edges], m)
    alpha = np.zeros((n, m))
    alpha[0] = 1.0
    gains = Gains(
        alpha=alpha,
        gamma=np.full(n, 0.5),
        eta=np.full(n, 0.01),
        nu1=400.0,
        nu2=1.0,
        s_low=np.full(n, 12.0),
        s_high=np.full(n, 25.0),
        f_per_s=np.full(n, -0.4),
        g_per_s=np.full(n, 0.4),
    )
    d = rng.normal(scale=20.0, size=(n, m))
    R = np.empty((n, m, m))
    for k in range(n):
        Q, r = np.linalg.qr(rng.normal(size=(m, m)))
        R[k] = Q * np.sign(np.diag(r))
    v = np.zeros((n, m))
    v[:, 0] = 1.0
    s = rng.uniform(14.0, 22.0, size=n)
    q = rng.normal(scale=50.0, size=(n, m))
    q_dot = s[:, None] * np.einsum("nab,nb->na", R, v)
    states = AgentStates(q=q, q_dot=q_dot, s=s, R=R, v=v)
    sample = Circle(m, 18.0, 200.0, altitude_m=100).sample(3.0)
    leader = LeaderSignals.broadcast(n, *sample.at(0))
    return graph, d, gains, states, NeighbourData.ideal(graph, states), leader


def _best_us(fn, calls: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[3, 10, 30, 100])
    ap.add_argument("--m", type=int, default=3)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", help="write the figures to this JSON file")
    args = ap.parse_args()

    rows = []
    first_call_s = None
    for n in args.sizes:
        graph, d, gains, states, nbrs, leader = _formation(n, args.m)
        ref = FormationLaw(graph, d, gains, backend="numpy")
        fast = FormationLaw(graph, d, gains, backend="kernel")
        t0 = time.perf_counter()
        fast.evaluate(states, nbrs, leader)
        if first_call_s is None:
            first_call_s = time.perf_counter() - t0
        a, b = ref.evaluate(states, nbrs, leader), fast.evaluate(states, nbrs, leader)
        worst = max(
            float(np.max(np.abs(getattr(a, f) - getattr(b, f)) / (1.0 + np.abs(getattr(a, f)))))
            for f in ("p_d", "p_d_dot", "s_d", "s_d_dot", "u", "Omega", "b_d")
        )
        calls = max(args.calls // max(1, n // 10), 100)
        feedback = (states, nbrs, leader)
        numpy_us = _best_us(lambda r=ref, x=feedback: r.evaluate(*x), calls, args.repeats)
        kernel_us = _best_us(lambda f=fast, x=feedback: f.evaluate(*x), calls, args.repeats)
        rows.append(
            {
                "n": n,
                "m": args.m,
                "directed_edges": len(graph.receiver),
                "numpy_us": numpy_us,
                "kernel_us": kernel_us,
                "speedup": numpy_us / kernel_us,
                "max_rel_diff": worst,
            }
        )
    print(f"kernel first call (numba import + compile or cache load): {first_call_s:.3f} s")
    heads = ("n", "2E", "numpy us", "kernel us", "speedup", "max rel diff")
    print(" ".join(f"{h:>{w}}" for h, w in zip(heads, (5, 5, 10, 10, 8, 13), strict=True)))
    for r in rows:
        print(
            f"{r['n']:>5} {r['directed_edges']:>5} {r['numpy_us']:>10.1f} {r['kernel_us']:>10.2f}"
            f" {r['speedup']:>8.1f} {r['max_rel_diff']:>13.1e}"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"first_call_s": first_call_s, "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
