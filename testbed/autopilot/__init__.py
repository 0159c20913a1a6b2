"""Autopilots: the FBWA attitude stub (ArduPlane-like) and its RC override link (later: the
Section VI middle loop, PID, leader guidance)."""
