"""Autopilots and guidance: the FBWA attitude autopilot (ArduPlane-like, in Python and as a
JSBSim system) and its RC override link, the Section VI middle loop with its PID controllers, and
the leader's L1 guidance."""
