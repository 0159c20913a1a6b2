"""The flight line (issue 19): the controllers as a real-time MAVLink companion and the scenario's
X8s served as ArduPlane-like MAVLink vehicles, both on the wall clock.

- ``testbed companion``: the law, the leader estimator and the middle loop as a MAVLink node
  that drives vehicles by RC_CHANNELS_OVERRIDE: :mod:`.companion` (the command, links and
  loop), :mod:`.companion_stack` (the lockstep run's controller blocks without the plant),
  :mod:`.clock` (vehicle time and the scheduler), :mod:`.mavio` (vehicle and peer links).
- ``testbed vehicles`` (the ``vehicle_*`` modules): :mod:`.vehicle_params` (the parameters a
  vehicle serves), :mod:`.vehicle` (one vehicle's MAVLink protocol, no simulation in it),
  :mod:`.vehicle_blocks` (the loop's blocks: the FBWA per vehicle fed by MAVLink RC input, the
  wall-clock pacing and I/O), :mod:`.vehicle_server` (scenario -> vehicles -> run directory).

docs/flightline.md says which of ArduPlane's behaviours are modelled and which not.
"""
