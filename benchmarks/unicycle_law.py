"""Throughput of the unicycle plant plus the formation law (issue 2's benchmark).

Ring graph, m = 3, every agent with alpha > 0 on one in four agents, virtual circle leader,
physics 120 Hz and control 10 Hz (the shipped rates), recording of summary figures only.
Prints agent-steps per second (agents x physics ticks / wall s), the real-time factor, and the
cost of one law evaluation and one plant step for all agents.

    python benchmarks/unicycle_law.py [--sizes 10 100 1000] [--sim-seconds 20] [--json FILE]

Timing uses the wall clock, which is fine for a benchmark and never enters a simulation.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from testbed.assembly.unicycle import unicycle_simulation
from testbed.build import initial_rotation
from testbed.formation import FormationLaw, Gains, LeaderSignals, NeighbourData, build_graph
from testbed.leaders import Circle
from testbed.plants.unicycle import UnicycleState


def make_case(n: int, m: int = 3):
    ids = [f"a{k}" for k in range(n)]
    edges = [(ids[k], ids[(k + 1) % n]) for k in range(n)] if n > 2 else [(ids[0], ids[1])]
    beta = np.array([50.0, 50.0, 15.0])
    graph = build_graph(ids, edges, [beta] * len(edges), m)
    alpha = np.zeros((n, m))
    alpha[::4] = [105.0, 105.0, 31.5]
    inf = np.inf
    gains = Gains(
        alpha=alpha,
        gamma=np.ones(n),
        eta=np.full(n, 0.0003),
        nu1=250000.0,
        nu2=1.0,
        s_low=np.full(n, -inf),
        s_high=np.full(n, inf),
        f_per_s=np.full(n, -0.4),
        g_per_s=np.full(n, 0.4),
    )
    rng = np.random.default_rng(0)
    k = np.arange(n)
    d = np.stack([-10.0 * (k // 10), 12.0 * (k % 10) - 54.0, np.zeros(n)], axis=1)
    leader = Circle(m, 18.0, 600.0, altitude_m=100.0)
    smp = leader.sample(0.0)
    q0 = smp.q_g[0] + d @ smp.R_g[0].T + rng.normal(scale=30.0, size=(n, m))
    R0 = np.array([initial_rotation(h, 0.0, m) for h in rng.uniform(-40, 40, n)])
    v = np.zeros((n, m))
    v[:, 0] = 1.0
    return FormationLaw(graph, d, gains), leader, UnicycleState(q0, np.full(n, 17.0), R0), v


def bench(n: int, sim_seconds: float, physics_hz: float = 120.0, control_hz: float = 10.0):
    law, leader, state, v = make_case(n)
    control = round(physics_hz / control_hz)
    ticks = round(sim_seconds * physics_hz)
    sim, _ = unicycle_simulation(law, leader, state, v, physics_hz, control, ticks, False)
    start = time.perf_counter()
    result = sim.run()
    wall = time.perf_counter() - start
    assert result.status == "completed", result.status
    # the law alone, for all agents
    st = sim.bus["agents"]
    nb = NeighbourData.ideal(law.graph, st)
    lead = LeaderSignals.broadcast(n, *leader.sample(result.sim_time_s).at(0))
    reps = max(20, 20000 // n)
    t0 = time.perf_counter()
    for _ in range(reps):
        law.evaluate(st, nb, lead)
    law_us = (time.perf_counter() - t0) / reps * 1e6
    return {
        "n": n,
        "sim_s": sim_seconds,
        "wall_s": wall,
        "agent_steps_per_s": n * ticks / wall,
        "real_time_factor": sim_seconds / wall,
        "law_eval_us": law_us,
        "tick_us": wall / ticks * 1e6,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000])
    p.add_argument("--sim-seconds", type=float, default=20.0)
    p.add_argument("--json", help="also write the rows to this file")
    args = p.parse_args()
    rows = [bench(n, args.sim_seconds) for n in args.sizes]
    print(f"{'n':>6} {'agent-steps/s':>14} {'real-time x':>12} {'us/tick':>9} {'law us':>9}")
    for r in rows:
        print(
            f"{r['n']:>6} {r['agent_steps_per_s']:>14.3g} {r['real_time_factor']:>12.1f} "
            f"{r['tick_us']:>9.1f} {r['law_eval_us']:>9.1f}"
        )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
