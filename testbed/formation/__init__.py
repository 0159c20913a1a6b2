"""The paper's formation law (Heintz & Hoagg), vectorised over agents: numpy (the reference)
and one compiled kernel (:mod:`.law_kernel`, numba) that ``FormationLaw.evaluate`` uses by default.

Where is each equation?

=========  ==========================================================
(4), (5)   :mod:`.saturation` ``sigma``, ``rho``; rho' is ``rho_prime``
(6), (7)   :mod:`.law` ``desired_velocity``, ``desired_speed``
(8), (9)   :mod:`.law` ``desired_velocity_rate``, ``desired_speed_rate``
(10)-(12)  :mod:`.barrier` ``barrier``, ``barrier_ds``, ``barrier_dsd``
(13)       :mod:`.law` ``speed_control``
(14)       :mod:`.law` ``angular_velocity_control``
Prop. 1    :mod:`.proposition1` ``check_proposition1``
graph      :mod:`.graph` ``build_graph`` (undirected, connected, beta_ij = beta_ji > 0)
(4)-(14)   :mod:`.law_kernel` ``evaluate_kernel``, all at once (``TESTBED_LAW=numpy``: off)
=========  ==========================================================

This package imports nothing else of the testbed.
"""

from testbed.formation.graph import Graph, GraphError, build_graph
from testbed.formation.law import (
    AgentStates,
    FormationLaw,
    Gains,
    LawOutput,
    LeaderSignals,
    NeighbourData,
)
from testbed.formation.proposition1 import A1Check, check_proposition1

__all__ = [
    "A1Check",
    "AgentStates",
    "FormationLaw",
    "Gains",
    "Graph",
    "GraphError",
    "LawOutput",
    "LeaderSignals",
    "NeighbourData",
    "build_graph",
    "check_proposition1",
]
