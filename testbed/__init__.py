"""Lockstep multi-UAV formation-flight testbed.

The formation law of Heintz & Hoagg (leader-fixed frame, equations (4)-(14)) drives either an ideal
extended-unicycle plant on SO(m) or, in later releases, JSBSim aircraft under an FBWA autopilot.
"""

__version__ = "0.1.0"
