"""Plants: the ideal extended unicycle on SO(m) (and, later, JSBSim aircraft)."""
